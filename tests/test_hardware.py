"""robot_agent --hardware: ROS OccupancyGrid -> belief conversion, metres <-> cells, rejection of bad
input (counted, never fatal), and a loopback run with fake robots: two `spawn`ed processes that own a
small generated map, sense it with the lidar, publish int8 grid windows (non-zero origin, 0.25 m
cells) and poses, and drive toward the goals they receive (straight, collision-checked)."""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest

from ir2swarm import wire
from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN
from ir2swarm.config import ConfigError
from robot_agent import hardware as hw

RES, ORIGIN = 0.25, (-7.5, 2.0)  # the team frame of the loopback test: not 1 m, not at zero
SENSOR_CELLS = 20
EXPLORED = 0.90  # every robot's belief must hold this share of the map's free cells
RUN_TIMEOUT = 150.0  # seconds for the loopback run (about 30-60 s on 2 busy cores)


def small_map():
    from ir2swarm.maps import generate

    return generate("hybrid", 3, width=150, height=150, rooms=(4, 6), long=(1, 2))


def frame(width=150, height=150) -> hw.MapFrame:
    return hw.MapFrame("map", width, height, RES, ORIGIN)


def grid_body(data: np.ndarray, col0: int, row0: int, res: float = RES, frame_id: str = "map", yaw: float = 0.0,
              width: int | None = None) -> dict:
    h, w = data.shape
    return {"width": w if width is None else width, "height": h, "resolution": res,
            "origin": [ORIGIN[0] + col0 * res, ORIGIN[1] + row0 * res, yaw], "data": data.astype(np.int8).ravel(),
            "frame": frame_id, "stamp": 1.0}


def write_config(path, team_size: int, **decision) -> str:
    import yaml

    cfg = {"robot": {"id": 0, "team_size": team_size, "run": "hw-test"},
           "map": {"frame": "map", "width": 150, "height": 150, "resolution": RES, "origin": list(ORIGIN)},
           "planner": {"name": "pursuit"},
           "decision": {"goal_reached_m": 0.2, "goal_timeout_s": 2.0, "share_every_s": 0.3, "link_timeout_s": 2.0,
                        "sensor_range_m": SENSOR_CELLS * RES, "clock_start": time.time(), **decision}}
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


# -- the pure core ----------------------------------------------------------------------------------

def test_occupancy_thresholds_follow_ros_map_server():
    data = np.array([-1, 0, 1, 49, 50, 51, 100], np.int8)
    assert hw.occupancy_to_states(data).tolist() == [UNKNOWN, FREE, FREE, FREE, OCCUPIED, OCCUPIED, OCCUPIED]
    assert hw.occupancy_to_states(data, occupied_from=65)[4:].tolist() == [FREE, FREE, OCCUPIED]
    for bad in (np.array([-2], np.int8), np.array([101], np.int8), np.array([0], np.uint8)):
        with pytest.raises(hw.FrameError):
            hw.occupancy_to_states(bad)


def test_metres_and_cells_use_resolution_and_origin():
    f = frame()
    assert f.cell_of(ORIGIN[0], ORIGIN[1]) == (0, 0)
    assert f.cell_of(ORIGIN[0] + 3 * RES + 0.01, ORIGIN[1] + 7 * RES - 0.01) == (3, 6)
    for cx, cy in ((0, 0), (17, 42), (149, 149)):
        assert f.cell_of(*f.centre_of(cx, cy)) == (cx, cy)
    for x, y in ((ORIGIN[0] - 0.01, ORIGIN[1]), (ORIGIN[0], ORIGIN[1] + 150 * RES), (math.nan, 3.0), (math.inf, 3.0)):
        with pytest.raises(hw.FrameError):
            f.cell_of(x, y)


