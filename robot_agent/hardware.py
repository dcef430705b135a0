"""`python -m robot_agent --hardware --connect tcp/ROUTER:7447 --config robot.yaml`: one real robot.

No world server and no broker. The robot's own stack (a ROS bridge, or anything speaking
`ir2swarm.wire`) publishes its pose and occupancy grid on configurable keys as `driver/<id>`; this
process folds them into the same `Belief` the simulated agent keeps, runs the same planner
(`ir2swarm.planners.make_planner`, so any registered planner, with the same graph code), and
publishes waypoint goals in metres in the map frame. Teammates exchange the simulated agents'
`share` messages directly through the router on `ir2/<run>/team/<dst>/<src>`, so whatever the real
radio carries arrives; missed deltas are repaired with the same resync queries.

Map conventions (ROS OccupancyGrid): data is int8, row-major from the cell at `origin` (its
lower-left corner, metres, yaw must be 0), -1 unknown, 0..100 occupancy probability in percent.
A value >= `map.occupied_from` (default 50, as ROS map_server) is OCCUPIED, 0 up to it FREE,
-1 UNKNOWN (ir2swarm.belief: UNKNOWN=0 FREE=1 OCCUPIED=2). Cell (x, y) = floor((p - origin) /
resolution); a goal is the centre of the planner's target cell. Every robot of a team uses one map
frame (`map:` in the config: size, resolution, origin), since belief deltas index its cells; a grid
may be any window of it on the same resolution and cell raster. The belief only ever gains
knowledge (merging is a max, as in the simulated team): a cell once seen occupied stays occupied.

Anything malformed (NaN/inf, a pose off the map or in another frame, a grid of the wrong size,
resolution, raster or values) is rejected, counted in the report and logged; it never stops the robot.
"""

from __future__ import annotations

import argparse
import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ir2swarm import wire
from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN, Belief, BeliefDelta, encode_delta
from ir2swarm.config import ConfigError, from_dict, read_yaml_mapping
from ir2swarm.planners import ROBOT_PLANNERS, check_robot_planner, make_planner
from ir2swarm.planners.base import RobotView
from ir2swarm.runtime import process
from ir2swarm.runtime.defaults import DEFAULT_PLANNER
from ir2swarm.sim import TeammateRecord, hop_records
from robot_agent.resync import ResyncClient
from robot_agent.sharing import BeliefSharing

ROLE = "robot"
DRIVER = "driver"
REPORT_EVERY_S = 1.0


# -- configuration (configs/robot.yaml) ---------------------------------------------------------------

@dataclass
class RobotSection:
    id: int = 0  # 0 .. team_size-1; --id overrides (one file for the whole team)
    team_size: int = 1
    run: str = "field"  # team key space: ir2/<run>/team/...; --run overrides


@dataclass
class KeysSection:
    """Zenoh keys of this robot's own stack; `{id}` is replaced by the robot id."""

    pose: str = "robot{id}/pose"  # subscribe: wire kind `pose`
    grid: str = "robot{id}/map"  # subscribe: wire kind `grid`
    goal: str = "robot{id}/goal"  # publish: wire kind `goal`


@dataclass
class MapSection:
    """The team's shared map frame (every robot the same)."""

    frame: str = "map"
    width: int = 0  # cells
    height: int = 0
    resolution: float = 0.05  # metres per cell
    origin: list[float] = field(default_factory=lambda: [0.0, 0.0])  # metres: lower-left corner of cell (0, 0)
    occupied_from: int = 50  # occupancy >= this is an obstacle (ROS map_server's 0.5)


@dataclass
class PlannerSection:
    name: str = DEFAULT_PLANNER
    knobs: dict[str, Any] = field(default_factory=dict)  # the planner's own knobs (checked by it)
    graph: dict[str, Any] = field(default_factory=dict)  # GraphParams overrides (cells)


