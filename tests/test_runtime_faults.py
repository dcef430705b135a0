"""Faults in a live swarm, with real processes on loopback: a robot killed and rejoining, the comms
broker killed (launch restarts it), the world server killed. Every run has a hard timeout and its
whole process group is killed afterwards, so nothing hangs or lingers."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import yaml
import zenoh

from ir2swarm import wire
from ir2swarm.config import merged
from ir2swarm.maps import generate
from ir2swarm.maps.io import save_png
from ir2swarm.runtime.session import Inbox, session_config

ROBOTS = 3
TIMEOUT = 150  # s per run; a run takes ~15 s on 2 busy cores


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    path = d / "small.png"
    save_png(generate("hybrid", 5, width=250, height=250, rooms=(6, 8), long=(1, 2)), path)
    cfg = d / "faults.yaml"
    cfg.write_text("comms:\n  model: proximity\n  range: 40.0\nruntime:\n  tick_timeout: 20.0\n")
    return path, cfg


class Run:
    """One `ir2swarm launch` in its own process group, watched over Zenoh from the test."""

    def __init__(self, tmp_path: Path, map_path: Path, cfg: Path, extra=()):
        self.dir = tmp_path / "run"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ir2swarm.cli", "launch", "--no-progress", "--robots", str(ROBOTS), "--map",
             str(map_path), "--config", str(cfg), "--planner", "nearest", "--max-steps", "150", "--out",
             str(self.dir), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.deadline = time.monotonic() + TIMEOUT
        self.extra: list[subprocess.Popen] = []
        self.session = None

    def processes(self) -> dict:
        path = self.dir / "processes.json"
        while not path.exists():
            self.check_time()
            time.sleep(0.1)
        info = json.loads(path.read_text())
        return info

    def pid(self, role: str, ident: int = 0) -> int:
        procs = self.processes()["processes"]
        return next(p["pid"] for p in procs if p["role"] == role and p["id"] == ident)

    def wait_tick(self, tick: int) -> None:
        """Block until the world reports `tick` (its progress messages)."""
        info = self.processes()
        if self.session is None:
            self.session = zenoh.open(session_config("client", connect=info["connect"]))
            self.inbox = Inbox(self.session, [wire.Keys(info["run"]).progress])
        while True:
            self.check_time()
            if any(m.tick >= tick for _k, m in self.inbox.poll(0.1)):
                return

    def check_time(self) -> None:
        if time.monotonic() > self.deadline:
            pytest.fail(f"run did not get there in {TIMEOUT} s:\n{self.output()[-3000:]}")
        if self.proc.poll() is not None and not (self.dir / "summary.json").exists():
            pytest.fail(f"launch exited early ({self.proc.returncode}):\n{self.output()[-3000:]}")

    def finish(self) -> tuple[int, dict, str]:
        try:
            out, _ = self.proc.communicate(timeout=max(1.0, self.deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.close()
            pytest.fail(f"launch did not finish in {TIMEOUT} s")
        self._out = out
        return self.proc.returncode, json.loads((self.dir / "summary.json").read_text()), out

    def output(self) -> str:
        return getattr(self, "_out", "")

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None
        for p in [self.proc, *self.extra]:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            p.wait(5)


@pytest.fixture
def run_factory(tmp_path, setup):
    runs = []

    def make(extra=(), runtime: dict | None = None):
        """runtime: `runtime:` keys over the module's config, for this run only."""
        map_path, cfg = setup
        if runtime:
            cfg = tmp_path / "run.yaml"
            cfg.write_text(yaml.safe_dump(merged(yaml.safe_load(setup[1].read_text()), {"runtime": runtime})))
        runs.append(Run(tmp_path, map_path, cfg, extra=extra))
        return runs[-1]

    yield make
    for r in runs:
        r.close()


def child_logs(run_dir: Path, summary: dict) -> str:
    """Exit codes and each process log's last lines: which child held a stop up, and where."""
    tails = [f"exit codes: {summary.get('exit_codes')}"]
    for path in sorted(run_dir.glob("*.log")):
        tails.append(f"--- {path.name}:\n" + "\n".join(path.read_text(errors="replace").splitlines()[-40:]))
    return "\n".join(tails)


def no_survivors(pids) -> None:
    deadline = time.monotonic() + 5
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        alive = [p for p in alive if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.1)
    assert not alive, f"processes left behind: {alive}"


