"""One evaluation episode: a simulator, one planner per robot, the metrics of the paper's tables."""

from __future__ import annotations

import statistics
import time
from typing import Callable

import numpy as np

from ir2swarm.belief import merged_frontier
from ir2swarm.config import Config, planner_params
from ir2swarm.eval.floor import distance_floor
from ir2swarm.maps import GroundTruth
from ir2swarm.planners import make_planner
from ir2swarm.planners.base import Planner, RobotView
from ir2swarm.sim import Simulator, StepInfo


def views(sim: Simulator, info: StepInfo, privileged: bool = False) -> list[RobotView]:
    """Every robot's view; `privileged` adds the team's merged frontier (for oracle planners)."""
    comp_of = {m: comp for comp in info.components for m in comp}
    team_frontier = merged_frontier([r.belief.grid for r in sim.robots]) if privileged else None
    return [
        RobotView(r.id, len(sim.robots), sim.step_count, r.position.copy(), r.belief, r.teammates,
                  [m for m in comp_of[r.id] if m != r.id], r.distance, float(sim.cfg.sensor_range), team_frontier)
        for r in sim.robots
    ]


def exchange(planners: list[Planner], info: StepInfo) -> None:
    """Connected planners share their bulky state (graphs) over the live component. Two phases,
    as a distributed team can do it: every payload is collected first, then each receiver takes
    them in sender order (what a robot receives never changes what it sends in the same step)."""
    for comp in info.components:
        payloads = {(j, i): planners[j].share(i) for j in comp for i in comp if i != j}
        for i in comp:
            for j in comp:
                if i != j and payloads[j, i] is not None:
                    planners[i].receive(j, payloads[j, i])


def team_planner(name: str, robot_id: int, n_robots: int, gt_shape, cfg: Config, seed: int) -> Planner:
    """Robot `robot_id`'s planner for an episode seeded with `seed` (also built by `robot_agent`)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(n_robots)[robot_id])
    return make_planner(name, robot_id, n_robots, gt_shape, planner_params(cfg, name), rng, graph=cfg.graph)


def run_episode(gt: GroundTruth, planner: str, cfg: Config, seed: int,
                on_step: Callable[[Simulator, StepInfo], None] | None = None) -> dict:
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=seed)
    n = len(sim.robots)
    planners = [team_planner(planner, i, n, gt.shape, cfg, seed) for i in range(n)]
    plan_ms: list[float] = []
    connected_pairs = []
    alone_run, alone_max = [0] * n, [0] * n  # steps each robot has been / was at most without any link
    while not (info.done or info.truncated):
        exchange(planners, info)
        targets, intents = [], []
        for p, view in zip(planners, views(sim, info, privileged=planners[0].privileged)):
            t0 = time.perf_counter()
            d = p.decide(view)
            plan_ms.append((time.perf_counter() - t0) * 1e3)
            targets.append(d.target)
            intents.append(d.intent)
        info = sim.step(targets, intents)
        if n > 1:
            linked = sum(len(c) * (len(c) - 1) // 2 for c in info.components)
            connected_pairs.append(linked / (n * (n - 1) // 2))
            alone_run = alone_steps(alone_run, info.components)
            alone_max = [max(m, a) for m, a in zip(alone_max, alone_run)]
        if on_step is not None:
            on_step(sim, info)
    distance = [round(r.distance, 2) for r in sim.robots]
    explored = [round(100.0 * e, 3) for e in info.explored]
    # The paper's map-area stdev measures how evenly the work was shared: the spread of the share
    # of the map each robot sensed itself (merged beliefs are all ~100% on success).
    explored_self = [round(100.0 * r.sensed_free / gt.free_count, 3) for r in sim.robots]
    return {
        "map": gt.name,
        "seed": seed,
        "success": bool(info.done),
        "steps": info.step,
        "distance": distance,
        "distance_max": max(distance),
        # no team can finish with D below this (see ir2swarm.eval.floor)
        "distance_floor": round(distance_floor(gt.free, gt.start, cfg.sim.sensor_range), 2),
        "explored": explored,
        # robots whose own map is complete: on a failure, some but not all means the team had the
        # map and did not share it in time; none means it ran out of time exploring
        "robots_done": sum(e >= cfg.sim.done_fraction for e in info.explored),
        "explored_self": explored_self,
        "map_area_std": float(np.std(explored_self)),
        "plan_ms": statistics.median(plan_ms) if plan_ms else 0.0,
        "connected_fraction": float(np.mean(connected_pairs)) if connected_pairs else 1.0,
        # the longest time (steps) any robot spent out of contact with every teammate: the long
        # episodes are mostly a robot alone for 74-182 steps re-exploring what the team holds
        "alone_max": max(alone_max),
        "collisions": sum(r.collisions for r in sim.robots),
    }


def alone_steps(alone: list[int], components: list[list[int]]) -> list[int]:
    """Each robot's count of consecutive steps without any link, after a step with these components."""
    solo = {c[0] for c in components if len(c) == 1}
    return [a + 1 if i in solo else 0 for i, a in enumerate(alone)]


def splits(linked: np.ndarray) -> list[tuple[int, int, int]]:
    """(robot, start, end) of every split in per-step link flags `linked` ([steps, n]: robot has a
    teammate in its component): the robot is linked at step start - 1 and unlinked from start to
    end - 1 (end = len(linked) when it stays so to the episode's end)."""
    linked = np.asarray(linked, bool)
    out = []
    for i in range(linked.shape[1]):
        t = 1
        while t < len(linked):
            if linked[t - 1, i] and not linked[t, i]:
                end = t
                while end < len(linked) and not linked[end, i]:
                    end += 1
                out.append((i, t, end))
                t = end
            t += 1
    return out


def split_windows(linked: np.ndarray, long_steps: int, window: int) -> np.ndarray:
    """[steps, n] bool from per-step link flags `linked`: True on the `window` steps before each
    step where a robot loses its last link and stays unlinked for `long_steps` or more (to the
    episode's end counts; `splits`). The decisions that start a long split, found in hindsight
    (DAgger weights them, `bc.split_weight`)."""
    out = np.zeros_like(np.asarray(linked, bool))
    for i, start, end in splits(linked):
        if end - start >= long_steps:
            out[max(0, start - window):start, i] = True
    return out
