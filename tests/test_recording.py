"""Rerun recordings: two processes' files merge into one verified recording; failures never raise."""

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import triu

from ir2swarm.belief import FREE, UNKNOWN
from ir2swarm.cli import main as cli_main
from ir2swarm.config import Config
from ir2swarm.eval.episode import exchange, views
from ir2swarm.maps import generate
from ir2swarm.planners import make_planner
from ir2swarm.recording import Recorder, merge_recordings, send_default_blueprint, verify_recording
from ir2swarm.sim import Simulator

rerun_chunk = pytest.importorskip("rerun.chunk")

RUN = "test-run-7"


def _record(tmp: Path, ticks: int = 6, every: int = 2) -> tuple[list[Path], dict]:
    """A short nearest-planner run on a small map, logged the way the runtime splits it: a world
    process (ground truth, trajectories, links) and robot 0's process (belief, graph, route)."""
    cfg = Config()
    cfg.sim.n_robots = 2
    gt = generate("hybrid", 44, width=200, height=200)
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=3)
    planners = [make_planner("nearest", i, 2, gt.shape, cfg.planner, np.random.default_rng(i), graph=cfg.graph)
                for i in range(2)]
    files = [tmp / "world.rrd", tmp / "robot-0.rrd"]
    world, robot = Recorder(RUN, "world", files[0]), Recorder(RUN, "robot-0", files[1], every=every)
    send_default_blueprint(world, 2)
    world.ground_truth(gt)
    seen = {"beliefs": []}
    for tick in range(ticks):
        exchange(planners, info)
        decisions = [p.decide(v) for p, v in zip(planners, views(sim, info))]
        world.set_tick(tick)
        robot.set_tick(tick)
        strength = sim.model.received_power(gt.free, sim.positions())
        world.links(sim.positions(), info.links, strength)
        for r in range(2):
            world.trajectory(r, sim.robots[r].position)
        g = planners[0].graph.combined
        upper = triu(g.adjacency).tocoo()
        robot.robot_belief(0, sim.robots[0].belief.grid)
        seen["beliefs"].append(sim.robots[0].belief.grid.copy())
        robot.robot_graph(0, g.xy, np.stack([upper.row, upper.col], axis=1),
                          route=[tuple(sim.robots[0].position)] + list(planners[0].route))
        robot.surplus_path(0, [(1, 1), (5, 5), (9, 2)])
        robot.scalars(0, explored=100 * info.explored[0], distance=sim.robots[0].distance, bytes_sent=info.bytes_sent)
        robot.text(f"tick {tick}")
        info = sim.step([d.target for d in decisions], [d.intent for d in decisions])
    world.close()
    robot.close()
    robot.close()  # twice is fine
    seen["gt"] = gt
    return files, seen


def _rows_by_entity(path: Path) -> dict[str, list[dict]]:
    """Every logged row of the file's recording, per entity: {column: value} with its tick."""
    out: dict[str, list[dict]] = {}
    for chunk in rerun_chunk.RrdReader(path).stream():
        rb = chunk.to_record_batch()
        batch = {name: rb.column(name).to_pylist() for name in rb.schema.names if name != "log_time"}
        for row in range(chunk.num_rows):
            out.setdefault(chunk.entity_path, []).append({k: v[row] for k, v in batch.items()})
    return out


