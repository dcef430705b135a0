"""End to end: `ir2swarm launch` as real processes on loopback, against the in-process evaluation.

Each launch runs in its own process group with a hard timeout; the group is killed on any failure,
so no test can hang or leave a process behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from ir2swarm.config import load_config
from ir2swarm.eval.harness import run_eval
from ir2swarm.maps import generate
from ir2swarm.maps.io import save_png

ROBOTS, SEED, MAX_STEPS = 3, 0, 60
LAUNCH_TIMEOUT = 180  # seconds; a run takes ~15 s on 2 busy cores


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    """A 250x250 hybrid map alone in a folder, and a proximity preset whose links come and go."""
    d = tmp_path_factory.mktemp("map")
    (d / "maps").mkdir()
    path = d / "maps" / "small.png"
    save_png(generate("hybrid", 5, width=250, height=250, rooms=(6, 8), long=(1, 2)), path)
    cfg = d / "proximity.yaml"
    cfg.write_text("comms:\n  model: proximity\n  range: 40.0\nruntime:\n  tick_timeout: 20.0\n")
    return path, cfg


def launch(args: list[str], timeout: float = LAUNCH_TIMEOUT) -> subprocess.CompletedProcess:
    proc = subprocess.Popen([sys.executable, "-m", "ir2swarm.cli", "launch", "--no-progress", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"launch did not finish in {timeout} s:\n{out[-3000:]}")
    finally:
        _kill_group(proc.pid)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, None)


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def eval_episode(map_dir: Path, cfg_path: Path, planner: str) -> dict:
    cfg = load_config(cfg_path, {"sim": {"n_robots": ROBOTS, "max_steps": MAX_STEPS},
                                 "eval": {"planner": planner, "maps": str(map_dir), "episodes": 1, "seed": SEED}})
    return run_eval(cfg, progress=False)["episodes"][0]


def assert_no_survivors(run_dir: Path) -> None:
    procs = json.loads((run_dir / "processes.json").read_text())["processes"]
    deadline = time.monotonic() + 5
    alive = [p for p in procs if psutil.pid_exists(p["pid"])]
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [p for p in alive if psutil.pid_exists(p["pid"]) and psutil.Process(p["pid"]).status() != "zombie"]
    assert not alive, f"processes left behind: {alive}"


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["nearest", "pursuit", "preplanned"])
def test_launch_matches_eval(small_map, tmp_path, planner):
    map_path, cfg_path = small_map
    run_dir = tmp_path / "run"
    done = launch(["--robots", str(ROBOTS), "--map", str(map_path), "--planner", planner, "--seed", str(SEED),
                   "--max-steps", str(MAX_STEPS), "--config", str(cfg_path), "--out", str(run_dir)])
    assert done.returncode == 0, done.stdout[-3000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    expected = eval_episode(map_path.parent, cfg_path, planner)
    assert summary["success"] and expected["success"]  # 3 robots finish the small map
    assert summary["steps"] == expected["steps"]
    assert [r["distance"] for r in summary["robots"]] == expected["distance"]
    assert [r["explored"] for r in summary["robots"]] == expected["explored"]
    assert {r["status"] for r in summary["robots"]} == {"done"}
    m = summary["messages"]
    assert m["sent"] > 0 and m["delivered"] + m["dropped"] == m["sent"] and m["rejected"] == 0
    assert 0 < summary["bytes"]["map_delta"] < summary["bytes"]["full_map_equivalent"]
    procs = json.loads((run_dir / "processes.json").read_text())["processes"]
    assert sorted((p["role"], p["id"]) for p in procs) == sorted(
        [("world", 0), ("broker", 0)] + [("robot", k) for k in range(ROBOTS)])
    assert summary["processes"]["world"] == next(p["pid"] for p in procs if p["role"] == "world")
    assert_no_survivors(run_dir)
    if planner == "nearest":  # one run checks the merged recording
        recording = pytest.importorskip("ir2swarm.recording")
        assert (run_dir / "recording.rrd").is_file()
        recording.verify_recording(run_dir / "recording.rrd")


@pytest.mark.slow
def test_launch_goes_on_when_a_robot_dies(small_map, tmp_path):
    """A robot killed mid-run is lost, not fatal: the other finishes the map alone."""
    map_path, _ = small_map
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ir2swarm.cli", "launch", "--no-progress", "--robots", "2",
                             "--map", str(map_path), "--max-steps", "500", "--out", str(run_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while not (run_dir / "processes.json").exists():
            assert proc.poll() is None and time.monotonic() < deadline, "launch never came up"
            time.sleep(0.2)
        time.sleep(1.0)
        procs = json.loads((run_dir / "processes.json").read_text())["processes"]
        victim = next(p["pid"] for p in procs if p["role"] == "robot" and p["id"] == 1)
        os.kill(victim, signal.SIGKILL)
        out, _ = proc.communicate(timeout=60)
    finally:
        _kill_group(proc.pid)
    assert proc.returncode == 0, out[-3000:]
    assert "robot-1 exited with -9" in out and "lost: robot-1" in out
    assert_no_survivors(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["reason"] == "finished" and summary["success"]
    assert [r["status"] for r in summary["robots"]] == ["done", "lost"]
    assert summary["robots"][1]["lost_tick"] is not None