def test_a_grid_window_lands_on_its_cells_and_bad_grids_are_refused():
    from ir2swarm.belief import Belief

    f = frame(20, 10)
    data = np.array([[-1, 0, 100], [20, 70, -1]])  # rows go up in y, as in ROS
    row0, col0, states = hw.place_grid(f, grid_body(data, col0=5, row0=2))
    assert (row0, col0) == (2, 5)
    belief = Belief(f.shape)
    assert hw.fold_grid(belief, row0, col0, states) == 4
    assert belief.grid[2, 5:8].tolist() == [UNKNOWN, FREE, OCCUPIED]
    assert belief.grid[3, 5:8].tolist() == [FREE, OCCUPIED, UNKNOWN]
    assert belief.free_cells == 2 and np.count_nonzero(belief.grid) == 4
    assert hw.fold_grid(belief, row0, col0, states) == 0  # nothing new the second time
    bad = {
        "wrong size": grid_body(data, 5, 2, width=4),
        "another resolution": grid_body(data, 5, 2, res=0.5),
        "rotated": grid_body(data, 5, 2, yaw=0.3),
        "another frame": grid_body(data, 5, 2, frame_id="odom"),
        "beyond the map": grid_body(data, 18, 2),
        "before the origin": grid_body(data, -1, 0),
    }
    off_raster = grid_body(data, 5, 2)
    off_raster["origin"][0] += 0.4 * RES
    bad["off the raster"] = off_raster
    for why, body in bad.items():
        with pytest.raises(hw.FrameError):
            hw.place_grid(f, body)
        assert wire.decode(wire.encode("driver/0", 1, 0, "grid", body)).body["width"] == body["width"], why


class _Publisher:
    def __init__(self):
        self.sent = []

    def put(self, raw):
        self.sent.append(wire.decode(raw))


def test_robot_counts_bad_input_and_its_goals_are_the_planners_cells_in_metres(tmp_path):
    cfg = hw.load_hardware_config(write_config(tmp_path / "robot.yaml", team_size=1))
    robot = hw.HardwareRobot(cfg)
    robot.pub_goal = _Publisher()
    gt = small_map()
    f = robot.frame
    start = gt.start_cells()[0]
    from ir2swarm.sensing import Lidar

    rows, cols, occ = Lidar(gt.free, SENSOR_CELLS).scan(start)
    occupancy = np.full(gt.shape, -1, np.int8)
    occupancy[rows, cols] = np.where(occ, 100, 0)
    now = time.monotonic()
    driver = wire.Outbox("driver", 0)
    inputs = [
        (robot.pose_key, "pose", {"x": ORIGIN[0] - 1.0, "y": 0.0, "yaw": 0.0, "frame": "map", "stamp": 0.0}),
        (robot.pose_key, "pose", {"x": 0.0, "y": 3.0, "yaw": 0.0, "frame": "odom", "stamp": 0.0}),
        (robot.grid_key, "grid", grid_body(occupancy[:10], 0, 0, width=149)),
        (robot.grid_key, "grid", grid_body(occupancy, 0, 0)),
        (robot.pose_key, "pose", dict(zip(("x", "y"), f.centre_of(*start)), yaw=0.0, frame="map", stamp=0.0)),
    ]
    for key, kind, body in inputs:
        robot.handle(key, wire.decode(driver.encode(kind, 0, body)), now)
    assert (robot.stats["rejected_pose"], robot.stats["rejected_grid"]) == (2, 1)
    assert robot.belief.free_cells == int((~occ).sum())
    assert robot.position.tolist() == [int(v) for v in start]
    nan_pose = wire.pack_value({"v": 1, "from": "driver/0", "seq": 9, "tick": 0, "kind": "pose",
                                "body": {"x": math.nan, "y": 0.0, "yaw": 0.0, "frame": "map", "stamp": 0.0}})
    with pytest.raises(wire.WireError):  # the inbox counts these and drops them
        wire.decode(nan_pose)
    assert robot.wants_decision(now)
    robot.decide(now)
    (goal,) = robot.pub_goal.sent
    assert goal.kind == "goal" and goal.sender == "robot/0" and goal.body["frame"] == "map"
    target = robot.goal["cell"]
    assert f.cell_of(goal.body["x"], goal.body["y"]) == target and gt.free[target[1], target[0]]
    assert robot.stats["goals_sent"] == 1 and not robot.wants_decision(now + 0.5)  # no new data yet