@dataclass
class DecisionSection:
    goal_reached_m: float = 0.5  # a goal counts as reached within this radius
    goal_timeout_s: float = 30.0  # decide anew when a goal is not reached in this long (blocked)
    replan_s: float = 0.0  # also decide this often while driving (0: only at a goal or time-out)
    min_interval_s: float = 0.2  # never decide more often than this
    share_every_s: float = 1.0  # send teammates our news this often
    link_timeout_s: float = 3.0  # a teammate heard from within this is "connected"
    step_s: float = 1.0  # one planner step (teammate record ages, deadlines) in seconds
    clock_start: Optional[float] = None  # unix time of step 0; set it the same on every robot
    sensor_range_m: float = 4.0  # the robot's lidar range (the planner's sensor_range)


@dataclass
class HardwareConfig:
    robot: RobotSection = field(default_factory=RobotSection)
    keys: KeysSection = field(default_factory=KeysSection)
    map: MapSection = field(default_factory=MapSection)
    planner: PlannerSection = field(default_factory=PlannerSection)
    decision: DecisionSection = field(default_factory=DecisionSection)


def load_hardware_config(path: str | Path, robot_id: int | None = None, run: str | None = None,
                         planner: str | None = None) -> HardwareConfig:
    """robot.yaml, strictly (an unknown key or a wrong type is a ConfigError naming it)."""
    p = Path(path)
    data = read_yaml_mapping(p)
    try:
        cfg = from_dict(HardwareConfig, data)
        if robot_id is not None:
            cfg.robot.id = robot_id
        if run is not None:
            cfg.robot.run = run
        if planner is not None:
            cfg.planner.name = planner
        check_hardware_config(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return cfg


def check_hardware_config(cfg: HardwareConfig) -> None:
    r, m, d = cfg.robot, cfg.map, cfg.decision
    if r.team_size < 1 or not 0 <= r.id < r.team_size:
        raise ConfigError(f"robot.id: {r.id} is not in 0..{r.team_size - 1} (robot.team_size {r.team_size})")
    try:
        wire.check_run_id(r.run)
    except ValueError as exc:
        raise ConfigError(f"robot.run: {exc}") from None
    for name in ("pose", "grid", "goal"):
        key = getattr(cfg.keys, name).replace("{id}", str(r.id))
        if not key or any(c in key for c in "*$?#") or key.startswith("/") or key.endswith("/") or "//" in key:
            raise ConfigError(f"keys.{name}: {key!r} is not a plain Zenoh key (no wildcards, no empty chunks)")
    if m.width < 2 or m.height < 2:
        raise ConfigError(f"map.width/height: the team's map frame needs a size in cells, got {m.width}x{m.height}")
    if not (math.isfinite(m.resolution) and m.resolution > 0):
        raise ConfigError(f"map.resolution: must be > 0 metres per cell, got {m.resolution}")
    if len(m.origin) != 2 or not all(math.isfinite(v) for v in m.origin):
        raise ConfigError(f"map.origin: expected [x, y] in metres, got {m.origin}")
    if not 1 <= m.occupied_from <= 100:
        raise ConfigError(f"map.occupied_from: must be in 1..100, got {m.occupied_from}")
    check_robot_planner(cfg.planner.name, "planner.name")
    positive = ("goal_reached_m", "goal_timeout_s", "share_every_s", "link_timeout_s", "step_s", "sensor_range_m")
    for name in positive:
        if not getattr(d, name) > 0:
            raise ConfigError(f"decision.{name}: must be > 0, got {getattr(d, name)}")
    for name in ("replan_s", "min_interval_s"):
        if not getattr(d, name) >= 0:
            raise ConfigError(f"decision.{name}: must be >= 0, got {getattr(d, name)}")


# -- the pure core: map frame, grid conversion ------------------------------------------------------

class FrameError(ValueError):
    """A pose or grid that does not fit the team's map frame (rejected and counted, never fatal)."""


@dataclass(frozen=True)
class MapFrame:
    frame: str
    width: int
    height: int
    resolution: float
    origin: tuple[float, float]
    occupied_from: int = 50

    @classmethod
    def from_config(cls, m: MapSection) -> "MapFrame":
        return cls(m.frame, m.width, m.height, float(m.resolution), (float(m.origin[0]), float(m.origin[1])),
                   m.occupied_from)

    @property
    def shape(self) -> tuple[int, int]:  # the belief's (rows, cols)
        return self.height, self.width

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The (x, y) cell holding the point (x, y) metres; FrameError off the map or not finite."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise FrameError(f"position ({x}, {y}) is not finite")
        cx = math.floor((x - self.origin[0]) / self.resolution)
        cy = math.floor((y - self.origin[1]) / self.resolution)
        if not (0 <= cx < self.width and 0 <= cy < self.height):
            raise FrameError(f"position ({x:.3f}, {y:.3f}) m is cell ({cx}, {cy}), outside the "
                             f"{self.width}x{self.height} map")
        return cx, cy

    def centre_of(self, cx: int, cy: int) -> tuple[float, float]:
        """Metres of a cell's centre (where a goal for that cell points)."""
        return (self.origin[0] + (cx + 0.5) * self.resolution, self.origin[1] + (cy + 0.5) * self.resolution)


def occupancy_to_states(data: np.ndarray, occupied_from: int = 50) -> np.ndarray:
    """ROS occupancy (int8: -1 unknown, 0..100) -> belief states (uint8 UNKNOWN/FREE/OCCUPIED)."""
    data = np.asarray(data)
    if data.dtype != np.int8:
        raise FrameError(f"occupancy data must be int8, got {data.dtype}")
    if ((data < -1) | (data > 100)).any():
        raise FrameError("occupancy values must be -1 (unknown) or 0..100")
    states = np.full(data.shape, UNKNOWN, np.uint8)
    states[data >= 0] = FREE
    states[data >= occupied_from] = OCCUPIED
    return states


def place_grid(frame: MapFrame, body: dict) -> tuple[int, int, np.ndarray]:
    """Where a `grid` message lies in the team frame: (row0, col0, states [h, w]); FrameError when
    its frame, size, resolution, rotation or raster do not fit."""
    w, h = int(body["width"]), int(body["height"])
    data = body["data"]
    if body["frame"] != frame.frame:
        raise FrameError(f"grid in frame {body['frame']!r}, expected {frame.frame!r}")
    if w < 1 or h < 1 or data.size != w * h:
        raise FrameError(f"grid of {w}x{h} cells carries {data.size} values")
    res = float(body["resolution"])
    if abs(res - frame.resolution) > 1e-6 * frame.resolution:
        raise FrameError(f"grid resolution {res} m, the team map uses {frame.resolution} m")
    ox, oy, yaw = (float(v) for v in body["origin"])
    if abs(yaw) > 1e-6:
        raise FrameError(f"grid origin is rotated (yaw {yaw}); only axis-aligned grids fit the frame")
    fx, fy = (ox - frame.origin[0]) / res, (oy - frame.origin[1]) / res
    col0, row0 = round(fx), round(fy)
    if abs(fx - col0) > 1e-3 or abs(fy - row0) > 1e-3:
        raise FrameError(f"grid origin ({ox}, {oy}) is off the team map's cell raster")
    if col0 < 0 or row0 < 0 or col0 + w > frame.width or row0 + h > frame.height:
        raise FrameError(f"grid window {w}x{h} at cell ({col0}, {row0}) exceeds the {frame.width}x{frame.height} map")
    return row0, col0, occupancy_to_states(data, frame.occupied_from).reshape(h, w)


def fold_grid(belief: Belief, row0: int, col0: int, states: np.ndarray) -> int:
    """Fold a placed grid into the belief (only cells that gain knowledge); returns cells changed."""
    h, w = states.shape
    window = belief.grid[row0:row0 + h, col0:col0 + w]
    rows, cols = np.nonzero(states > window)
    if rows.size == 0:
        return 0
    occupied = states[rows, cols] == OCCUPIED
    return belief.observe(rows + row0, cols + col0, occupied)


def empty_delta(shape: tuple[int, int], version: int) -> bytes:
    """A delta that says "nothing new since `version`" (a beacon that shows no gap to its receiver)."""
    return encode_delta(BeliefDelta(shape, version, version, np.zeros(0, np.int64), np.zeros(0, np.uint8)))


# -- the robot -------------------------------------------------------------------------------------

class HardwareRobot:
    def __init__(self, cfg: HardwareConfig, seed: int = 0, out: str | None = None):
        self.cfg = cfg
        self.id, self.n = cfg.robot.id, cfg.robot.team_size
        self.name = f"{ROLE}-{self.id}"
        self.frame = MapFrame.from_config(cfg.map)
        self.keys = wire.Keys(cfg.robot.run)
        self.pose_key, self.grid_key, self.goal_key = (getattr(cfg.keys, k).replace("{id}", str(self.id))
                                                       for k in ("pose", "grid", "goal"))
        self.outbox = wire.Outbox(ROLE, self.id, wire.incarnation_seq())
        self.out = out
        self.belief = Belief(self.frame.shape)
        self.sharing = BeliefSharing(self.belief)
        rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(self.n)[self.id])
        self.planner = make_planner(cfg.planner.name, self.id, self.n, self.frame.shape, dict(cfg.planner.knobs),
                                    rng, graph=dict(cfg.planner.graph))
        self.sensor_range = cfg.decision.sensor_range_m / self.frame.resolution
        self.clock_start = cfg.decision.clock_start if cfg.decision.clock_start is not None else time.time()
        self.teammates: dict[int, TeammateRecord] = {}
        self.last_heard: dict[int, float] = {}
        self.intent: dict = {}
        self.position: np.ndarray | None = None  # cell (x, y)
        self.pose_m: tuple[float, float] | None = None
        self.distance = 0.0  # cells driven
        self.goal: dict | None = None  # {"id", "xy_m", "cell", "since"}
        self.fresh = False  # a pose or grid arrived since the last decision
        self.grids = 0
        self.last_decision = -math.inf
        self.last_share = -math.inf
        self.plan_ms: list[float] = []
        self.stats = {"decisions": 0, "goals_sent": 0, "goals_reached": 0, "goals_timed_out": 0, "no_target": 0,
                      "poses": 0, "rejected_pose": 0, "rejected_grid": 0, "rejected_share": 0, "planner_errors": 0,
                      "shares_sent": 0, "beacons_sent": 0, "shares_received": 0, "map_delta": 0, "graph_delta": 0,
                      "resync_requests": 0, "resyncs": 0, "resync_refused": 0}
        self.resyncs = ResyncClient(lambda: self.session, self.keys, self.id, self.sharing, self.stats,
                                    cfg.decision.link_timeout_s, on_bad=lambda j, why: self.reject("share", why))
        self.stop_reason: str | None = None

    def log(self, msg: str) -> None:
        process.log(self.name, msg)

    def step(self, now: float) -> int:
        return max(0, int((now - self.clock_start) / self.cfg.decision.step_s))

    def connected(self, now: float) -> list[int]:
        return sorted(j for j, t in self.last_heard.items() if now - t <= self.cfg.decision.link_timeout_s)

    # -- inputs ------------------------------------------------------------------------------------
    def handle(self, key: str, msg: wire.Message, now: float) -> None:
        driver = f"{DRIVER}/{self.id}"
        if key == self.pose_key and msg.kind == "pose" and msg.sender == driver:
            self.on_pose(msg.body, now)
        elif key == self.grid_key and msg.kind == "grid" and msg.sender == driver:
            self.on_grid(msg.body)
        elif msg.kind == "share" and msg.sender.startswith(f"{ROLE}/"):
            self.on_share(key, msg, now)
        elif key in (self.pose_key, self.grid_key):
            self.reject("pose" if key == self.pose_key else "grid", f"{msg.kind} from {msg.sender} on {key}")

    def reject(self, what: str, why: str) -> None:
        self.stats[f"rejected_{what}"] += 1
        if self.stats[f"rejected_{what}"] <= 20 or self.stats[f"rejected_{what}"] % 100 == 0:  # no log floods
            self.log(f"rejected a {what} ({self.stats[f'rejected_{what}']} so far): {why}")

    def on_pose(self, body: dict, now: float) -> None:
        try:
            if body["frame"] != self.frame.frame:
                raise FrameError(f"pose in frame {body['frame']!r}, expected {self.frame.frame!r}")
            cell = self.frame.cell_of(float(body["x"]), float(body["y"]))
        except FrameError as exc:
            self.reject("pose", str(exc))
            return
        xy_m = (float(body["x"]), float(body["y"]))
        if self.pose_m is not None:
            self.distance += math.hypot(xy_m[0] - self.pose_m[0], xy_m[1] - self.pose_m[1]) / self.frame.resolution
        self.pose_m, self.position = xy_m, np.array(cell, dtype=np.int32)
        self.stats["poses"] += 1
        self.fresh = True
        g = self.goal
        if g is not None and not g.get("reached") and math.dist(xy_m, g["xy_m"]) <= self.cfg.decision.goal_reached_m:
            g["reached"] = True
            self.stats["goals_reached"] += 1

    def on_grid(self, body: dict) -> None:
        try:
            row0, col0, states = place_grid(self.frame, body)
        except FrameError as exc:
            self.reject("grid", str(exc))
            return
        fold_grid(self.belief, row0, col0, states)
        self.grids += 1
        self.fresh = True

    def on_share(self, key: str, msg: wire.Message, now: float) -> None:
        j = msg.sender_id
        if not (0 <= j < self.n) or j == self.id or key != self.keys.team(self.id, j) or msg.body["dst"] != self.id:
            self.reject("share", f"share from {msg.sender} on {key} to {msg.body['dst']}")
            return
        try:
            delta = wire.belief_delta(msg.body)
            gap = not self.sharing.incoming(j, delta)
            record = wire.record_from_wire(msg.body["record"])
            table = {int(k): wire.record_from_wire(r) for k, r in msg.body["teammates"].items() if 0 <= int(k) < self.n}
        except (wire.WireError, ValueError) as exc:
            self.reject("share", f"from robot {j}: {exc}")
            return
        self.last_heard[j] = now
        self.stats["shares_received"] += 1
        if gap:
            self.resyncs.request(j)
        if self.position is not None:  # information hopping, the simulator's rule, over {us, j}
            hop_records(sorted((self.id, j)), {self.id: self.own_record(now), j: record},
                        {self.id: self.teammates, j: table}, self.n)
        else:
            self.teammates[j] = record
        if msg.body["graph"] is not None:
            self.planner.receive(j, msg.body["graph"])

    # -- decisions -----------------------------------------------------------------------------------
    def wants_decision(self, now: float) -> bool:
        d = self.cfg.decision
        if self.position is None or self.grids == 0 or not self.fresh or now - self.last_decision < d.min_interval_s:
            return False
        g = self.goal
        if g is None or g.get("reached"):
            return True
        if now - g["since"] >= d.goal_timeout_s:
            self.stats["goals_timed_out"] += 1
            return True
        return d.replan_s > 0 and now - self.last_decision >= d.replan_s

    def decide(self, now: float) -> None:
        self.last_decision, self.fresh = now, False
        view = RobotView(self.id, self.n, self.step(now), self.position.copy(), self.belief, self.teammates,
                         self.connected(now), self.distance, sensor_range=self.sensor_range)
        t0 = time.perf_counter()
        try:
            d = self.planner.decide(view)
        except Exception:  # one bad decision must not stop the robot; it is counted and logged
            self.stats["planner_errors"] += 1
            self.log(f"planner failed:\n{traceback.format_exc(limit=5)}")
            return
        self.plan_ms.append((time.perf_counter() - t0) * 1e3)
        self.stats["decisions"] += 1
        self.intent = dict(d.intent or {})
        if d.target is None:
            self.stats["no_target"] += 1
            self.goal = None
            return
        cell = (int(d.target[0]), int(d.target[1]))
        if not (0 <= cell[0] < self.frame.width and 0 <= cell[1] < self.frame.height):
            self.stats["planner_errors"] += 1
            self.log(f"planner target {cell} is off the map; no goal sent")
            return
        xy = self.frame.centre_of(*cell)
        goal_id = self.stats["goals_sent"] + 1
        body = {"x": xy[0], "y": xy[1], "frame": self.frame.frame, "goal_id": goal_id, "stamp": time.time()}
        self.pub_goal.put(self.outbox.encode("goal", self.step(now), body))
        self.stats["goals_sent"] = goal_id
        reached = math.dist(xy, self.pose_m) <= self.cfg.decision.goal_reached_m
        self.goal = {"id": goal_id, "xy_m": xy, "cell": cell, "since": now, "reached": reached}
        if reached:  # a goal where we stand is reached at once (the next pose or grid decides again)
            self.stats["goals_reached"] += 1

    # -- teammates ----------------------------------------------------------------------------------
    def own_record(self, now: float) -> TeammateRecord:
        return TeammateRecord(self.position.copy(), self.step(now), self.belief.free_cells, dict(self.intent))

    def share(self, now: float) -> None:
        """Our news to every teammate: a full share (belief delta, graph) to those we hear from, a
        beacon (record only, an empty delta) to the others, so they find us when the radio does."""
        self.last_share = now
        if self.position is None or self.n == 1:
            return
        t = self.step(now)
        record = wire.record_to_wire(self.own_record(now))
        table = {k: wire.record_to_wire(r) for k, r in self.teammates.items()}
        linked = set(self.connected(now))
        for k in range(self.n):
            if k == self.id:
                continue
            graph, graph_bytes = None, 0
            if k in linked:
                belief = self.sharing.outgoing(k)
                payload = self.planner.share(k)
                if payload is not None:  # same integers in narrow dtypes, packed once (see agent.share)
                    graph, graph_bytes = wire.prepack({"nodes": wire.narrow_ints(payload["nodes"]),
                                                       "edges": wire.narrow_ints(payload["edges"])})
                self.stats["shares_sent"] += 1
            else:
                belief = empty_delta(self.belief.shape, min(self.sharing.held.get(k, 0), self.belief.version))
                self.stats["beacons_sent"] += 1
            body = {"dst": k, "belief": belief, "record": record, "teammates": table, "graph": graph}
            self.pub_team[k].put(self.outbox.encode("share", t, body))
            self.stats["map_delta"] += len(belief)
            self.stats["graph_delta"] += graph_bytes

    def answer_resync(self, query, now: float) -> None:
        """A teammate's resync, answered only while we hear it (the radio is up both ways)."""
        try:
            requester = wire.resync_asker(str(query.key_expr))
            since = int(query.parameters.get("since", "0"))
            if requester not in self.connected(now):
                query.reply_err(b"not connected")
                return
            body = {"belief": self.sharing.reply_resync(since)}
            query.reply(query.key_expr, self.outbox.encode("resync", self.step(now), body))
        except ValueError as exc:
            query.reply_err(f"bad resync query: {exc}".encode())
        finally:
            query.drop()

    # -- loop ----------------------------------------------------------------------------------------
    def run(self, session) -> None:
        import zenoh

        from ir2swarm.runtime.session import Inbox, publisher

        self.session = session
        inbox = Inbox(session, [self.pose_key, self.grid_key, self.keys.team(self.id, "*")], log=self.log)
        self.inbox = inbox
        resync_q = session.declare_queryable(self.keys.resync(self.id), zenoh.handlers.FifoChannel(64))
        self.pub_goal = publisher(session, self.goal_key)
        self.pub_team = {k: publisher(session, self.keys.team(k, self.id)) for k in range(self.n) if k != self.id}
        token = session.liveliness().declare_token(self.keys.token(ROLE, self.id))
        self.log(f"{self.cfg.planner.name} planner, team of {self.n}, map {self.frame.width}x{self.frame.height} "
                 f"cells at {self.frame.resolution} m; pose {self.pose_key}, grid {self.grid_key}, goal {self.goal_key}")
        process.log_up(self.name)
        last_report = time.monotonic()
        try:
            while not process.stop_requested() and self.stop_reason is None:
                for key, msg in inbox.poll(0.02):
                    self.handle(key, msg, time.monotonic())
                now = time.monotonic()
                while (query := resync_q.try_recv()) is not None:
                    self.answer_resync(query, now)
                self.resyncs.poll()
                if self.wants_decision(now):
                    self.decide(now)
                if now - self.last_share >= self.cfg.decision.share_every_s:
                    self.share(now)
                if now - last_report >= REPORT_EVERY_S:
                    process.write_report(self.out, self.name, self.report())
                    last_report = now
        finally:
            token.undeclare()
            resync_q.undeclare()

    def report(self) -> dict:
        ms = sorted(self.plan_ms)
        inbox = getattr(self, "inbox", None)
        return {"id": self.id, "planner": self.cfg.planner.name, "stop": self.stop_reason or "signal",
                "free_cells": int(self.belief.free_cells), "known_cells": int(np.count_nonzero(self.belief.grid)),
                "distance_m": round(self.distance * self.frame.resolution, 3),
                "position": None if self.position is None else [int(v) for v in self.position],
                "plan_ms_median": ms[len(ms) // 2] if ms else None, "grids": self.grids,
                "rejected": inbox.rejected if inbox else 0, "duplicates": inbox.duplicates if inbox else 0,
                "gaps": self.sharing.gaps, "connected": self.connected(time.monotonic()), **self.stats}


# -- command line ------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    from ir2swarm.cliargs import ArgumentParser, existing_file, non_negative_int, output_dir

    p = ArgumentParser(prog="python -m robot_agent --hardware", description=__doc__.splitlines()[0])
    p.add_argument("--hardware", action="store_true", required=True, help="run one real robot (this mode)")
    p.add_argument("--connect", metavar="ENDPOINT", required=True, help="the Zenoh router, e.g. tcp/10.0.0.1:7447")
    p.add_argument("--config", metavar="YAML", required=True, type=existing_file, help="robot config (see configs/robot.yaml)")
    p.add_argument("--id", type=non_negative_int, help="robot id (overrides robot.id)")
    p.add_argument("--run", metavar="ID", help="team key space (overrides robot.run)")
    p.add_argument("--planner", help=f"overrides planner.name: one of {', '.join(sorted(ROBOT_PLANNERS))}")
    p.add_argument("--seed", type=non_negative_int, default=0, help="planner random seed")
    p.add_argument("--out", metavar="DIR", type=output_dir, help="write robot-<id>.json (every second and at exit)")
    p.add_argument("--secure", metavar="DIR|YAML", help="TLS + login with this robot's credentials (docs/security.md)")
    return p


def main(argv: list[str] | None = None, parent_pid: int | None = None) -> int:
    return process.run_cli(serve, build_parser(), argv, parent_pid)


def serve(args: argparse.Namespace) -> int:
    from ir2swarm.runtime.session import client_session

    cfg = load_hardware_config(args.config, args.id, args.run, args.planner)
    robot = HardwareRobot(cfg, seed=args.seed, out=args.out)
    with client_session(args.connect, process.credentials(args)) as session:
        robot.run(session)
    process.write_report(args.out, robot.name, robot.report())
    robot.log(f"stopped ({robot.stop_reason or 'signal'}): {robot.stats['decisions']} decisions, "
              f"{robot.stats['goals_reached']} goals reached")
    return 0
