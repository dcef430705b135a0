"""The command line as a careful user meets it: bad flags, files and configs get one line and exit 2
before any work; output paths are checked before a long run; Ctrl-C on eval keeps what finished;
`eval compare` writes no chart it was not asked for; every flag's help says what it does and its default.

Real processes: each subprocess runs in its own process group, is waited on with a timeout, and the
group is killed in `finally` whatever happened.
"""

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from ir2swarm.cli import build_parser, main
from ir2swarm.config import Config, from_dict
from ir2swarm.eval import cli as eval_cli
from ir2swarm.eval import harness
from ir2swarm.maps import generate, save_png

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny_maps(tmp_path_factory):
    folder = tmp_path_factory.mktemp("careful-maps")
    for i in range(2):
        save_png(generate("hybrid", 70 + i, width=200, height=200), folder / f"img_{i + 1}.png")
    return folder


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "plain.txt"
    f.write_text("not a folder")
    return f


def fake_result(n: int = 2, label: str | None = None) -> dict:
    episodes = [{"index": i, "success": i % 2 == 0, "steps": 50 + i, "distance_max": 300.0 + 10 * i,
                 "distance_floor": 200.0, "map_area_std": 0.1, "connected_fraction": 0.5, "plan_ms": 1.0}
                for i in range(n)]
    result = {"planner": "nearest", "interrupted": False, "episodes_planned": n,
              "summary": harness.summarize(episodes), "episodes": episodes}
    if label:
        result["label"] = label
    return result


# (argv, text the one error line must contain); {dir} is a folder, {file} a plain file
BAD_FLAGS = [
    (["eval", "--kind", "simple", "--robots", "0"], "--robots"),
    (["eval", "--kind", "simple", "--seed", "-1"], "--seed"),
    (["eval", "--kind", "simple", "--comms-range", "-10"], "--comms-range"),
    (["eval", "--kind", "simple", "--comms-range", "nan"], "--comms-range"),
    (["eval", "--kind", "simple", "--max-steps", "-5"], "--max-steps"),
    (["eval", "--kind", "simple", "--workers", "0"], "--workers"),
    (["eval", "--kind", "simple", "--episodes", "three"], "--episodes"),
    (["eval", "--kind", "simple", "--json", "{dir}"], "--json"),
    (["eval", "--kind", "simple", "--json", "{file}/out.json"], "--json"),
    (["eval", "--kind", "simple", "--config", "{dir}/missing.yaml"], "--config"),
    (["eval", "--maps", "{dir}/no-maps-here"], "--maps"),
    (["eval", "compare", "{file}", "--png", "{dir}/chart.txt"], "--png"),
    (["launch", "--robots", "0"], "--robots"),
    (["launch", "--max-steps", "0"], "--max-steps"),
    (["launch", "--realtime", "0"], "--realtime"),
    (["launch", "--out", "{file}"], "--out"),
    (["launch", "--map", "{dir}/missing.png"], "--map"),
    (["maps", "generate", "--kind", "simple", "--count", "0", "--out", "{dir}/m"], "--count"),
    (["maps", "generate", "--kind", "simple", "--seed", "-2", "--out", "{dir}/m"], "--seed"),
    (["maps", "generate", "--kind", "simple", "--out", "{file}"], "--out"),
    (["train", "--config", "configs/train-smoke.yaml", "--minutes", "0"], "--minutes"),
    (["train", "--config", "configs/train-smoke.yaml", "--workers", "-1"], "--workers"),
    (["train", "--config", "configs/train-smoke.yaml", "--export", "{dir}"], "--export"),
    (["bench", "runtime", "--steps", "0"], "--steps"),
    (["bench", "runtime", "--robots", "4", "0"], "--robots"),
    (["bench", "core", "--json", "{dir}"], "--json"),
]


