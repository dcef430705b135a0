"""`pursuit`: frontier-cluster allocation plus pursuit of out-of-contact teammates (MTARE-style).

Follows the multi-robot TARE planner of Cao et al. ("Representation granularity enables
time-efficient autonomous exploration in large, complex worlds", Science Robotics 2023), the
*Pursuit* baseline of the IR2 paper: the unexplored space is decomposed into frontier clusters
that are allocated among the robots that can talk, every robot shares its planned route, and a
robot that has lost contact with a teammate predicts where that teammate is along its last
shared route and decides whether to pursue it, weighing the detour against the value of the map
exchange. As in MTARE, pursuit also covers the end of the mission: a robot with nothing left to
explore goes to hand its map to teammates whose map is behind.

What a robot does each decision:
1. Frontier clusters: the belief's frontier cells pooled into `cluster_block`-sized blocks, one
   cluster per block (so robots in contact, whose beliefs are merged, see the same clusters);
   the graph viewpoints (nodes with utility) are attached to the nearest cluster.
2. Allocation among the connected component: every member runs the same deterministic greedy
   assignment: score = frontier cells ** utility_power / (path cost + cost_offset), costs from
   each member's nearest node by Dijkstra on this robot's graph; the best (robot, cluster) pair
   is fixed first (ties by robot id), its cluster and those within `assign_radius` are discounted
   for the rest. A robot's current goal cluster gets a `switch_margin` bonus (hysteresis; the goal
   of a teammate comes from its shared intent, so everybody applies the same bonus). Clusters
   near an out-of-contact teammate's shared route, goal and tour are discounted (it has explored
   or will explore them).
3. Pursuit: for each out-of-contact teammate k, predict its position along its last shared route
   (one point per step: the shared route is cut into the hops it is driven in; past the route
   end along its shared tour at its shared average speed, clamped at the end). Pursue the k with
   the largest positive value - detour, where
       value  = value_give * (own explored cells - k's last known explored cells)
              + value_get * (k's shared discovery rate * steps since contact, capped)
       detour = d(me, k) + d(k, my goal) - d(me, my goal)    (graph paths; d(me, k) with no goal)
   A robot with nothing to explore pursues the nearest teammate whose map is behind its own.
   (The value weights default to 0: on the hybrid preset, detours taken while frontier is left
   cost more travel than the exchange saved; see DEFAULTS for the measurements.)
   When the robot reaches the predicted spot and k is not in contact, it walks along k's route
   toward k's goal for at most `search_steps` decisions, then gives k up until fresher news of it
   arrives (through a teammate, by information hopping).

Shared intent (hops on to teammates with the robot's pose): goal, planned route (waypoints from
the position at planning time), the step it was planned, explored cells, average speed,
discovery rate, a short tour of the clusters after the goal, the mode and whom it pursues.

Departures from MTARE: no 3-D local TARE layer and no exact VRP (the allocation is a greedy
assignment of one cluster per robot, the ordering of the remaining clusters is a greedy nearest
chain); costs are shortest paths on the IR2 hierarchical graph; exploration sub-volumes are
belief frontier blocks instead of TARE's grid of cuboid subspaces; the value of an exchange is
measured in map cells (own surplus + estimated teammate gain) converted to travel by fixed weights
instead of MTARE's explored-volume bookkeeping; only one connected robot pursues a given teammate.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from ir2swarm.allocation import greedy_assign  # noqa: F401  (pursuit's allocation step; tests import it here)
from ir2swarm.belief import FREE
from ir2swarm.observation import cohesion_factor
from ir2swarm.planners.base import Decision, RobotView, check_params
from ir2swarm.planners.common import MOTION_DEFAULTS, GraphPlanner, search_post, split_route
from ir2swarm.sim import TeammateRecord

DEFAULTS = {
    **MOTION_DEFAULTS,
    # -- frontier clusters and their allocation
    "cluster_block": 40,  # frontier cells are pooled into clusters of this many cells square
    "cluster_min_cells": 3,  # blocks with fewer frontier cells are no cluster
    "cost_offset": 10.0,  # cells added to every path cost so nearby tiny clusters don't dominate
    "utility_power": 1.0,  # score = frontier cells ** power / (path cost + offset); 0 = nearest
    "assign_radius": 60.0,  # clusters this close to an assigned one are discounted for the rest
    "assign_discount": 0.1,  # ... by this factor
    "voronoi_discount": 0.3,  # clusters another robot (in contact or predicted) is nearer to ...
    "voronoi_margin": 20.0,  # ... by this path length score this much
    "claim_max_age": 30,  # absent teammates heard from within this many steps claim their plans
    "claim_discount": 0.2,  # clusters of an absent teammate's goal / tour score this much
    "goal_bonus": 1.5,  # a robot's current goal cluster scores this many times more (hysteresis)
    "seed_radius": 40.0,  # ... the cluster within this of its goal
    "idle_helps": True,  # a robot left without a cluster heads for the best one anyway
    "tour_length": 4,  # clusters after the goal shared as the planned tour
    "share_clusters": 24,  # frontier clusters shared (nearest first) for teammates searching for us
    # -- pursuit
    # Detours while there is frontier to explore: measured net-negative on 24 hybrid maps (eval
    # seed 7; D with give = get = 0.005 and waste 1: 1358; give = get = 0, waste 1: 1246; with
    # waste 0, give = get = 0.002: 1218, 0.001: 1223, 0: 1141), so off by default: robots pursue
    # teammates once their own work runs out (see choose_pursuit).
    "value_give": 0.0,  # travel cells one map cell we would hand over is worth
    "value_get": 0.0,  # travel cells one map cell the teammate found since contact is worth
    "gain_cap_steps": 20,  # the teammate's finds are estimated for at most this many steps
    "value_waste": 0.0,  # travel cells one cell of planned travel a meeting would save is worth
    "known_radius": 30,  # a teammate's destination with none of our frontier this close is explored
    "seen_radius": 60.0,  # viewpoints this close to an absent teammate's path since contact ...
    "seen_discount": 0.2,  # ... were likely seen by it: they score this much
    "trust_steps": 5.0,  # a prediction held at the end of a plan loses value with this time constant
    "min_age": 3,  # teammates out of contact for fewer steps are not pursued while exploring
    "pursue_margin": 0.8,  # an ongoing pursuit continues while value >= margin * detour
    "behind_fraction": 0.98,  # with nothing to explore, pursue teammates below this share of our map
    "reach_radius": 25.0,  # a predicted spot or search point counts as reached within this path length
    "search_steps": 12,  # decisions spent searching along a vanished teammate's plan
    "retry_after": 15,
    "ambush_pace": 0.7,  # with nothing to explore, expect a teammate to move this share of its speed ...
    "ambush_slack": 3.0,  # ... and wait for it where we can be this many steps after it at the latest
    "ambush_wait": 8.0,  # ... staying this many steps past its expected arrival  # steps before a teammate given up is pursued again without fresher news
    # Search posts (not in MTARE; off = 0), as the `ir2` planner's `handover_post_age`: a robot
    # whose map is complete waits for a teammate whose news is older than this many steps at the
    # centre of its own region of the map (`search_posts`, by id among the others) instead of
    # along the teammate's stale plan, and every such robot goes, linked or not. Off: the
    # baseline stays MTARE's. Measured as the fairness control of the ir2 rule (session 30, hybrid
    # seeds 0, 2-5, 500 maps): at 60, 99.4 % / 1184.3 against 99.2 % / 1190.7, -6.4 +- 2.9 cells.
    "ambush_post_age": 0,
    "ambush_post_region": "map",  # as the ir2 planner's handover_post_region: "map" or "unseen"
    "ambush_post_cover": 0.0,  # as the ir2 planner's handover_post_cover: 0 region centres, R > 0 coverage
    # -- cohesion (not in MTARE; off = 0): viewpoints far from every teammate score less, so a team
    # stays loosely together and meets sooner. A teacher option for the learnt policy; the baseline
    # runs without it. Hybrid, 100 maps of eval seed 0 (D): off 1173, radius 120 / length 120:
    # 1140 (map by map -33 +- 25); 60 / 60 and 40 / 30 (50 maps of seed 1): no better, 19 % worse.
    "cohesion_radius": 0.0,
    "cohesion_length": 120.0,
}

EXPLORE, PURSUE, SEARCH, AMBUSH, IDLE = "explore", "pursue", "search", "ambush", "idle"


# -- prediction -------------------------------------------------------------------------------------
def intent_path(intent: dict | None) -> np.ndarray:
    """A teammate's planned route followed by its tour, as (L, 2) float xy ((0, 2) if none)."""
    if not intent:
        return np.zeros((0, 2))
    pts = list(intent.get("route") or [])
    if not pts and intent.get("goal") is not None:
        pts = [intent["goal"]]
    pts += list(intent.get("tour") or [])
    return np.asarray(pts, dtype=float).reshape(-1, 2)


