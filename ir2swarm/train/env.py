"""The training environment: the evaluation simulator with one IR2 planner per robot, IR2 rewards,
and optionally a teacher planner per robot that labels every observation (behaviour cloning,
DAgger) and can take the wheel.

It runs exactly the loop of `ir2swarm.eval.episode.run_episode` (planners swap graphs over the
live components, decide, the simulator steps), so a policy trained here meets the same sensing,
comms, graph and hop-limited motion as the baselines it is compared with. Rollout workers and the
PettingZoo wrapper (`ir2swarm.train.pettingzoo_env`) both drive this class.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ir2swarm.config import Config, planner_params
from ir2swarm.eval.episode import exchange, views
from ir2swarm.maps import GroundTruth
from ir2swarm.planners import make_planner
from ir2swarm.planners.base import Decision, Planner
from ir2swarm.planners.ir2 import IR2Planner, Prepared, heading
from ir2swarm.sim import Simulator, StepInfo
from ir2swarm.train.reward import RewardConfig, frontier_removed, pooled_frontier, step_rewards


@dataclass
class StepResult:
    rewards: np.ndarray  # [n]
    done: bool  # the task completed (every robot's map >= done_fraction)
    truncated: bool  # the step budget ran out first
    info: StepInfo
    parts: dict = field(default_factory=dict)  # reward components, summed over robots (diagnostics)


class SwarmEnv:
    def __init__(self, cfg: Config, reward: RewardConfig | None = None, teacher: str | None = None,
                 map_surplus: bool = True, policy=None):
        self.cfg = cfg
        self.reward_cfg = reward or RewardConfig()
        self.teacher_name = teacher
        self.map_surplus = map_surplus
        self.policy = policy
        self.sim: Simulator | None = None

    # -- episode -------------------------------------------------------------------------------
    def reset(self, gt: GroundTruth, n_robots: int, seed: int) -> list[Prepared | None]:
        cfg = self.cfg
        self.sim = Simulator(cfg.sim, cfg.comms)
        self.info = self.sim.reset(gt, n_robots=n_robots, seed=seed)
        n = len(self.sim.robots)
        seqs = np.random.SeedSequence(seed).spawn(2 * n)
        params = {**planner_params(cfg, "ir2"), "map_surplus": "on" if self.map_surplus else "off"}
        self.students: list[IR2Planner] = [
            IR2Planner(i, n, gt.shape, params, np.random.default_rng(seqs[i]), graph=cfg.graph, policy=self.policy)
            for i in range(n)]
        self.teachers: list[Planner] = []
        if self.teacher_name:
            self.teachers = [make_planner(self.teacher_name, i, n, gt.shape, planner_params(cfg, self.teacher_name), np.random.default_rng(seqs[n + i]),
                                          graph=cfg.graph) for i in range(n)]
            for t in self.teachers:
                # the students read their teacher's graph (one graph per robot, not two), so it is
                # built from the same believed teammate poses as an ir2 planner's own
                t.graph_uses_believed = True
        self.pool = self.students[0].graph.params.frontier_pool
        self.frontier = pooled_frontier([r.belief.grid for r in self.sim.robots], self.pool)
        return self.observe()

    @property
    def n_robots(self) -> int:
        return len(self.sim.robots)

    def observe(self) -> list[Prepared | None]:
        """Swap graphs over live links, then build every robot's observation (and teacher labels)."""
        self.views = views(self.sim, self.info, privileged=bool(self.teachers) and self.teachers[0].privileged)
        self.teacher_decisions: list[Decision] = []
        self.labels: list[int] = []
        if not self.teachers:
            exchange(self.students, self.info)
            self.prepared = [s.prepare(v) for s, v in zip(self.students, self.views)]
            return self.prepared
        exchange(self.teachers, self.info)
        self.prepared = []
        for s, t, v, r in zip(self.students, self.teachers, self.views, self.sim.robots):
            shared = r.intent.get("heading")  # broadcast at the previous decision (see step)
            d = t.decide(v)
            prep = s.prepare(v, source=t, own_goal=tuple(shared) if shared is not None else None)
            self.prepared.append(prep)
            self.teacher_decisions.append(d)
            self.labels.append(teacher_slot(t, d, prep))
        return self.prepared

    def step(self, slots: list[int], use_teacher: list[bool] | None = None) -> StepResult:
        """Apply one action slot per robot (or, where use_teacher[i], the teacher's own move)."""
        sim = self.sim
        n = self.n_robots
        use_teacher = use_teacher or [False] * n
        targets, intents, chosen = [], [], []
        for i in range(n):
            prep = self.prepared[i]
            if use_teacher[i]:
                d = self.teacher_decisions[i]
                slot = self.labels[i]
            else:
                slot = int(slots[i])
                d = self.students[i].act(self.views[i], prep, slot)
            chosen.append(slot)
            targets.append(d.target)
            if self.teachers:
                # the teachers coordinate through their own intents (claims, routes) as when they
                # drive; the heading the students read is that of the move made, whoever made it
                # (a student's act() has set it already)
                shared = d.intent.get("heading")
                if use_teacher[i] and prep is not None:
                    goal = heading(prep.graph, prep.obs, int(prep.obs.neighbor_indices[slot]))
                    shared = list(goal) if goal is not None else None
                intents.append({**self.teacher_decisions[i].intent, "heading": shared})
            else:
                intents.append(d.intent)
        before = np.array(sim.distances())
        self.info = sim.step(targets, intents)
        travelled = np.array(sim.distances()) - before
        frontier = pooled_frontier([r.belief.grid for r in sim.robots], self.pool)
        removed = frontier_removed(self.frontier, frontier, sim.positions(), self.pool, self.cfg.sim.sensor_range)
        self.frontier = frontier
        utility = np.zeros(n)
        surplus = np.zeros(n)
        for i, (prep, slot) in enumerate(zip(self.prepared, chosen)):
            if prep is not None:
                node = int(prep.obs.neighbor_indices[slot])
                utility[i] = prep.obs.features[node, 2]
                surplus[i] = prep.obs.features[node, 5]
        rc = self.reward_cfg
        scale = self.students[0].obs_params.utility_scale
        rewards = step_rewards(rc, removed, utility, surplus, travelled, self.info.done, scale)
        parts = {"frontier": float(removed.sum() / rc.frontier_div), "utility": float(utility.sum() / scale / rc.utility_div),
                 "surplus": float(rc.surplus_weight * surplus.sum()), "distance": float(-travelled.sum() / rc.distance_div)}
        return StepResult(rewards, bool(self.info.done), bool(self.info.truncated), self.info, parts)

    def metrics(self) -> dict:
        """The episode's evaluation figures (as ir2swarm.eval reports them)."""
        sim = self.sim
        dist = [round(r.distance, 2) for r in sim.robots]
        return {"success": bool(self.info.done), "steps": int(self.info.step), "distance_max": max(dist),
                "explored": [round(100.0 * e, 3) for e in self.info.explored]}


def teacher_slot(teacher: Planner, decision: Decision, prep: Prepared | None) -> int:
    """The action slot that follows the teacher: the slot holding the next graph node on its route
    (its target may be a hop part-way along an edge), else the slot nearest its target, else stay."""
    if prep is None or decision.target is None:
        return 0
    g, obs = prep.graph, prep.obs
    slots = obs.neighbor_indices[obs.neighbor_mask]
    route = list(getattr(teacher, "route", []) or [])[:3] or [decision.target]
    w = g.shape[1]
    for x, y in route:
        idx = int(g.index_of(int(y) * w + int(x)))
        hit = np.flatnonzero(slots == idx)
        if idx >= 0 and len(hit):
            return int(hit[0])
    tx, ty = decision.target
    d2 = ((g.xy[slots] - np.array([tx, ty])) ** 2).sum(1)
    return int(np.argmin(d2))