@pytest.mark.slow
def test_killed_robot_is_lost_within_a_second_and_rejoins(run_factory):
    # paced ticks: the run (3 s unpaced) must outlast the rejoining agent's start (4 s on a busy machine)
    run = run_factory(runtime={"min_tick": 0.3})
    info = run.processes()  # every process is up
    # the rejoining agent starts while robot 1 lives: it waits for its predecessor's token to go
    log = run.dir / "rejoin.log"
    with open(log, "w") as f:
        rejoin = subprocess.Popen(
            [sys.executable, "-m", "robot_agent", "--rejoin", "--id", "1", "--planner", "nearest", "--connect",
             info["connect"], "--run", info["run"], "--out", str(run.dir), *run_config_args(run)],
            stdout=f, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    run.extra.append(rejoin)
    while "still up; waiting" not in log.read_text():
        run.check_time()
        if run.proc.poll() is not None:
            pytest.fail(f"the run ended before the rejoining agent was up:\n{log.read_text()[-2000:]}")
        time.sleep(0.1)
    os.kill(run.pid("robot", 1), signal.SIGKILL)
    killed_at = time.time()
    code, summary, out = run.finish()
    rejoin.wait(30)
    rejoin_out = log.read_text()
    assert code == 0, out[-3000:]
    assert summary["success"], out[-3000:]
    r1 = summary["robots"][1]
    assert r1["status"] == "rejoined", (r1, rejoin_out[-2000:])
    assert r1["lost_tick"] is not None and r1["rejoined_tick"] >= r1["lost_tick"]
    world = json.loads((run.dir / "world.json").read_text())
    detected = world["robots"][1]["lost_at"] - killed_at
    assert detected < 1.0, f"robot loss noticed after {detected:.2f} s"
    print(f"robot loss noticed {detected * 1e3:.0f} ms after SIGKILL; lost at tick {r1['lost_tick']} of {summary['steps']}")
    report = json.loads((run.dir / "robot-1.json").read_text())
    assert report["rejoined"] and report["decisions"] > 0
    # its belief came back from the teammates: it ends knowing what the team knows
    assert r1["explored"] >= 0.95 * max(r["explored"] for r in summary["robots"])
    assert rejoin.returncode == 0, rejoin_out[-2000:]
    no_survivors([p["pid"] for p in run.processes()["processes"]] + [rejoin.pid])


def run_config_args(run: Run) -> list[str]:
    args = run.proc.args
    return ["--config", args[args.index("--config") + 1]]


@pytest.mark.slow
def test_broker_killed_is_restarted_and_the_run_completes(run_factory):
    run = run_factory()
    run.wait_tick(3)
    old = run.pid("broker")
    os.kill(old, signal.SIGKILL)
    code, summary, out = run.finish()
    assert code == 0, out[-3000:]
    assert summary["success"], out[-3000:]
    assert summary["broker"]["restarts"] == 1
    outages = summary["broker"]["outages"]
    assert len(outages) == 1 and outages[0][1] is not None and outages[0][1] >= outages[0][0], outages
    assert summary["broker"]["first_tick"] > 0  # the new broker joined mid-run
    # what was in flight died with it; every robot then resent its whole belief and graph
    for k in range(ROBOTS):
        assert json.loads((run.dir / f"robot-{k}.json").read_text())["peers_forgotten"] >= ROBOTS - 1
    print(f"broker down at tick {outages[0][0]}, back at {outages[0][1]}; shares lost with it: "
          f"{sum(r['shares_lost_with_broker'] for r in summary['robots'])}")
    assert run.pid("broker") != old
    no_survivors([p["pid"] for p in run.processes()["processes"]])


@pytest.mark.slow
def test_world_killed_stops_everything_with_a_clear_report(run_factory):
    run = run_factory()
    run.wait_tick(3)
    os.kill(run.pid("world"), signal.SIGKILL)
    t0 = time.monotonic()
    code, summary, out = run.finish()
    took = time.monotonic() - t0
    assert took < 20, "the swarm took too long to notice the world was gone"
    print(f"world killed: every process gone and launch exited {took:.1f} s later")
    assert code == 1
    assert "world-0 exited with -9" in out
    assert summary["reason"] == "process died"
    robot_codes = [summary["exit_codes"][f"robot-{k}"] for k in range(ROBOTS)]
    assert robot_codes == [3] * ROBOTS, summary["exit_codes"]
    assert "world server is gone" in (run.dir / "robot-0.log").read_text()
    # what was recorded up to the kill is one valid recording (the world's own file cut short included)
    from ir2swarm.recording import verify_recording

    verify_recording(run.dir / "recording.rrd")
    no_survivors([p["pid"] for p in run.processes()["processes"]])


def start_router(endpoint: str) -> subprocess.Popen:
    code = ("import time\nfrom ir2swarm.runtime.session import open_router\n"
            f"r = open_router({endpoint!r})\ntime.sleep(600)\n")
    return subprocess.Popen([sys.executable, "-c", code], start_new_session=True)


@pytest.mark.slow
def test_router_restart_is_survived(run_factory):
    from ir2swarm.runtime.session import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    router = start_router(endpoint)
    try:
        run = run_factory(extra=("--connect", endpoint))
        run.wait_tick(3)
        router.kill()
        router.wait(5)
        time.sleep(1.0)
        router = start_router(endpoint)  # same port: the clients reconnect by themselves
        code, summary, out = run.finish()
    finally:
        router.kill()
        router.wait(5)
    assert code == 0, out[-3000:]
    assert summary["success"], out[-3000:]
    statuses = [r["status"] for r in summary["robots"]]
    logs = "".join((run.dir / f"{name}.log").read_text()[-1500:] for name in ["world", *(f"robot-{k}" for k in range(ROBOTS))]
                   if (run.dir / f"{name}.log").exists())
    assert statuses == ["done"] * ROBOTS, logs  # nobody was taken for lost
    world = json.loads((run.dir / "world.json").read_text())
    assert world["router_outages"] >= 1


@pytest.mark.slow
def test_impaired_links_recover_by_resync(tmp_path, setup):
    """30 % loss and 2 ticks of latency on every hop: the run still completes, the gaps in belief
    deltas are noticed and closed by resync (counted in summary.json's bytes)."""
    map_path, base = setup
    cfg = tmp_path / "impaired.yaml"
    cfg.write_text(base.read_text().replace("comms:\n", "comms:\n  loss: 0.3\n  latency_ticks: 2\n"))
    run = Run(tmp_path, map_path, cfg)
    try:
        code, summary, out = run.finish()
    finally:
        run.close()
    assert code == 0, out[-3000:]
    assert summary["success"], out[-3000:]
    assert summary["messages"]["dropped"] > 0  # the loss did act
    assert sum(r["resyncs"] for r in summary["robots"]) > 0 and summary["bytes"]["resync"] > 0
    print(f"impaired: {summary['steps']} steps, dropped {summary['messages']['dropped']}, "
          f"resync {summary['bytes']['resync']} B vs deltas {summary['bytes']['map_delta'] + summary['bytes']['graph_delta']} B")


@pytest.mark.slow
def test_ctrl_c_stops_launch_at_once_and_view_merges_the_recordings(run_factory):
    run = run_factory()
    run.wait_tick(2)
    os.killpg(run.proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    t0 = time.monotonic()
    code, summary, out = run.finish()
    took = time.monotonic() - t0
    assert code == 130, out[-2000:]
    # ~1.2 s here; slack for a loaded CI box. A child stuck in a native call once outlived SIGINT
    # and SIGTERM until killed (20.8 s; now ended at HARD_EXIT_S, its stacks in its log, below)
    assert took < 4.0, f"launch took {took:.1f} s to stop:\n{out[-3000:]}\n{child_logs(run.dir, summary)}"
    assert summary["interrupted"] is True and summary["reason"] == "interrupted"
    no_survivors([p["pid"] for p in run.processes()["processes"]])
    assert not (run.dir / "recording.rrd").exists()  # merging is left to the viewer command
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    view = subprocess.run([sys.executable, "-m", "ir2swarm.cli", "view", str(run.dir)], capture_output=True,
                          text=True, timeout=60, env=env)
    assert view.returncode == 0, view.stderr
    from ir2swarm.recording import verify_recording

    verify_recording(run.dir / "recording.rrd")


STUCK_IN_CLEANUP = """
def stuck_in_final_flush():
    time.sleep(60)
while not process.stop_requested():
    time.sleep(0.01)
stuck_in_final_flush()
"""
# a native call that never returns (as a Zenoh or Rerun call can): it retries on EINTR, so
# Python's own signal handler never runs in the main thread
STUCK_IN_NATIVE_CALL = """
libc = ctypes.CDLL(None)  # a CDLL call releases the GIL, as Zenoh's and Rerun's calls do
libc.PyThread_allocate_lock.restype = ctypes.c_void_p
libc.PyThread_acquire_lock.argtypes = [ctypes.c_void_p, ctypes.c_int]
lock = libc.PyThread_allocate_lock()
libc.PyThread_acquire_lock(lock, 1)
def stuck_in_native_wait():
    libc.PyThread_acquire_lock(lock, 1)
stuck_in_native_wait()
"""


@pytest.mark.parametrize("where, body", [("stuck_in_final_flush", STUCK_IN_CLEANUP),
                                         ("stuck_in_native_wait", STUCK_IN_NATIVE_CALL)])
def test_a_process_stuck_after_its_stop_signal_exits_hard_and_says_where(where, body):
    # what every runtime process runs (ir2swarm.runtime.process), hung after SIGTERM
    code = ("import ctypes, time\nfrom ir2swarm.runtime import process\nprocess.HARD_EXIT_S = 0.5\n"
            "process.install_stop_handlers()\nprint('ready', flush=True)\n" + body)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.2)  # into the stuck call
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait(5)
    assert proc.returncode == 1, err
    assert "exiting hard" in err and where in err, err


def test_a_burst_of_stop_signals_still_ends_in_a_clean_exit():
    # Ctrl-C reaches every process of the terminal's group and launch then sends SIGTERM too: a
    # signal landing while an earlier handler runs once deadlocked that handler (on a lock it
    # held itself) until the hard exit, and one landing during interpreter shutdown killed it
    code = ("import time\nfrom ir2swarm.runtime import process\nprocess.HARD_EXIT_S = 5\n"
            "process.install_stop_handlers()\nprint('ready', flush=True)\n"
            "while not process.stop_requested():\n    time.sleep(0.001)\nprint('stopped cleanly', flush=True)\n")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(4)]
    try:
        for proc in procs:
            assert proc.stdout.readline().strip() == "ready"
        for k in range(300):
            for proc in procs:
                if proc.poll() is None:
                    with contextlib.suppress(ProcessLookupError):
                        proc.send_signal(signal.SIGINT if k % 2 else signal.SIGTERM)
        results = [proc.communicate(timeout=30) for proc in procs]
    finally:
        for proc in procs:
            proc.kill()
            proc.wait(5)
    for proc, (out, err) in zip(procs, results):
        assert proc.returncode == 0 and "stopped cleanly" in out, f"exit {proc.returncode}:\n{err[-2000:]}"