def test_two_processes_merge_into_one_verified_recording(tmp_path):
    files, seen = _record(tmp_path)
    merged = merge_recordings(files, tmp_path / "recording.rrd")
    verify_recording(merged)

    reader = rerun_chunk.RrdReader(merged)
    stores = reader.recordings()
    assert [(s.application_id, s.recording_id) for s in stores] == [("ir2swarm", RUN)]  # one recording, not two
    assert reader.blueprints(), "the default blueprint is part of the merged file"
    rows = _rows_by_entity(merged)
    world_side = {"/world/map", "/world/start", "/world/links", "/world/robots/0/trajectory", "/world/robots/1/pose"}
    robot_side = {"/robots/0/belief", "/robots/0/graph/nodes", "/robots/0/graph/edges", "/robots/0/route",
                  "/robots/0/surplus", "/metrics/explored/0", "/logs/robot-0"}
    assert world_side | robot_side <= set(rows)

    # Map: free cells are FREE, the rest OCCUPIED, drawn as an image of the map's size.
    (gt_row,) = [r for r in rows["/world/map"] if r.get("SegmentationImage:buffer") is not None]
    (fmt,), (buffer,) = gt_row["SegmentationImage:format"], gt_row["SegmentationImage:buffer"]
    image = np.asarray(buffer, np.uint8).reshape(fmt["height"], fmt["width"])
    np.testing.assert_array_equal(image == FREE, seen["gt"].free)

    # Beliefs: only changed ones, at most every 2 ticks, and the newest one held back is written on close.
    beliefs = sorted((r["tick"], r["SegmentationImage:buffer"][0]) for r in rows["/robots/0/belief"]
                     if r.get("SegmentationImage:buffer") is not None)
    ticks = [t for t, _ in beliefs]
    assert ticks[0] == 0 and all(b - a >= 2 for a, b in zip(ticks[:-1], ticks[1:-1])), ticks
    last_tick, last = beliefs[-1]
    assert last_tick == 5  # the held-back belief of the last tick
    np.testing.assert_array_equal(np.asarray(last, np.uint8).reshape(seen["beliefs"][0].shape),
                                  seen["beliefs"][-1])
    assert (seen["beliefs"][-1] != UNKNOWN).sum() > (seen["beliefs"][0] != UNKNOWN).sum()  # it did explore

    # Graphs: at most every 5 ticks (the default), the held-back one on close.
    graph_ticks = sorted(r["tick"] for r in rows["/robots/0/graph/edges"] if r.get("LineStrips2D:strips") is not None)
    assert graph_ticks[0] == 0 and graph_ticks[-1] == 5 and len(graph_ticks) == 2, graph_ticks

    # Scalars on the tick timeline, one per tick; text logs keep their level.
    scalar_ticks = sorted(r["tick"] for r in rows["/metrics/explored/0"] if r.get("Scalars:scalars") is not None)
    assert scalar_ticks == list(range(6))
    assert [r["TextLog:level"] for r in rows["/logs/robot-0"]] == [["INFO"]] * 6


def test_unwritable_sink_never_raises(tmp_path, caplog):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with caplog.at_level(logging.WARNING, logger="ir2swarm.recording"):
        rec = Recorder(RUN, "robot-1", blocker / "sub" / "robot-1.rrd")  # parent is a file: cannot be created
        assert not rec.enabled
        rec.set_tick(1)
        rec.robot_belief(1, np.zeros((10, 10), np.uint8))
        rec.robot_graph(1, np.zeros((3, 2)), np.array([[0, 1]]), route=[(0, 0), (1, 1)])
        rec.trajectory(1, (2, 3))
        rec.links(np.zeros((2, 2)), np.ones((2, 2), bool), None)
        rec.surplus_path(1, [(0, 0), (2, 2)])
        rec.scalars(1, explored=3.0)
        rec.text("still exploring")
        send_default_blueprint(rec, 2)
        rec.close()
        rec.close()
    assert sum("disabled" in m for m in caplog.messages) == 1  # logged once


def test_bad_data_disables_the_recorder_once(tmp_path, caplog):
    rec = Recorder(RUN, "robot-0", tmp_path / "r.rrd")
    rec.set_tick(0)
    with caplog.at_level(logging.WARNING, logger="ir2swarm.recording"):
        rec.robot_graph(0, np.zeros((2, 2)), np.array([[0, 5]]))  # edge index out of range
        rec.robot_graph(0, np.zeros((2, 2)), np.array([[0, 5]]))
        rec.scalars(0, explored=1.0)
    assert not rec.enabled
    assert sum("disabled" in m for m in caplog.messages) == 1
    rec.close()


def test_merge_and_verify_fail_clearly(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing"):
        merge_recordings([tmp_path / "nope.rrd"], tmp_path / "out.rrd")
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"this is not an rrd file" * 10)
    with pytest.raises(RuntimeError, match="verifying"):
        verify_recording(junk)
    with pytest.raises(RuntimeError, match="merging"):
        merge_recordings([junk], tmp_path / "out.rrd")


