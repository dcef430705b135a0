"""`nearest`: greedy frontier exploration with opportunistic connectivity.

Follows the classic frontier-based method (Yamauchi 1998; multi-robot form of Burgard et al. 2005,
"Coordinated multi-robot exploration"): each robot heads for the viewpoint with the best
utility per travel cost on its graph, and robots that can talk avoid goals a teammate has claimed
(the utility near a claimed goal is discounted, as in Burgard et al.). Connectivity is left to
chance: nobody detours to meet anybody.

Departures: costs are shortest paths on the IR2 hierarchical graph (not grid BFS), utility is the
IR2 node utility (visible frontier cells), claims travel as the shared intent (so they also hop
through teammates), and a robot keeps its goal unless another scores `switch_margin` better
(hysteresis against oscillating between two equal frontiers).
"""

from __future__ import annotations

import numpy as np

from ir2swarm.observation import near_any
from ir2swarm.planners.base import Decision, RobotView, check_params
from ir2swarm.planners.common import MOTION_DEFAULTS, GraphPlanner

DEFAULTS = {
    **MOTION_DEFAULTS,
    "cost_offset": 10.0,  # cells added to every path cost so nearby tiny frontiers don't dominate
    # 0 = pure nearest frontier, 1 = utility per cost; measured D on 24 hybrid maps (hops of 15 cells):
    # 1.0 -> 1273, 0.5 -> 1128, 0.25 -> 1114 (near first wins: far rich frontiers shrink en route)
    "utility_power": 0.5,
    "claim_radius": 60.0,  # a teammate's goal discounts candidates this close (cells)
    "claim_discount": 0.1,  # ... by this factor
    "claim_max_age": 40,  # ignore claims heard longer ago than this (steps)
    "switch_margin": 1.3,  # a new goal must score this many times the current one
}


class NearestFrontierPlanner(GraphPlanner):
    name = "nearest"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.knobs = check_params(self.name, self.params, DEFAULTS)
        self.goal: tuple[int, int] | None = None

    def claimed_goals(self, view: RobotView) -> np.ndarray:
        k = self.knobs
        # Lower ids choose first (Burgard et al.'s sequential assignment): yielding only to them keeps
        # two robots from swapping the same pair of goals back and forth forever.
        goals = [rec.intent["goal"] for t, rec in view.teammates.items()
                 if t < self.robot_id and rec.intent and rec.intent.get("goal") is not None
                 and view.step - rec.step <= k["claim_max_age"]]
        return np.asarray(goals, dtype=float).reshape(-1, 2)

    def scores(self, view: RobotView, g, dist: np.ndarray) -> np.ndarray:
        k = self.knobs
        score = np.where((g.utility > 0) & np.isfinite(dist),
                         g.utility.astype(float) ** k["utility_power"] / (dist + k["cost_offset"]), 0.0)
        # standing again where this robot already sensed reveals nothing in a static world
        score[np.isin(g.ids, self.visited_ids())] = 0.0
        claims = self.claimed_goals(view)
        if len(claims):
            score = np.where(near_any(g.xy, claims, k["claim_radius"]) > 0, score * k["claim_discount"], score)
        return score

    def decide(self, view: RobotView) -> Decision:
        g = self.refresh(view)
        if len(g) == 0:
            return Decision(None)
        cur = g.nearest(view.position)
        dist, pred = g.dijkstra(cur)
        score = self.scores(view, g, dist)
        if not (score > 0).any() and view.belief.frontier.any() and self.bridge_to_frontier(view):
            g = self.graph.combined
            cur = g.nearest(view.position)
            dist, pred = g.dijkstra(cur)
            score = self.scores(view, g, dist)
        best = int(np.argmax(score))
        if score[best] <= 0:
            self.goal = None
            return Decision(None, {"goal": None})
        if self.goal is not None:
            held = g.index_of(self.graph.node_id(self.goal))
            if held >= 0 and score[held] > 0 and score[best] < self.knobs["switch_margin"] * score[held]:
                best = int(held)
        self.goal = self.waypoint(g, best)
        return Decision(self.step_toward(g, pred, cur, best, view.position), {"goal": list(self.goal)})