def one_error_line(err: str, needle: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one line, got:\n{err}"
    assert "error:" in lines[0] and needle in lines[0] and "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("argv,needle", BAD_FLAGS, ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_bad_flag_exits_2_with_one_line_naming_it(argv, needle, tmp_path, a_file, capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    argv = [a.format(dir=tmp_path, file=a_file) for a in argv]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    one_error_line(err, needle)
    assert out == ""


@pytest.mark.parametrize("module,argv,needle", [
    ("world_server.server", ["--kind", "simple", "--robots", "0"], "--robots"),
    ("world_server.server", ["--kind", "simple", "--realtime", "-1"], "--realtime"),
    ("robot_agent.agent", ["--id", "-1"], "--id"),
    ("comms_broker.broker", ["--seed", "-3"], "--seed"),
    ("comms_broker.broker", ["--out", "{file}"], "--out"),
])
def test_process_entry_points_reject_bad_flags(module, argv, needle, a_file, capsys):
    import importlib

    mod = importlib.import_module(module)
    argv = ["--connect", "tcp/127.0.0.1:1", "--run", "r1"] + [a.format(file=a_file) for a in argv]
    with pytest.raises(SystemExit) as exc:
        mod.main(argv)
    assert exc.value.code == 2
    one_error_line(capsys.readouterr().err, needle)


@pytest.mark.parametrize("yaml_text,needle", [("eval:\n  workers: 0\n", "eval.workers"),
                                              ("sim:\n  n_robots: 0\n", "sim.n_robots"),
                                              ("comms:\n  range: -5.0\n", "comms.range")])
def test_bad_config_values_exit_2_before_any_episode(yaml_text, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(harness, "_run_spec", lambda *a: pytest.fail("an episode ran"))
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    assert main(["eval", "--config", str(cfg), "--kind", "simple", "--episodes", "1", "--no-progress"]) == 2
    one_error_line(capsys.readouterr().err, needle)


def test_launch_checks_its_map_and_model_before_starting_processes(tmp_path, capsys):
    bad_map = tmp_path / "bad.png"
    bad_map.write_text("not a png")
    no_model = tmp_path / "ir2.yaml"
    no_model.write_text(f"planners:\n  ir2:\n    checkpoint: {tmp_path / 'missing.pt'}\n")
    run_dir = tmp_path / "run"
    for argv, needle in ([["--map", str(bad_map)], "bad.png"],
                         [["--planner", "ir2", "--config", str(no_model)], "missing.pt"]):
        assert main(["launch", "--robots", "1", "--out", str(run_dir), "--no-progress", *argv]) == 2
        one_error_line(capsys.readouterr().err, needle)
    assert not run_dir.exists()  # nothing was started or written


def test_bad_json_path_is_rejected_before_the_run_and_a_good_one_is_made(tmp_path, a_file, capsys, monkeypatch):
    calls = []
    monkeypatch.setattr(harness, "run_eval", lambda cfg, progress=True: calls.append(cfg) or fake_result())
    for bad in (tmp_path, a_file / "out.json"):
        assert main(["eval", "--kind", "simple", "--json", str(bad)]) == 2
    assert calls == []  # no evaluation started
    capsys.readouterr()
    good = tmp_path / "new" / "deeper" / "out.json"  # folders that do not exist yet are made
    assert main(["eval", "--kind", "simple", "--json", str(good)]) == 0
    assert len(calls) == 1 and json.loads(good.read_text())["episodes_planned"] == 2
    assert not list(good.parent.glob("*.tmp"))


def test_results_survive_a_json_write_that_fails_after_the_run(tmp_path, a_file, capsys, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    result = fake_result(3)
    assert eval_cli._write_result(result, a_file / "out.json") == 1
    err = capsys.readouterr().err
    rescue = Path(re.search(r"results saved to (\S+)", err).group(1))
    assert rescue.parent == tmp_path and json.loads(rescue.read_text()) == result
    assert a_file.read_text() == "not a folder"


def pool_workers(parent: int) -> set[int]:
    """Pids of the multiprocessing workers that `parent` spawned (Linux /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            if ppid == parent and b"spawn_main" in (stat.parent / "cmdline").read_bytes():
                found.add(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            pass
    return found


def _eval_until_first_episode_then_ctrl_c(tiny_maps, out: Path, workers: int):
    """Start `ir2swarm eval` as a new process group, wait for its first finished episode on the
    progress bar, check that the workers ignore SIGINT, then Ctrl-C the whole group as a terminal would. Returns (exit code, seconds
    from the signal to the stop line, seconds to exit, stderr)."""
    cmd = [sys.executable, "-m", "ir2swarm.cli", "eval", "--maps", str(tiny_maps), "--robots", "2",
           "--max-steps", "40", "--planner", "nearest", "--episodes", "400", "--seed", "3",
           "--workers", str(workers), "--json", str(out)]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    err, first, stopped = bytearray(), threading.Event(), {}

    def read():
        while chunk := proc.stderr.read1(4096):
            err.extend(chunk)
            if re.search(rb"\b[1-9]\d*/400\b", err):
                first.set()
            if b"interrupted:" in err and "t" not in stopped:
                stopped["t"] = time.monotonic()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert first.wait(45), f"no episode finished in 45 s:\n{err.decode()[-2000:]}"
        workers_before = pool_workers(proc.pid)
        assert len(workers_before) == workers
        for pid in workers_before:  # a worker that acted on Ctrl-C itself would die (and be replaced)
            os.kill(pid, signal.SIGINT)
        time.sleep(0.5)
        assert pool_workers(proc.pid) == workers_before
        t_sig = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(15)
        t_exit = time.monotonic() - t_sig
        reader.join(5)
        deadline = time.monotonic() + 5.0  # the pool's workers (and its resource tracker) must be gone too
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            pytest.fail("worker processes outlived the interrupted eval")
        return code, stopped.get("t", float("inf")) - t_sig, t_exit, err.decode()
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(5)


def test_ctrl_c_on_eval_with_2_workers_stops_at_once_and_writes_the_finished_episodes(tiny_maps, tmp_path):
    out = tmp_path / "partial.json"
    code, t_stop, t_exit, err = _eval_until_first_episode_then_ctrl_c(tiny_maps, out, workers=2)
    assert code == 130, err[-2000:]
    timing = f"stopped {t_stop:.2f} s, exited {t_exit:.2f} s after Ctrl-C (load {os.getloadavg()[0]:.1f})"
    assert t_stop < 2.0, timing  # queue dropped, pool terminated, results about to be written
    assert t_exit < 4.0, timing  # + the interpreter's exit (torch, zenoh loaded): ~0.5-2 s on 2 loaded cores
    assert "Traceback" not in err and "KeyboardInterrupt" not in err  # workers ignore the terminal's SIGINT
    data = json.loads(out.read_text())
    assert data["interrupted"] is True and data["episodes_planned"] == 400
    done = data["episodes"]
    assert 1 <= len(done) < 400 and data["summary"]["episodes"] == len(done)
    assert len({e["index"] for e in done}) == len(done)


@pytest.mark.parametrize("signum,finished", [(signal.SIGINT, 1), (signal.SIGTERM, 0)])
def test_a_signal_during_an_in_process_eval_keeps_the_finished_episodes(signum, finished, tiny_maps, tmp_path,
                                                                       capsys, monkeypatch):
    """--workers 1: the signal cuts episode `finished` short; the ones before it are kept whole."""
    real_run_spec, calls, sent = harness._run_spec, [], []

    def run_spec(spec, cfg_dict):
        calls.append(spec["index"])
        if len(calls) == finished + 1:
            sent.append(time.monotonic())
            os.kill(os.getpid(), signum)
            time.sleep(10)  # the handler raises at once; reaching the end of this would fail below
        return real_run_spec(spec, cfg_dict)

    monkeypatch.setattr(harness, "_run_spec", run_spec)
    out = tmp_path / "partial.json"
    code = main(["eval", "--maps", str(tiny_maps), "--robots", "2", "--max-steps", "30", "--episodes", "50",
                 "--seed", "3", "--workers", "1", "--no-progress", "--json", str(out)])
    assert code == 130 and calls == list(range(finished + 1)) and time.monotonic() - sent[0] < 2.0
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the eval's SIGTERM handler is gone again
    data = json.loads(out.read_text())
    assert data["interrupted"] is True and data["episodes_planned"] == 50
    assert [e["index"] for e in data["episodes"]] == list(range(finished))
    assert data["summary"]["episodes"] == finished
    assert f"interrupted: {finished} of 50 episodes finished" in capsys.readouterr().err
    if finished:  # the kept episode is whole: the same as that episode run on its own
        cfg_dict = data["config"]
        alone = real_run_spec(harness.episode_specs(from_dict(Config, cfg_dict))[0], cfg_dict)
        strip = lambda e: {k: v for k, v in e.items() if k != "plan_ms"}  # noqa: E731
        assert strip(alone) == strip(data["episodes"][0])


def test_compare_writes_a_chart_only_when_asked(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(fake_result(2, "first")))
    b.write_text(json.dumps(fake_result(3, "second")))
    old_chart = tmp_path / "compare.png"
    old_chart.write_bytes(b"an earlier chart")
    assert main(["eval", "compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "first" in out and "second" in out and "wrote" not in out
    assert old_chart.read_bytes() == b"an earlier chart"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json", "compare.png"]
    chart = tmp_path / "charts" / "ab.png"
    assert main(["eval", "compare", str(a), str(b), "--png", str(chart)]) == 0
    assert chart.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert old_chart.read_bytes() == b"an earlier chart"


def _parsers():
    """Every `ir2swarm` (sub)command parser and the three process entry points."""
    from comms_broker.broker import build_parser as broker
    from robot_agent.agent import build_parser as agent
    from world_server.server import build_parser as world

    todo, seen = [build_parser(), world(), agent(), broker()], []
    while todo:
        p = todo.pop()
        seen.append(p)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    return seen


def test_every_flag_says_what_it_does_and_its_default():
    missing = []
    for p in _parsers():
        formatter = p._get_formatter()
        for action in p._actions:
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)):
                continue
            text = formatter._expand_help(action) if action.help else ""
            name = f"{p.prog} {'/'.join(action.option_strings) or action.dest}"
            if not text:
                missing.append(f"{name}: no help")
            elif action.option_strings and action.nargs != 0 and not action.required \
                    and not re.search(r"default|required", text):
                missing.append(f"{name}: help names no default: {text!r}")
    assert not missing, "\n".join(missing)


def test_help_shows_the_defaults(capsys):
    assert main(["eval", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "number of episodes (default: 100)" in text and "(default: table only)" in text
    assert main(["eval", "compare", "--help"]) == 0
    assert "(default: no chart)" in " ".join(capsys.readouterr().out.split())
