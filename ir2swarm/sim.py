"""In-process swarm simulator: ground truth, motion, sensing, links, map sharing, done check.

One step: every robot moves along a straight, collision-checked segment toward its target, senses,
then the comms model links robots; robots of one connected component (multi-hop) merge maps and
learn each other's poses, and pass on what they last heard of absent teammates (information
hopping). Training, the evaluation harness and the Zenoh world server all drive this one class;
the world server uses the finer-grained `move`, `sense`, `apply_scan` and `communicate` calls.

Map sharing is delta based: robot i remembers `synced[i, j]`, the version of j's belief it has
folded in, and receives only `j.delta_since(synced[i, j])`. Because i never loses a cell,
i ∪ delta(j since synced) = i ∪ j exactly. With link impairments (loss, latency, bandwidth) the
same deltas travel as encoded messages through `comms.Channel`, hop by hop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

from ir2swarm.belief import Belief, decode_delta, encode_delta
from ir2swarm.comms import Channel, LinkImpairments, components, make_model
from ir2swarm.config import CommsConfig, SimConfig
from ir2swarm.geometry import segments_clear
from ir2swarm.maps import GroundTruth
from ir2swarm.sensing import Lidar


@dataclass
class TeammateRecord:
    """What one robot last heard about a teammate, and when (the step it was current)."""

    position: np.ndarray
    step: int
    explored_cells: int
    intent: Optional[dict] = None


@dataclass
class Robot:
    id: int
    position: np.ndarray  # (x, y) int32 cell
    belief: Belief
    distance: float = 0.0
    collisions: int = 0
    sensed: Optional[np.ndarray] = None  # bool [H, W]: cells this robot observed itself
    sensed_free: int = 0  # free cells among them (its own share of the exploration work)
    intent: dict = field(default_factory=dict)  # what this robot's planner shares with teammates
    teammates: dict[int, TeammateRecord] = field(default_factory=dict)
    last_contact: dict[int, int] = field(default_factory=dict)  # step of last direct/multi-hop link

    def record(self, step: int) -> TeammateRecord:
        return TeammateRecord(self.position.copy(), step, self.belief.free_cells, dict(self.intent))


@dataclass
class StepInfo:
    step: int
    links: np.ndarray  # bool [n, n]
    components: list[list[int]]
    explored: list[float]
    done: bool  # every robot reached done_fraction
    truncated: bool  # max_steps reached first
    bytes_sent: int = 0


def hop_records(members: list[int], fresh: dict[int, TeammateRecord],
                tables: dict[int, dict[int, TeammateRecord]], n_robots: int) -> None:
    """Information hopping within one connected component (sorted `members`), in place: every member
    takes the fresh record of each other member, and for each absent teammate the freshest word any
    member holds (ties: the first member's). `tables[m]` is member m's id -> record table. The
    simulator and the robot agents (`robot_agent`) both call this, so their records agree."""
    for k in range(n_robots):
        if k in fresh:
            best = fresh[k]
        else:
            known = [tables[m][k] for m in members if k in tables[m]]
            if not known:
                continue
            best = max(known, key=lambda rec: rec.step)
        for m in members:
            table = tables[m]
            if m != k and (k not in table or table[k].step <= best.step):
                table[k] = best


def comms_from_config(cfg: CommsConfig):
    if cfg.model == "proximity":
        return make_model("proximity", range_cells=cfg.range)
    return make_model("signal", p_t=cfg.p_t, threshold=cfg.threshold, pl0=cfg.pl0, d0=cfg.d0,
                      gamma=cfg.gamma, gamma_obs=cfg.gamma_obs)


class Simulator:
    def __init__(self, sim: SimConfig | None = None, comms: CommsConfig | None = None):
        self.cfg = sim or SimConfig()
        self.comms_cfg = comms or CommsConfig()
        self.model = comms_from_config(self.comms_cfg)
        c = self.comms_cfg
        self.impaired = c.loss > 0 or c.latency_ticks > 0 or c.bandwidth_bytes_per_tick is not None
        self.impairments = LinkImpairments(c.loss, c.latency_ticks, c.bandwidth_bytes_per_tick)
        self.gt: GroundTruth | None = None
        self.robots: list[Robot] = []
        self.step_count = 0

    # -- episode -------------------------------------------------------------------------------
    def reset(self, gt: GroundTruth, n_robots: int | None = None, seed: int | None = None) -> StepInfo:
        n = int(n_robots if n_robots is not None else self.cfg.n_robots)
        if n < 1:
            raise ValueError(f"need at least one robot, got {n}")
        self.gt = gt
        self.rng = np.random.default_rng(seed)
        if hasattr(self.model, "resample"):
            self.model.resample(self.rng)  # X_g and K are drawn once per episode
        self.channel = Channel(self.impairments, self.rng) if self.impaired else None
        self.lidar = Lidar(gt.free, self.cfg.sensor_range)
        cells = gt.start_cells()
        pick = self.rng.choice(len(cells), size=n, replace=len(cells) < n)
        self.robots = [Robot(i, cells[k].copy(), Belief(gt.shape), sensed=np.zeros(gt.shape, dtype=bool))
                       for i, k in enumerate(pick)]
        self.synced = np.zeros((n, n), dtype=np.int64)
        self.step_count = 0
        # The relative start positions are known to everybody (paper, problem formulation).
        for r in self.robots:
            r.teammates = {o.id: o.record(0) for o in self.robots if o.id != r.id}
            r.last_contact = {o.id: 0 for o in self.robots if o.id != r.id}
        for r in self.robots:
            self.sense(r.id)
        links, comps, sent = self.communicate()
        return self._info(links, comps, sent)

    def step(self, targets: Sequence[Any], intents: Sequence[dict] | None = None) -> StepInfo:
        """Move every robot toward its target ((x, y) or None to stay), sense, share, check done."""
        if self.gt is None:
            raise RuntimeError("call reset() before step()")
        if len(targets) != len(self.robots):
            raise ValueError(f"{len(targets)} targets for {len(self.robots)} robots")
        if intents is not None:
            for r, intent in zip(self.robots, intents):
                r.intent = dict(intent or {})
        for r, target in zip(self.robots, targets):
            if target is not None:
                self.move(r.id, target)
        for r in self.robots:
            self.sense(r.id)
        self.step_count += 1
        links, comps, sent = self.communicate()
        return self._info(links, comps, sent)

    def _info(self, links, comps, sent) -> StepInfo:
        explored = [r.belief.explored_fraction(self.gt.free_count) for r in self.robots]
        done = all(e >= self.cfg.done_fraction for e in explored)
        truncated = not done and self.step_count >= self.cfg.max_steps
        return StepInfo(self.step_count, links, comps, explored, done, truncated, sent)

    # -- fine-grained calls (also used by the Zenoh world server) -------------------------------
    def move(self, robot_id: int, target) -> np.ndarray:
        """Drive straight toward `target`, stopping at the last free cell before any obstacle."""
        r = self.robots[robot_id]
        end = self.segment_end(r.position, np.asarray(target, dtype=np.int64))
        if not np.array_equal(end, np.asarray(target)):
            r.collisions += 1
        r.distance += float(math.hypot(*(end - r.position)))
        r.position = end.astype(np.int32)
        return r.position

    def segment_end(self, start: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Where a straight drive from start toward target ends: the target if the segment is clear
        (the same line-of-sight rule the graph uses for its edges, so a planned edge never collides),
        else the farthest cell along the way that a clear segment reaches."""
        free = self.gt.free
        h, w = free.shape
        start = np.asarray(start, dtype=np.int64)
        target = np.clip(np.asarray(target, dtype=np.int64), 0, [w - 1, h - 1])
        if segments_clear(free, start[None], target[None])[0]:
            return target.astype(np.int32)
        n = int(max(abs(target[0] - start[0]), abs(target[1] - start[1])))
        t = np.arange(n + 1)[:, None] / n
        cells = np.floor(start + t * (target - start) + 0.5).astype(np.int64)
        clear = segments_clear(free, np.repeat(start[None], n + 1, axis=0), cells)
        last = int(np.argmin(clear)) - 1 if not clear.all() else n
        return cells[max(last, 0)].astype(np.int32)

    def set_position(self, robot_id: int, position) -> None:
        x, y = int(position[0]), int(position[1])
        h, w = self.gt.shape
        if not (0 <= x < w and 0 <= y < h) or not self.gt.free[y, x]:
            raise ValueError(f"robot {robot_id}: position {(x, y)} is not a free cell")
        self.robots[robot_id].position = np.array([x, y], dtype=np.int32)

    def sense(self, robot_id: int) -> int:
        r = self.robots[robot_id]
        rows, cols, occ = self.lidar.scan(r.position)
        self._count_sensed(r, rows, cols, occ)
        return r.belief.observe(rows, cols, occ)

    def _count_sensed(self, r: Robot, rows, cols, occ) -> None:
        flat = rows.astype(np.int64) * self.gt.shape[1] + cols
        seen = r.sensed.reshape(-1)
        fresh = ~seen[flat]
        r.sensed_free += int(np.count_nonzero(fresh & ~occ))
        seen[flat] = True

    def apply_scan(self, robot_id: int, rows, cols, occupied) -> int:
        """Fold in a scan made outside the simulator (e.g. by a real robot)."""
        rows, cols, occupied = np.asarray(rows), np.asarray(cols), np.asarray(occupied, bool)
        self._count_sensed(self.robots[robot_id], rows, cols, occupied)
        return self.robots[robot_id].belief.observe(rows, cols, occupied)

    def communicate(self) -> tuple[np.ndarray, list[list[int]], int]:
        positions = np.stack([r.position for r in self.robots]).astype(np.float64)
        links = self.model.links(self.gt.free, positions)
        comps = components(links)
        if self.channel is None:
            sent = sum(self._sync_component(c) for c in comps if len(c) > 1)
        else:
            sent = self._exchange_impaired(links)
        self._share_records(comps)
        return links, comps, sent

    # -- map sharing ---------------------------------------------------------------------------
    def _pull(self, i: int, j: int) -> int:
        """Robot i folds in everything robot j learnt since they last synced; returns the delta size."""
        src, dst = self.robots[j].belief, self.robots[i].belief
        delta = src.delta_since(int(self.synced[i, j]))
        dst.apply_delta(delta)
        self.synced[i, j] = delta.version
        return len(delta)

    def _sync_component(self, members: list[int]) -> int:
        """Instant multi-hop sync: the first member gathers from all, then everyone pulls from it."""
        leader, cells = members[0], 0
        for j in members[1:]:
            cells += self._pull(leader, j)
        for j in members[1:]:
            cells += self._pull(j, leader)
        # every member now holds the same union, so each one contains every other as of now
        versions = [self.robots[k].belief.version for k in members]
        for j in members:
            self.synced[j, members] = versions
        return cells

    def _exchange_impaired(self, links: np.ndarray) -> int:
        """One gossip round over lossy, delayed, rate-limited links (relayed hop by hop)."""
        tick, sent = self.step_count, 0
        n = len(self.robots)
        for i in range(n):
            for j in range(n):
                if i != j and links[i, j] and not self.channel.pending(i, j):
                    delta = self.robots[i].belief.delta_since(int(self.synced[j, i]))
                    if len(delta):
                        payload = encode_delta(delta)
                        self.channel.send(i, j, payload, tick)
                        sent += len(payload)
        for src, dst, payload in self.channel.deliver(tick, links):
            delta = decode_delta(payload)
            belief = self.robots[dst].belief
            belief.apply_delta(delta)
            if delta.base_version <= self.synced[dst, src]:
                self.synced[dst, src] = max(int(self.synced[dst, src]), delta.version)
        return sent

    def _share_records(self, comps: list[list[int]]) -> None:
        step = self.step_count
        for members in comps:
            robots = [self.robots[m] for m in members]
            fresh = {r.id: r.record(step) for r in robots}
            for r in robots:
                for o in members:
                    if o != r.id:
                        r.last_contact[o] = step
            hop_records(members, fresh, {r.id: r.teammates for r in robots}, len(self.robots))

    # -- views -----------------------------------------------------------------------------------
    def positions(self) -> np.ndarray:
        return np.stack([r.position for r in self.robots])

    def distances(self) -> list[float]:
        return [r.distance for r in self.robots]