def test_config_is_strict(tmp_path):
    path = tmp_path / "robot.yaml"
    write_config(path, team_size=2)
    assert hw.load_hardware_config(path, robot_id=1).robot.id == 1
    with pytest.raises(ConfigError, match="robot.id"):
        hw.load_hardware_config(path, robot_id=2)
    path.write_text(path.read_text() + "extra: 1\n")
    with pytest.raises(ConfigError, match="extra"):
        hw.load_hardware_config(path)
    path.write_text("map: {width: 10, height: 10, resolution: -1.0}\n")
    with pytest.raises(ConfigError, match="map.resolution"):
        hw.load_hardware_config(path)


def test_example_config_loads():
    cfg = hw.load_hardware_config("configs/robot.yaml")
    assert cfg.robot.team_size >= 1 and cfg.map.occupied_from == 50


# -- loopback: fake robots + hardware agents over a real router -------------------------------------

def fake_robot(endpoint: str, robot_id: int, start: list[int], out_path: str, parent_pid: int, junk: bool) -> None:
    """A robot's own stack on a known map: lidar into an int8 grid (free cells 0..49, walls 50..100 so
    the threshold matters), windows of it and the pose published as driver/<id>, goals followed by
    straight collision-checked drives at 3 cells per 50 ms cycle."""
    from ir2swarm.config import SimConfig
    from ir2swarm.runtime.session import Inbox, client_session, publisher
    from ir2swarm.sim import Simulator

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    gt = small_map()
    sim = Simulator(SimConfig(n_robots=1, sensor_range=SENSOR_CELLS))
    sim.reset(gt, seed=0)
    sim.set_position(0, start)
    rng = np.random.default_rng(robot_id)
    occupancy = np.full(gt.shape, -1, np.int8)
    pos, end = np.array(start, float), np.array(start, float)
    report = {"goals": 0, "arrived": 0, "sensed_free": 0}
    outbox = wire.Outbox("driver", robot_id)
    deadline = time.monotonic() + RUN_TIMEOUT + 30
    with client_session(endpoint) as session:
        inbox = Inbox(session, [f"robot{robot_id}/goal"])
        pub_pose, pub_grid = publisher(session, f"robot{robot_id}/pose"), publisher(session, f"robot{robot_id}/map")
        cycle, junk_from = 0, None
        while not stop and time.monotonic() < deadline and os.getppid() == parent_pid:
            for _key, msg in inbox.poll(0.05):
                if msg.kind == "goal" and msg.sender == f"robot/{robot_id}":
                    target = [math.floor((msg.body["x"] - ORIGIN[0]) / RES), math.floor((msg.body["y"] - ORIGIN[1]) / RES)]
                    end = sim.segment_end(np.rint(pos).astype(np.int64), np.array(target)).astype(float)
                    report["goals"] += 1
            step = end - pos
            if np.hypot(*step) <= 3.0:
                report["arrived"] += int(not np.array_equal(pos, end))
                pos = end.copy()
            else:
                pos = pos + step * (3.0 / np.hypot(*step))
            cell = np.rint(pos).astype(int)
            if not gt.free[cell[1], cell[0]]:  # rounding touched a wall corner: finish the clear segment
                pos, cell = end.copy(), end.astype(int)
            rows, cols, occ = sim.lidar.scan(cell)
            occupancy[rows, cols] = np.where(occ, rng.integers(50, 101, occ.size), rng.integers(0, 50, occ.size))
            x, y = ORIGIN[0] + (cell[0] + 0.5) * RES, ORIGIN[1] + (cell[1] + 0.5) * RES
            pub_pose.put(outbox.encode("pose", cycle, {"x": x, "y": y, "yaw": 0.0, "frame": "map", "stamp": time.time()}))
            if cycle % 3 == 0:  # a window around what is known (its origin moves as the map grows)
                ys, xs = np.nonzero(occupancy >= 0)
                r0, r1, c0, c1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
                pub_grid.put(outbox.encode("grid", cycle, grid_body(occupancy[r0:r1, c0:c1], c0, r0)))
            if junk and report["goals"] and junk_from is None:
                junk_from = cycle  # the agent is listening now (it sent a goal)
            if junk_from is not None and 0 <= cycle - junk_from < 4:
                bad = {0: ("pose", {"x": -100.0, "y": 0.0, "yaw": 0.0, "frame": "map", "stamp": 0.0}),
                       1: ("grid", grid_body(occupancy[:4, :4], 0, 0, width=5)),
                       2: ("grid", grid_body(occupancy[:4, :4], 0, 0, res=0.5))}.get(cycle - junk_from)
                if bad:
                    (pub_pose if bad[0] == "pose" else pub_grid).put(outbox.encode(bad[0], cycle, bad[1]))
                else:  # NaN: encode refuses it, so pack the envelope by hand as a broken bridge would
                    pub_pose.put(wire.pack_value({"v": 1, "from": f"driver/{robot_id}", "seq": 10_000, "tick": 0,
                                                  "kind": "pose", "body": {"x": math.nan, "y": y, "yaw": 0.0,
                                                                           "frame": "map", "stamp": 0.0}}))
            cycle += 1
    report["sensed_free"] = int((occupancy[gt.free] >= 0).sum())
    with open(out_path, "w") as fh:
        json.dump(report, fh)