def plan_progress(rec, now: int, default_speed: float) -> tuple[np.ndarray, int, float, float]:
    """A teammate's shared plan as one polyline (route, then tour), the index of its last route
    point (its goal), how far along it (path length) the teammate is believed to be at `now`, and
    how many steps ago it should have finished the plan (<= 0 while it is still on it).

    Along the route it advances one waypoint per step since the step the route was planned
    (waypoint i is reached at step planned + i: the shared route holds one point per decision),
    past the route's end along the tour at its shared speed (cells per step; `default_speed` when
    unshared), clamped at the end. Without a route the polyline is its last known position."""
    intent = rec.intent or {}
    route = np.asarray(intent.get("route") or [], dtype=float).reshape(-1, 2)
    elapsed = max(0, int(now) - int(intent.get("planned", rec.step)))
    if len(route) == 0:
        return np.asarray(rec.position, dtype=float)[None, :2], 0, 0.0, float(elapsed)
    tour = np.asarray(intent.get("tour") or [], dtype=float).reshape(-1, 2)
    poly = np.vstack([route, tour])
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
    end = len(route) - 1
    speed = max(float(intent.get("speed") or default_speed), 1e-6)
    overdue = elapsed - end - (cum[-1] - cum[end]) / speed
    if elapsed <= end:
        return poly, end, float(cum[elapsed]), float(overdue)
    return poly, end, float(min(cum[-1], cum[end] + (elapsed - end) * speed)), float(overdue)


def predict_position(rec, now: int, default_speed: float) -> np.ndarray:
    """Where teammate `rec` (a TeammateRecord) is believed to be at step `now` (see plan_progress)."""
    poly, _, s, _ = plan_progress(rec, now, default_speed)
    return along(poly, s)