def test_a_process_whose_parent_died_stops_and_if_stuck_exits_hard(tmp_path):
    # launch SIGKILLed: its children see the parent gone, stop, and one that then hangs in its
    # cleanup still ends (with its stacks in its log) instead of living on as an orphan
    log = tmp_path / "child.log"
    child = ("import os, time\nfrom ir2swarm.runtime import process\nprocess.HARD_EXIT_S = 0.5\n"
             "process.install_stop_handlers(parent_pid=os.getppid())\nprint('ready', flush=True)\n"
             "while not process.stop_requested():\n    time.sleep(0.01)\n"
             "print('stopping', flush=True)\ndef stuck_in_final_flush():\n    time.sleep(60)\nstuck_in_final_flush()\n")
    parent = ("import subprocess, sys, time\n"
              f"p = subprocess.Popen([sys.executable, '-c', {child!r}], stdout=open({str(log)!r}, 'w'), stderr=subprocess.STDOUT)\n"
              "print(p.pid, flush=True)\ntime.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    orphan = None
    try:
        orphan = psutil.Process(int(proc.stdout.readline()))
        deadline = time.monotonic() + 30
        while "ready" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.kill()
        proc.wait(5)
        orphan.wait(timeout=15)  # the parent watch polls every 0.5 s, then 0.5 s to the hard exit
    finally:
        proc.kill()
        if orphan is not None and orphan.is_running():
            orphan.kill()
    text = log.read_text()
    assert "stopping" in text and "exiting hard" in text and "stuck_in_final_flush" in text, text