def test_view_command(tmp_path, monkeypatch, capsys):
    assert cli_main(["view", str(tmp_path)]) == 2  # no recording.rrd there
    assert "no recording" in capsys.readouterr().err
    (tmp_path / "recording.rrd").write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform in ("darwin", "win32"):
        pytest.skip("a display is assumed there")
    assert cli_main(["view", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "rerun" in out and str(tmp_path / "recording.rrd") in out

    launched = []
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(subprocess, "run",
                        lambda cmd, **kw: launched.append(cmd) or subprocess.CompletedProcess(cmd, 0))
    assert cli_main(["view", str(tmp_path)]) == 0
    assert launched and Path(launched[0][0]).name == "rerun" and launched[0][1] == str(tmp_path / "recording.rrd")
    assert os.environ["DISPLAY"] == ":99"


CRASHING_ROBOT = """
import sys, time
import numpy as np
from ir2swarm.recording import Recorder
rec = Recorder(sys.argv[1], "robot-1", sys.argv[2], every=1)
grid = np.zeros((50, 50), np.uint8)
for tick in range(100000):
    rec.set_tick(tick)
    grid[tick % 50, :] = 1
    rec.robot_belief(1, grid)
    rec.scalars(1, explored=float(tick))
    time.sleep(0.005)
"""


def test_a_killed_process_still_merges(tmp_path):
    """launch merges whatever the processes left: a robot killed mid-run leaves a file without a footer."""
    crashed = tmp_path / "robot-1.rrd"
    child = subprocess.Popen([sys.executable, "-c", CRASHING_ROBOT, RUN, str(crashed)])
    try:
        deadline = time.monotonic() + 60
        while not (crashed.exists() and crashed.stat().st_size > 20_000):
            assert child.poll() is None, "the recording child exited early"
            assert time.monotonic() < deadline, "the child wrote nothing in 60 s"
            time.sleep(0.05)
    finally:
        child.kill()
        child.wait(10)
    with Recorder(RUN, "world", tmp_path / "world.rrd") as world:
        world.set_tick(0)
        world.text("world was fine")
    merged = merge_recordings([tmp_path / "world.rrd", crashed], tmp_path / "recording.rrd")
    verify_recording(merged)
    rows = _rows_by_entity(merged)
    assert {"/logs/world", "/robots/1/belief", "/metrics/explored/1"} <= set(rows)
    assert len(rows["/metrics/explored/1"]) > 5


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_sink_streams_to_a_viewer_server_and_the_file(tmp_path, caplog):
    """live=True: file and viewer at once (a headless `rerun --serve-grpc` on loopback stands in for the viewer)."""
    from ir2swarm.recording import _rerun_cli

    port = _free_port()
    # own process group: the `rerun` entry point is a Python wrapper that runs the viewer binary
    # as its child, and terminating the wrapper alone left that child serving (seen after CI runs)
    server = subprocess.Popen([_rerun_cli(), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while True:
            assert server.poll() is None, "the gRPC server exited"
            if _listening(port):
                break
            assert time.monotonic() < deadline, "the gRPC server did not listen within 30 s"
            time.sleep(0.1)
        with caplog.at_level(logging.WARNING, logger="ir2swarm.recording"):
            rec = Recorder(RUN, "world", tmp_path / "world.rrd", live=True,
                           live_url=f"rerun+http://127.0.0.1:{port}/proxy")
            for tick in range(5):
                rec.set_tick(tick)
                rec.text(f"tick {tick}")
            assert rec.enabled
            rec.close()
        assert not caplog.messages  # no failed flush: the live sink was connected
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(10)
    # the whole server is gone, the binary too: nothing listens on its port any more
    deadline = time.monotonic() + 10
    while _listening(port):
        if time.monotonic() > deadline:
            os.killpg(server.pid, signal.SIGKILL)
            pytest.fail("the viewer server still listens after it was stopped")
        time.sleep(0.1)
    verify_recording(tmp_path / "world.rrd")
    assert len(_rows_by_entity(tmp_path / "world.rrd")["/logs/world"]) == 5