def segment_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Euclidean distance from point p to polyline poly."""
    p = np.asarray(p, float)[:2]
    if len(poly) == 1:
        return float(np.hypot(*(p - poly[0])))
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-9), 0.0, 1.0)
    return float(np.hypot(*(a + t[:, None] * ab - p).T).min())


def along(poly: np.ndarray, distance: float) -> np.ndarray:
    """The point `distance` cells along polyline `poly` (clamped at its ends)."""
    if len(poly) == 1 or distance <= 0:
        return poly[0].copy()
    seg = np.hypot(*np.diff(poly, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if distance >= cum[-1]:
        return poly[-1].copy()
    i = int(np.searchsorted(cum, distance, side="right")) - 1
    t = (distance - cum[i]) / seg[i] if seg[i] > 0 else 0.0
    return poly[i] + t * (poly[i + 1] - poly[i])


def reachable_nearest(g, dist: np.ndarray, xy) -> int:
    """The graph node nearest (Euclidean) to xy among those reachable (finite `dist`); -1 if none.
    (The nearest node may sit in a dense box around a teammate's believed position that is not
    connected to the rest of our graph.)"""
    ok = np.flatnonzero(np.isfinite(dist))
    if ok.size == 0:
        return -1
    return int(ok[int(((g.xy[ok] - np.asarray(xy, dtype=float)[:2]) ** 2).sum(1).argmin())])


def extended_chain(rec, now: int, default_speed: float, pace: float) -> tuple[np.ndarray, int, np.ndarray, float, float]:
    """A teammate's shared plan extended by the frontier clusters it shared (nearest first from
    the plan's end: it must see them all to finish), with the cumulative path length of each
    point, and where along it the teammate is expected now, moving past its plan at `pace` times
    its speed. Returns (chain, index of its goal, cumulative length, progress, speed used)."""
    intent = rec.intent or {}
    poly, last_route, at, overdue = plan_progress(rec, now, default_speed)
    front = np.asarray(intent.get("frontier") or [], float).reshape(-1, 2)
    chain = np.vstack([poly, front[nearest_chain(poly[-1], front, len(front))]]) if len(front) else poly
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(chain, axis=0).T))])
    speed = max(float(intent.get("speed") or default_speed), 1.0) * pace
    return chain, last_route, cum, at + max(0.0, overdue) * speed, speed


# -- clusters and allocation --------------------------------------------------------------------------
def frontier_clusters(frontier: np.ndarray, block: int, min_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Frontier cells pooled per block: (C, 2) representative xy (the block's frontier cell nearest
    its frontier centroid) and (C,) cell counts, ordered by block index (deterministic)."""
    ys, xs = np.nonzero(frontier)
    if xs.size == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    nbx = -(-frontier.shape[1] // block)
    key = (ys // block) * nbx + xs // block
    order = np.argsort(key, kind="stable")
    key, xs, ys = key[order], xs[order], ys[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    counts = np.diff(np.r_[starts, key.size])
    mx = np.add.reduceat(xs, starts) / counts
    my = np.add.reduceat(ys, starts) / counts
    d2 = (xs - np.repeat(mx, counts)) ** 2 + (ys - np.repeat(my, counts)) ** 2
    reps = np.empty((len(starts), 2), np.int64)
    for c, (s, n) in enumerate(zip(starts, counts)):
        j = s + int(np.argmin(d2[s : s + n]))
        reps[c] = xs[j], ys[j]
    keep = counts >= min_cells
    return reps[keep], counts[keep]


def nearest_chain(start: np.ndarray, points: np.ndarray, n: int) -> list[int]:
    """Indices of up to n points visited greedily nearest-first (Euclidean) from `start`."""
    left = list(range(len(points)))
    out, at = [], np.asarray(start, float)
    while left and len(out) < n:
        j = min(left, key=lambda i: (float(((points[i] - at) ** 2).sum()), i))
        out.append(j)
        left.remove(j)
        at = points[j]
    return out


class PursuitPlanner(GraphPlanner):
    name = "pursuit"
    DEFAULTS = DEFAULTS  # subclasses extend the knobs

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.knobs = check_params(self.name, self.params, self.DEFAULTS)
        self.check_post_region("ambush_post_region", self.knobs["ambush_post_region"])
        self.check_post_cover("ambush_post_cover", self.knobs["ambush_post_cover"])
        self.goal: tuple[int, int] | None = None
        self.mode = EXPLORE
        self.pursuit: dict | None = None  # {"k", "phase", "steps", "rec_step", "path", "idx"}
        self.gave_up: dict[int, tuple[int, int]] = {}  # teammate -> (record step, retry step)
        self.searched: dict[int, tuple[int, list]] = {}  # teammate -> (record step, points searched)
        self.rate = 0.0  # EMA of cells gained per step by own sensing
        self._last_free = 0
        self.tour: list[list[int]] = []
        self.frontier_list: list[list[int]] = []  # our frontier clusters, nearest first (shared)
        self.last_shared: TeammateRecord | None = None  # our record as teammates last got it
        self._outgoing: TeammateRecord | None = None  # our record as of the last decision
        self.last_plan: dict[str, Any] = {}  # what the last decision saw (tests, debugging)
        self._last_move: tuple[tuple[int, int], tuple[int, int]] | None = None  # (from, target)

    # -- helpers ------------------------------------------------------------------------------------
    def drop_blocked_edge(self, here: tuple[int, int]) -> None:
        """The last move stopped short of its target (the simulator's straight-line motion could not
        pass, e.g. a diagonal squeeze between two wall corners that a bridge chain took): drop that
        global edge so the route is planned around it instead of retried forever."""
        if self._last_move is None:
            return
        start, target = self._last_move
        self._last_move = None
        if here == target:
            return
        gg, nid = self.graph.globals, self.graph.node_id
        for a in {start, here}:
            if nid(a) in gg.adj and nid(target) in gg.adj[nid(a)]:
                gg.remove_edge(nid(a), nid(target))
                gg.commit()
                self.graph._combined = None
        self.route = []

    def move(self, g, pred, cur, goal, view: RobotView) -> tuple[int, int] | None:
        nxt = self.step_toward(g, pred, cur, goal, view.position)
        here = (int(view.position[0]), int(view.position[1]))
        self._last_move = (here, (int(nxt[0]), int(nxt[1]))) if nxt is not None else None
        return nxt

    def speed(self, view: RobotView) -> float:
        """Own average path length per step (the default for teammates that did not share theirs)."""
        return view.distance / view.step if view.step > 0 and view.distance > 0 else 20.0

    def intent(self, view: RobotView, route_from: tuple[int, int] | None, done: bool) -> dict:
        route = split_route([route_from] + self.route, self.max_hop) if route_from is not None and self.route else []
        out = {
            "goal": list(self.goal) if self.goal is not None else None,
            "route": route,
            "planned": int(view.step),
            "explored": int(view.belief.free_cells),
            "speed": round(self.speed(view), 2),
            "rate": round(self.rate, 1),
            "tour": self.tour,
            "frontier": self.frontier_list,
            "mode": self.mode,
            "pursue": self.pursuit["k"] if self.pursuit else None,
            "done": bool(done),
        }
        self._outgoing = TeammateRecord(np.asarray(view.position).copy(), view.step + 1, view.belief.free_cells, out)
        return out

    # -- exploration ---------------------------------------------------------------------------------
    def seed_cluster(self, goal, reps: np.ndarray) -> int:
        """The cluster a robot's current goal belongs to (-1 if none is close)."""
        if goal is None or len(reps) == 0:
            return -1
        d2 = ((reps - np.asarray(goal, dtype=float)[:2]) ** 2).sum(1)
        c = int(d2.argmin())
        return c if d2[c] <= self.knobs["seed_radius"] ** 2 else -1

    def claimed(self, view: RobotView, reps: np.ndarray) -> np.ndarray:
        """bool (C,): clusters an absent teammate heard from recently plans to explore (the cluster
        of its goal, those near its shared tour)."""
        k_ = self.knobs
        out = np.zeros(len(reps), bool)
        if len(reps) == 0:
            return out
        for k, rec in view.teammates.items():
            if k in view.connected or view.step - rec.step > k_["claim_max_age"] or not rec.intent:
                continue
            if rec.intent.get("mode") != EXPLORE:
                continue
            c = self.seed_cluster(rec.intent.get("goal"), reps)
            if c >= 0:
                out[c] = True
            tour = np.asarray(rec.intent.get("tour") or [], float).reshape(-1, 2)
            if len(tour):
                out |= ((reps[:, None, :] - tour[None]) ** 2).sum(-1).min(1) <= k_["seed_radius"] ** 2
        return out

    def seen_path(self, view: RobotView, k: int) -> np.ndarray:
        """The part of absent teammate k's shared plan it has travelled by now (from where it was
        last heard of to its predicted position): what it has seen since."""
        rec = view.teammates[k]
        poly, _, at, _ = plan_progress(rec, view.step, self.speed(view))
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
        return np.vstack([np.asarray(rec.position, float)[None, :2], poly[cum <= at], along(poly, at)[None]])

    def seen_by_absent(self, view: RobotView, pts: np.ndarray) -> np.ndarray:
        """bool (M,): points within seen_radius of an absent teammate's path since contact."""
        out = np.zeros(len(pts), bool)
        for k, rec in view.teammates.items():
            if k in view.connected or not rec.intent or rec.intent.get("mode") != EXPLORE:
                continue
            path = self.seen_path(view, k)
            a, b = path[:-1], path[1:]
            ab = b - a
            t = np.clip((((pts[:, None, :] - a[None]) * ab[None]).sum(-1)) / np.maximum((ab * ab).sum(1), 1e-9)[None], 0, 1)
            d = np.hypot(*np.moveaxis(a[None] + t[..., None] * ab[None] - pts[:, None, :], -1, 0)).min(1)
            out |= d <= self.knobs["seen_radius"]
        return out

    def viewpoint_weights(self, view: RobotView, vxy: np.ndarray) -> np.ndarray:
        """Extra per-viewpoint score factors: 1, or with `cohesion_radius` > 0 exp(-(d - radius) /
        cohesion_length) for a viewpoint d > radius (straight line) from every teammate, linked
        ones where they are, absent ones heard within claim_max_age where they are predicted (the
        privileged oracle discounts more)."""
        radius = float(self.knobs["cohesion_radius"])
        if radius <= 0 or len(vxy) == 0:
            return np.ones(len(vxy))
        anchors = [np.asarray(view.teammates[k].position[:2], float) for k in view.connected if k in view.teammates]
        anchors += [predict_position(rec, view.step, self.speed(view))[:2] for k, rec in sorted(view.teammates.items())
                    if k not in view.connected and view.step - rec.step <= self.knobs["claim_max_age"]]
        return cohesion_factor(np.asarray(vxy, float), anchors, radius, float(self.knobs["cohesion_length"]))

    def scores(self, cost: np.ndarray, counts: np.ndarray, claimed: np.ndarray, rivals: np.ndarray) -> np.ndarray:
        """Cluster scores per team row: frontier cells per path cost, discounted where an absent
        teammate claimed the cluster or another robot (`rivals`: every row's costs, team then
        predicted absentees) is clearly nearer."""
        k = self.knobs
        S = np.where(np.isfinite(cost), counts[None, :].astype(float) ** k["utility_power"] / (cost + k["cost_offset"]), 0.0)
        S[:, claimed] *= k["claim_discount"]
        if k["voronoi_discount"] < 1.0 and len(rivals) > 1:
            for row in range(len(cost)):
                others = np.delete(rivals, row, axis=0)
                S[row, (others + k["voronoi_margin"] < cost[row]).any(0)] *= k["voronoi_discount"]
        return S

    # -- pursuit ----------------------------------------------------------------------------------------
    def pursuit_candidates(self, view: RobotView, g, D_me: np.ndarray, goal: int, D_goal: np.ndarray | None,
                           predicted: dict) -> list[dict]:
        """Per absent teammate k: predicted node, path length to it, exchange value and detour."""
        k_ = self.knobs
        mine = view.belief.free_cells
        chasers = {}  # teammate -> lowest connected id pursuing it (from their last intent)
        for r in view.connected:
            t = (view.teammates[r].intent or {}).get("pursue")
            if t is not None:
                chasers[t] = min(chasers.get(t, r), r)
        out = []
        for k in sorted(predicted):
            rec = view.teammates[k]
            ours = self.pursuit is not None and self.pursuit["k"] == k
            if k in chasers and not (ours and self.robot_id < chasers[k]) and not self.post_stale(view, k):
                continue  # a teammate in contact already goes for it
            gu = self.gave_up.get(k)
            if gu is not None and rec.step <= gu[0] and view.step < gu[1]:
                continue
            intent = rec.intent or {}
            age = view.step - rec.step
            node = reachable_nearest(g, D_me, predicted[k])
            d_k = float(D_me[node])
            if not np.isfinite(d_k):
                continue
            surplus = max(0, mine - rec.explored_cells)
            gain = 0.0 if intent.get("done") else float(intent.get("rate", 0.0)) * min(age, k_["gain_cap_steps"])
            value = k_["value_give"] * surplus + k_["value_get"] * gain
            # the travel a meeting would save: k heading for places our map already holds, and our
            # own trip to a goal k has most likely seen on its way since contact
            poly, last_route, at, overdue = plan_progress(rec, view.step, self.speed(view))
            theirs = self.wasted_plan(view, poly, last_route, at) if intent.get("mode") == EXPLORE else 0.0
            ours = 0.0
            if goal >= 0 and age >= k_["min_age"]:
                if segment_distance(g.xy[goal], self.seen_path(view, k)) <= k_["seen_radius"]:
                    ours = float(D_me[goal])
            value += k_["value_waste"] * (theirs + ours)
            # past the end of its shared plan the prediction is a guess: trust it less and less
            confidence = 1.0 if overdue <= 0 else float(np.exp(-overdue / k_["trust_steps"]))
            value *= confidence
            if ours > 0 or goal < 0 or D_goal is None:
                detour = d_k  # the goal is (probably) no use any more: going to k replaces it
            else:
                detour = d_k + float(D_goal[node]) - float(D_me[goal])
            out.append({"k": k, "node": node, "dist": d_k, "value": value, "detour": max(0.0, detour), "age": age,
                        "surplus": surplus, "waste": (theirs, ours), "pos": predicted[k]})
        return out

    def wasted_plan(self, view: RobotView, poly: np.ndarray, last_route: int, at: float) -> float:
        """Path length a teammate still plans to travel to destinations (its goal, its tour) where
        our belief shows no frontier any more: somebody explored them, its trip there is wasted."""
        r = int(self.knobs["known_radius"])
        f = view.belief.frontier
        h, w = f.shape
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
        waste, start = 0.0, at
        for j in range(last_route, len(poly)):
            if cum[j] <= at:
                continue
            x, y = int(poly[j, 0]), int(poly[j, 1])
            if not f[max(0, y - r) : min(h, y + r + 1), max(0, x - r) : min(w, x + r + 1)].any():
                waste += cum[j] - start
            start = cum[j]
        return float(waste)

    def choose_pursuit(self, view: RobotView, cands: list[dict], goal: int) -> dict | None:
        """Whom to pursue now (None: explore). With nothing to explore, the nearest teammate whose
        map is behind ours; otherwise the best value - detour > 0 (an ongoing pursuit needs only
        value >= pursue_margin * detour)."""
        k_ = self.knobs
        mine = view.belief.free_cells
        cur = self.pursuit["k"] if self.pursuit else None
        if goal < 0:
            behind = [c for c in cands if view.teammates[c["k"]].explored_cells < k_["behind_fraction"] * mine
                      and not (view.teammates[c["k"]].intent or {}).get("done")]
            if not behind:
                return None
            return min(behind, key=lambda c: (c["dist"] - (k_["reach_radius"] if c["k"] == cur else 0.0), c["k"]))
        best, best_net = None, 0.0
        for c in cands:
            if c["age"] < k_["min_age"]:
                continue
            margin = k_["pursue_margin"] if c["k"] == cur else 1.0
            net = c["value"] - margin * c["detour"]
            if net > best_net or (net == best_net == 0.0 and c["value"] > 0 and c["detour"] == 0.0):
                best, best_net = c, net
        return best

    def searched_points(self, view: RobotView, k: int) -> list[np.ndarray]:
        """Points already searched for teammate k since the news we have of it (reset by fresher news)."""
        step = view.teammates[k].step
        if k not in self.searched or self.searched[k][0] != step:
            self.searched[k] = (step, [])
        return self.searched[k][1]

    def was_searched(self, view: RobotView, k: int, p) -> bool:
        r = self.knobs["reach_radius"]
        return any(np.hypot(*(np.asarray(p, float)[:2] - q)) <= r for q in self.searched_points(view, k))

    def search_path(self, view: RobotView, k: int) -> list[np.ndarray]:
        """Where to look for teammate k once its predicted spot is empty: the end of its route, its
        tour, then the frontier clusters it shared (it is exploring those), nearest first from there;
        points searched since the last news of it are skipped."""
        rec = view.teammates[k]
        intent = rec.intent or {}
        route = np.asarray(intent.get("route") or [], float).reshape(-1, 2)
        pts = ([route[-1]] if len(route) else []) + list(np.asarray(intent.get("tour") or [], float).reshape(-1, 2))
        if not pts:
            pts = [np.asarray(rec.position, float)[:2]]
        known = np.asarray(intent.get("frontier") or [], float).reshape(-1, 2)
        if len(known):
            pts += [known[i] for i in nearest_chain(pts[-1], known, len(known))]
        out: list[np.ndarray] = []
        for p in pts:
            if self.was_searched(view, k, p) or any(np.hypot(*(p - q)) <= self.knobs["reach_radius"] for q in out):
                continue
            out.append(p)
        return out

    def search_target(self, view: RobotView, g, cur: int, D_me: np.ndarray) -> int:
        """Next node of the search for the pursued teammate (-1 when the search is over: the
        teammate is given up until fresher news of it arrives or retry_after steps pass; a later
        search goes on with the points not yet searched)."""
        s = self.pursuit
        s["steps"] += 1
        done_pts = self.searched_points(view, s["k"])
        while s["idx"] < len(s["path"]):
            node = reachable_nearest(g, D_me, s["path"][s["idx"]])
            if node != cur and np.isfinite(D_me[node]) and D_me[node] > self.knobs["reach_radius"]:
                break
            done_pts.append(np.asarray(s["path"][s["idx"]], float))
            s["idx"] += 1
        if s["idx"] >= len(s["path"]) or s["steps"] > self.knobs["search_steps"]:
            self.gave_up[s["k"]] = (view.teammates[s["k"]].step, view.step + self.knobs["retry_after"])
            if s["idx"] >= len(s["path"]):
                self.searched.pop(s["k"], None)  # all searched: start afresh after the pause
            self.pursuit = None
            return -1
        return node

    def ambush(self, view: RobotView, g, cur: int, D_me: np.ndarray, k: int, patient: bool = True) -> tuple[int, bool]:
        """With nothing left to explore, meet teammate k where it is going: along its shared route
        and tour, then through the frontier clusters it shared (it must see all of them to finish),
        at the first point we can reach before it is expected there; wait there, then try its next
        point. Only a robot whose map is complete waits (`patient`): one with frontier it cannot reach
        keeps moving, so two robots never wait for each other. Returns (node to head for or -1,
        whether to wait)."""
        k_ = self.knobs
        rec = view.teammates[k]
        s = self.pursuit
        if s is None or s.get("phase") != AMBUSH or s["k"] != k or s["rec_step"] != rec.step:
            s = self.pursuit = {"k": k, "phase": AMBUSH, "rec_step": rec.step, "point": None, "until": 0}
        for _ in range(4):
            if s["point"] is not None:
                node = reachable_nearest(g, D_me, s["point"])
                if not np.isfinite(D_me[node]) or self.was_searched(view, k, s["point"]):
                    s["point"] = None
                elif D_me[node] > k_["reach_radius"] and node != cur:
                    return node, False
                elif view.step <= s["until"] and patient:
                    return -1, True
                else:
                    self.searched_points(view, k).append(np.asarray(s["point"], float))
                    s["point"] = None
            point, until = self.ambush_point(view, g, D_me, k)
            if point is None:
                self.searched.pop(k, None)  # searched everywhere: start afresh next time
                return -1, True
            s.update(point=point, until=until)
        return -1, True

    def post_stale(self, view: RobotView, k: int) -> bool:
        """Whether to wait for teammate k at a search post (`ambush_post_age`): its news is stale
        and our map is complete."""
        return 0 < self.knobs["ambush_post_age"] < view.teammate_age(k) and not view.belief.frontier.any()

    def ambush_point(self, view: RobotView, g, D_me: np.ndarray, k: int):
        """(point, wait-until step) of the ambush for teammate k, or (None, 0) when every point
        of its plan has been tried since the last news of it."""
        k_ = self.knobs
        rec = view.teammates[k]
        if self.post_stale(view, k):
            post = search_post(view.belief.grid == FREE, view.n_robots, self.robot_id, k,
                               self.knobs["ambush_post_cover"], self.post_free(view, k, self.knobs["ambush_post_region"]))
            return np.asarray(post, float), 2 ** 62  # wait there for news
        chain, last_route, cum, progress, speed_k = extended_chain(rec, view.step, self.speed(view), k_["ambush_pace"])
        t_k = (cum - progress) / speed_k  # steps from now until k is expected there
        nodes = np.array([reachable_nearest(g, D_me, p) for p in chain])
        t_me = D_me[nodes] / max(self.speed(view), 1.0)
        ok = np.array([j >= last_route and np.isfinite(t_me[j]) and not self.was_searched(view, k, chain[j])
                       for j in range(len(chain))])
        if not ok.any():
            return None, 0
        ahead = ok & (t_k >= 0)
        early = ahead & (t_me <= t_k + k_["ambush_slack"])
        if early.any():
            j = int(np.flatnonzero(early)[np.argmin(t_k[early])])
        elif ahead.any():
            j = int(np.flatnonzero(ahead)[np.argmin(np.maximum(t_me, t_k)[ahead])])
        else:
            j = int(np.flatnonzero(ok)[np.argmin(t_me[ok])])
        wait = max(t_me[j], t_k[j]) + k_["ambush_wait"]
        return chain[j].copy(), int(view.step + np.ceil(wait))

    # -- decision ----------------------------------------------------------------------------------------
    def decide(self, view: RobotView) -> Decision:
        k_ = self.knobs
        gained = view.belief.free_cells - self._last_free
        self._last_free = view.belief.free_cells
        if view.step > 0 and not view.connected:  # growth without a link is our own sensing
            self.rate = 0.7 * self.rate + 0.3 * max(0, gained)
        if view.connected and self._outgoing is not None:
            self.last_shared = self._outgoing  # linked at the end of the last step: they got that record
        here = (int(view.position[0]), int(view.position[1]))
        self.refresh(view)
        if self.knobs["ambush_post_age"] > 0 and self.knobs["ambush_post_region"] != "map":
            self.note_links(view)
        self.drop_blocked_edge(here)
        g = self.graph.combined
        if len(g) == 0:
            return Decision(None, self.intent(view, None, False))
        reps, counts = frontier_clusters(view.belief.frontier, k_["cluster_block"], k_["cluster_min_cells"])
        done = not view.belief.frontier.any()

        # who takes part: the connected team (robot-id order) and absent teammates where predicted
        team = sorted([self.robot_id] + [r for r in view.connected if r in view.teammates])
        absent = [k for k in sorted(view.teammates) if k not in view.connected]
        predicted = {k: predict_position(view.teammates[k], view.step, self.speed(view)) for k in absent}
        ghosts = [k for k in absent if view.step - view.teammates[k].step <= k_["claim_max_age"]]
        n_share = min(len(reps), k_["share_clusters"])
        order = nearest_chain(np.asarray(view.position, float), reps.astype(float), n_share) if n_share else []
        self.frontier_list = [[int(reps[i, 0]), int(reps[i, 1])] for i in order]
        me, nt = team.index(self.robot_id), len(team)
        for attempt in range(2):
            srcs = [g.nearest(view.position if r == self.robot_id else view.teammates[r].position) for r in team]
            D, P = dijkstra(g.adjacency, directed=False, return_predecessors=True,
                            indices=srcs + [g.nearest(predicted[k]) for k in ghosts])
            vp = np.flatnonzero(g.utility > 0)  # viewpoints: nodes that see frontier
            # no viewpoint we can reach (e.g. a merged map revealed frontiers far from our graph):
            # grow the graph along a grid path to the nearest frontier, once
            if attempt or done or np.isfinite(D[me, vp]).any() or not self.bridge_to_frontier(view):
                break
            g = self.graph.combined
        cur, D_me, P_me = srcs[me], D[me], P[me]
        cost, ghost_cost = D[:nt][:, vp], D[nt:][:, vp]

        # greedy allocation of viewpoints, computed alike by every robot of the team
        vxy = g.xy[vp]
        claimed = self.claimed(view, vxy)
        S = self.scores(cost, g.utility[vp], claimed, np.vstack([cost, ghost_cost]))
        seen = self.seen_by_absent(view, vxy.astype(float)) if absent else np.zeros(len(vp), bool)
        S[:, seen] *= k_["seen_discount"]  # an absent teammate has most likely seen these since contact
        S[me, np.isin(g.ids[vp], self.visited_ids())] *= 0.01  # standing again where we sensed: no news
        S *= self.viewpoint_weights(view, vxy)[None, :]
        for row, r in enumerate(team):
            intent = {} if r == self.robot_id else (view.teammates[r].intent or {})
            mode = self.mode if r == self.robot_id else intent.get("mode")
            if mode in (PURSUE, SEARCH, AMBUSH) and r != self.robot_id:
                S[row] = 0.0  # busy pursuing: explores nothing this step
            elif mode == EXPLORE:
                c = self.seed_cluster(self.goal if r == self.robot_id else intent.get("goal"), vxy)
                if c >= 0:
                    S[row, c] *= k_["goal_bonus"]
        assign = greedy_assign(S, vxy, k_["assign_radius"], k_["assign_discount"])
        mine_c = int(assign[me]) if len(assign) else -1
        if mine_c < 0 and len(vp) and k_["idle_helps"] and (S[me] > 0).any():
            mine_c = int(np.argmax(S[me]))  # more robots than viewpoints: help at the best one
        goal = int(vp[mine_c]) if mine_c >= 0 else -1
        tour = []
        if goal >= 0 and len(reps) and k_["tour_length"] > 0:
            # what we would do next: the other frontier clusters nearest first, not near a teammate's goal
            others = vxy[[a for row, a in enumerate(assign) if a >= 0 and row != me]]
            far = np.ones(len(reps), bool) if len(others) == 0 else \
                ((reps[:, None, :] - others[None]) ** 2).sum(-1).min(1) > k_["assign_radius"] ** 2
            far &= ((reps - g.xy[goal]) ** 2).sum(1) > k_["seed_radius"] ** 2
            idx = np.flatnonzero(far)
            tour = [int(idx[i]) for i in nearest_chain(g.xy[goal], reps[idx].astype(float), k_["tour_length"])]

        # pursuit bookkeeping: over when the teammate is back; fresher news restarts the chase
        if self.pursuit is not None:
            k = self.pursuit["k"]
            if k in view.connected or k not in view.teammates:
                self.pursuit = None
            elif view.teammates[k].step != self.pursuit["rec_step"]:
                self.pursuit.update(phase=PURSUE, steps=0, rec_step=view.teammates[k].step)
        D_goal = dijkstra(g.adjacency, directed=False, indices=goal) if goal >= 0 and absent else None
        cands = self.pursuit_candidates(view, g, D_me, goal, D_goal, predicted)
        self.last_plan = {"goal": goal, "cluster": mine_c, "team": team, "assign": assign, "viewpoints": vxy, "reps": reps,
                          "claimed": claimed, "cands": cands, "predicted": predicted}

        if goal < 0:
            # nothing to explore: hand our map to the nearest teammate whose map is behind ours (if
            # ours is complete; with frontier we cannot reach we rather go where we are expected)
            choice = self.choose_pursuit(view, cands, goal) if done else None
            if choice is not None:
                target, wait = self.ambush(view, g, cur, D_me, choice["k"], patient=done)
                if target >= 0 or wait:
                    self.mode, self.tour = AMBUSH, []
                    self.goal = self.waypoint(g, target) if target >= 0 else (tuple(int(v) for v in self.pursuit["point"]) if self.pursuit and self.pursuit.get("point") is not None else None)
                    if wait:
                        self.route = []
                        return Decision(None, self.intent(view, None, done))
                    return Decision(self.move(g, P_me, cur, target, view), self.intent(view, here, done))
            self.pursuit = None
            self.mode, self.goal, self.tour = IDLE, None, []
            if not done and self.last_shared is not None:
                # frontier we cannot reach: behave as teammates predict us (they will come there)
                chain, _, cum, progress, _ = extended_chain(self.last_shared, view.step, self.speed(view), k_["ambush_pace"])
                spot = reachable_nearest(g, D_me, along(chain, progress))
                if spot != cur and np.isfinite(D_me[spot]) and D_me[spot] > k_["reach_radius"]:
                    self.goal = self.waypoint(g, spot)
                    return Decision(self.move(g, P_me, cur, spot, view), self.intent(view, here, done))
            self.route = []
            return Decision(None, self.intent(view, None, done))

        if self.pursuit is not None and self.pursuit["phase"] == AMBUSH:
            self.pursuit = None
        target = -1
        if self.pursuit is not None and self.pursuit["phase"] == SEARCH:
            k = self.pursuit["k"]
            target = self.search_target(view, g, cur, D_me)
            if target < 0:
                cands = [c for c in cands if c["k"] != k]  # just given up
        if target < 0:
            choice = self.choose_pursuit(view, cands, goal)
            if choice is None:
                self.pursuit = None
            else:
                k = choice["k"]
                if self.pursuit is None or self.pursuit["k"] != k:
                    self.pursuit = {"k": k, "phase": PURSUE, "steps": 0, "rec_step": view.teammates[k].step}
                if choice["dist"] <= k_["reach_radius"] or choice["node"] == cur or \
                        self.was_searched(view, k, choice["pos"]):
                    # at the predicted spot and it is not in contact: search along its plan
                    self.pursuit.update(phase=SEARCH, steps=0, idx=0, path=self.search_path(view, k))
                    target = self.search_target(view, g, cur, D_me)
                else:
                    target = choice["node"]

        if target >= 0:
            self.mode, self.goal, self.tour = self.pursuit["phase"], self.waypoint(g, target), []
            return Decision(self.move(g, P_me, cur, target, view), self.intent(view, here, done))
        if goal < 0:
            self.mode, self.goal, self.route, self.tour = IDLE, None, [], []
            return Decision(None, self.intent(view, None, done))
        self.mode, self.goal = EXPLORE, self.waypoint(g, goal)
        self.tour = [[int(v) for v in reps[c]] for c in tour]
        return Decision(self.move(g, P_me, cur, goal, view), self.intent(view, here, done))