def _read(path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


@pytest.mark.slow
def test_two_hardware_robots_explore_a_map_through_the_router(tmp_path):
    from ir2swarm.runtime import process
    from ir2swarm.runtime.session import free_loopback_endpoint, open_router

    gt = small_map()
    starts = gt.start_cells()
    cfg_path = write_config(tmp_path / "robot.yaml", team_size=2)
    out = tmp_path / "out"
    endpoint = free_loopback_endpoint()
    router = open_router(endpoint)
    ctx = mp.get_context("spawn")
    procs: list = []
    try:
        for k in range(2):
            argv = ["--hardware", "--connect", endpoint, "--config", cfg_path, "--id", str(k), "--out", str(out)]
            procs.append(ctx.Process(target=process.child_entry, daemon=True, name=f"robot-{k}",
                                     args=("robot_agent.hardware", argv, str(tmp_path / f"robot-{k}.log"), os.getpid())))
            procs.append(ctx.Process(target=fake_robot, daemon=True, name=f"fake-{k}",
                                     args=(endpoint, k, [int(v) for v in starts[-k]], str(tmp_path / f"fake-{k}.json"),
                                           os.getpid(), k == 0)))
        for p in procs:
            p.start()
        deadline = time.monotonic() + RUN_TIMEOUT
        reports = [{}, {}]
        while time.monotonic() < deadline:
            reports = [_read(out / f"robot-{k}.json") for k in range(2)]
            if all(r.get("free_cells", 0) >= EXPLORED * gt.free_count for r in reports):
                break
            dead = [p.name for p in procs if p.exitcode is not None]
            assert not dead, f"{dead} exited early: {(tmp_path / 'robot-0.log').read_text()[-2000:]}"
            time.sleep(0.5)
        else:
            logs = "\n".join((tmp_path / f"robot-{k}.log").read_text()[-1500:] for k in range(2))
            pytest.fail(f"not explored in {RUN_TIMEOUT} s: {reports}\n{logs}")
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(15)
            if p.is_alive():
                p.kill()
                p.join(5)
        router.close()
    assert [p.exitcode for p in procs[::2]] == [0, 0]  # the agents stop cleanly on SIGTERM
    reports = [_read(out / f"robot-{k}.json") for k in range(2)]
    fakes = [_read(tmp_path / f"fake-{k}.json") for k in range(2)]
    for r, fake in zip(reports, fakes):
        assert r["free_cells"] >= EXPLORED * gt.free_count
        assert r["goals_reached"] >= 3 and r["planner_errors"] == 0 and fake["goals"] >= r["goals_reached"]
        assert r["shares_received"] > 0 and r["rejected_share"] == 0
    # sharing did part of the work: someone's belief holds more than its own robot sensed
    assert any(r["free_cells"] > f["sensed_free"] for r, f in zip(reports, fakes))
    # robot 0's stack sent a pose off the map, a NaN pose, a grid of the wrong size, one of another resolution
    assert reports[0]["rejected_pose"] == 1 and reports[0]["rejected"] == 1 and reports[0]["rejected_grid"] == 2
    assert reports[1]["rejected_pose"] == reports[1]["rejected"] == reports[1]["rejected_grid"] == 0


class _Session:
    """Records resync queries instead of sending them."""

    def __init__(self):
        self.gets = []

    def get(self, selector, handler, timeout):
        self.gets.append(selector)
        return handler


class _Query:
    def __init__(self, selector: str):
        key, _, params = selector.partition("?")
        self.key_expr, self.parameters = key, dict(p.split("=") for p in params.split(";"))
        self.replies, self.errors = [], []

    def reply(self, key, raw):
        self.replies.append(wire.decode(raw))

    def reply_err(self, payload):
        self.errors.append(payload)

    def drop(self):
        pass


def test_teammates_find_each_other_by_beacons_and_a_lost_delta_is_resynced(tmp_path):
    from ir2swarm.sensing import Lidar

    cfg_path = write_config(tmp_path / "robot.yaml", team_size=2)
    a, b = (hw.HardwareRobot(hw.load_hardware_config(cfg_path, robot_id=k)) for k in (0, 1))
    gt = small_map()
    lidar = Lidar(gt.free, SENSOR_CELLS)
    cells = gt.start_cells()
    for robot, cell in ((a, cells[0]), (b, cells[-1])):
        robot.pub_team = {1 - robot.id: _Publisher()}
        robot.session = _Session()
        robot.position, robot.pose_m = np.array(cell, np.int32), robot.frame.centre_of(*cell)
        robot.belief.observe(*lidar.scan(cell))

    def deliver(src, dst, now, lose=False):
        (msg,) = src.pub_team[dst.id].sent
        src.pub_team[dst.id].sent.clear()
        if not lose:
            dst.handle(dst.keys.team(dst.id, src.id), msg, now)
        return msg

    a.share(0.0)  # nobody heard yet: a beacon (no belief cells) that still introduces robot 0
    assert a.stats["beacons_sent"] == 1 and wire.belief_delta(deliver(a, b, 0.0).body).indices.size == 0
    assert b.connected(0.1) == [0] and b.teammates[0].position.tolist() == a.position.tolist()
    b.share(0.1)  # b hears a: its whole belief goes out
    deliver(b, a, 0.1)
    assert a.connected(0.2) == [1] and np.array_equal(a.belief.grid, np.maximum(a.belief.grid, b.belief.grid))
    a.share(0.2)
    deliver(a, b, 0.2, lose=True)  # the radio drops a's first full share
    a.belief.observe(*lidar.scan(cells[len(cells) // 2]))
    a.share(0.3)
    deliver(a, b, 0.3)  # its base is newer than what b holds of a: a gap, and b asks for a resync
    assert b.sharing.gaps == 1 and b.stats["resync_requests"] == 1
    (selector,) = b.session.gets
    query = _Query(selector)
    a.answer_resync(query, 0.4)
    (reply,) = query.replies
    b.sharing.apply_resync(0, wire.belief_delta(reply.body))
    assert np.array_equal(b.belief.grid, np.maximum(a.belief.grid, b.belief.grid))  # nothing of a's is missing
    stranger = _Query(f"{a.keys.resync(0, 1)}?since=0")
    a.answer_resync(stranger, 0.4 + 10.0)  # long after b was last heard: not connected, refused
    assert stranger.errors and not stranger.replies
    assert a.stats["rejected_share"] == b.stats["rejected_share"] == 0
