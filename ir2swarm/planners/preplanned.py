"""`preplanned`: explicit rendezvous agreements (the IR2 paper's *Preplanned* baseline).

Follows Bramblett, Peddi and Bezzo, "Coordinated multi-agent exploration, rendezvous, & task
allocation in unknown environments with limited connectivity" (IROS 2022), as the IR2 paper uses
it: whenever the team is together it agrees on *when* and *where* to meet next; in between, every
robot explores frontiers on its own and is back at the agreed place by the agreed time. The time
budget T is pre-set and constant, the place is chosen anew at each meeting where it minimises the
weighted travel of all robots. As in the IR2 paper, the task-completion states of the original are
left out (there are no tasks here), so a robot is always either exploring or meeting.

One agreement (a dict in `Decision.intent["agreement"]`, so it also hops through teammates that are
out of the proposer's range):
- who: the lowest-id robot of a connected group proposes (and holds still for that step, so the
  group, still in range, hears it); everybody else adopts it. Agreements are totally ordered by
  (epoch, number of members, -proposer): a robot adopts any agreement above its own and ignores
  older ones (stale second-hand intents). The first one is made at step 0, all robots together.
- heard, or taken back: a proposal reaches the robots still linked after that step's moves. If
  none was, the proposer takes it back at its next decision and keeps the agreement before it
  (nobody else knows of it). If some were, it stands, and its other members adopt it when they
  hear of it second hand.
- members: the robots of the connected group that made it.
- goals: the proposer allocates a frontier to every member, in id order, with `nearest`'s
  utility-per-cost score and claim discount (Bramblett et al. allocate frontier regions at the
  rendezvous; here greedily). Each member starts on its goal.
- where: over the global graph nodes reachable by all members, the one minimising
  (1 - frontier_weight) * mean_i d(goal_i, c) + frontier_weight * sum_f u_f d(f, c) / sum_f u_f,
  d the shortest path on the proposer's graph, goal_i standing for where robot i will explore,
  f the frontier centres with their utility u_f (the remaining frontier mass: the meeting is
  also where the next round of exploration starts).
- when: deadline = step + T, or, when an allocated goal cannot be reached and left within T
  (the last frontiers far from everybody), just long enough for it (else the team would meet,
  find nothing it could explore in time, and meet again forever).

One robot, between meetings (travel time is counted in decisions, i.e. graph edges along the
route `step_toward` will follow, which is what a deadline in steps needs):
- explore: `nearest`'s scoring and claims, restricted to goals it can reach and still be back
  from by the deadline (edges there + edges from there to the point + travel_margin +
  return_slack); its allocated goal is exempt (the deadline was sized for it).
- meet: once no such goal is left, or `step + edges to the point + travel_margin >= deadline`, or
  its belief holds no frontier at all, it travels to the point and waits there.
- the meeting is complete when every member (and anybody heard following the agreement) is in
  the connected group and either the deadline has come or all of them are meeting; the group's
  proposer then makes the next agreement. Links reach far in line of sight, so this often
  happens before everybody stands on the point.
- bounded wait: at `deadline + max_wait` the robots present (the connected group) agree anew
  without the missing ones; a straggler adopts the newer agreement when it hears of it, or,
  alone after its own wait, makes one for itself (when it has nothing left to explore, its point
  is where the freshest teammate said it would be).

Departures from Bramblett et al.: frontiers are scored on the IR2 hierarchical graph (shared with
`nearest`) instead of the grid; the allocation is greedy sequential, not an optimal assignment;
time is counted in graph edges; agreements also travel second hand (information hopping); the
candidate points are the global graph nodes; a deadline can stretch beyond T for far goals (see
above). Chance meetings between rendezvous only share maps unless `replan_on_contact` is set,
which lets a complete meeting anywhere start the next agreement (off by default: the IR2 paper's
robots adhere to the agreed budget and place).
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from scipy.sparse.csgraph import dijkstra as sp_dijkstra

from ir2swarm.graph import segments_clear
from ir2swarm.planners.base import Decision, RobotView, check_params
from ir2swarm.planners.common import GraphPlanner
from ir2swarm.planners.nearest import DEFAULTS as NEAREST_DEFAULTS
from ir2swarm.planners.nearest import NearestFrontierPlanner

# T measured on 24 generated hybrid maps (`eval` seed 7, configs/paper-hybrid.yaml, 4 robots,
# hops of 15 cells): steps / distance_max fall as T grows (T=40: 143 / 1952, 70: 125 / 1671,
# 85: 115 / 1547, 100: 113 / 1525, 140: 93 / 1242) because every rendezvous costs a trip back and
# out again while links already share maps by chance. 70 is the largest T at which every episode
# still holds a scheduled rendezvous (at 85 a sixth end before the first deadline; at 140 none
# does, and the method becomes `nearest` plus one final meeting, i.e. stops being this method).
# (Before hops were capped, with one graph edge per step, the same rule gave T=40.)
# frontier_weight 0 / 0.5 / 1 differed by less than their error.
DEFAULTS = {
    **NEAREST_DEFAULTS,  # exploration scoring and claims, exactly as `nearest`
    "budget": 70,  # T: steps from one agreement to the next rendezvous (constant, as in the paper)
    "max_wait": 4,  # steps a robot waits past the deadline for missing members
    "travel_margin": 1,  # spare steps kept when timing the return to the point
    "frontier_weight": 0.5,  # where to meet: 0 = least mean travel from the members' allocated
    # goals, 1 = the centre (by path length) of the remaining frontier mass
    "return_feasible": True,  # explore only goals from which the point is reachable by the deadline
    "return_slack": 1,  # ... with this many more spare steps (edge counts from far nodes run short:
    # the dense local graph appears around the robot only once it is there)
    # a complete meeting before the deadline also starts a new agreement; only a meeting, i.e. once
    # some member has been out of the proposer's group since the last agreement (a team that stays
    # together re-agreed every step before session 27, its proposer standing still every other
    # step: 14 times in 20 steps on corridor map 26 of seed 1000)
    "replan_on_contact": False,
}

EXPLORE, MEET = "explore", "meet"

Agreement = dict  # {"epoch", "proposer", "members", "deadline", "point", "goals"}


def agreement_key(a: Optional[dict]) -> tuple:
    """Total order of agreements: newer epoch first, then more members, then the lower proposer."""
    if not a:
        return (-1, 0, 0)
    return (int(a["epoch"]), len(a["members"]), -int(a["proposer"]))


def newest_agreement(own: Optional[dict], teammates: dict) -> Optional[dict]:
    """The agreement this robot should follow: its own or the newest one heard (first or second hand)."""
    best = own
    for rec in teammates.values():
        a = (rec.intent or {}).get("agreement")
        if a and agreement_key(a) > agreement_key(best):
            best = a
    return best


def hop_depth(pred: np.ndarray, source: int, edge_steps: np.ndarray | None = None) -> np.ndarray:
    """Decisions from `source` to every node along a Dijkstra predecessor tree (inf where
    unreachable): one per edge, or `edge_steps[i]` for the edge from node i to its predecessor."""
    n = len(pred)
    idx = np.arange(n)
    has = pred >= 0
    depth = has.astype(np.int64) if edge_steps is None else np.where(has, edge_steps, 0).astype(np.int64)
    anc = np.where(has, pred, idx)
    while True:
        nxt = anc[anc]
        if np.array_equal(nxt, anc):
            break
        depth = depth + depth[anc]
        anc = nxt
    out = depth.astype(float)
    out[~has] = np.inf
    out[source] = 0.0
    return out


def rendezvous_costs(dist_goals: np.ndarray, dist_centres: np.ndarray, centre_weights: np.ndarray,
                     frontier_weight: float) -> np.ndarray:
    """Cost of every node as the meeting point.

    dist_goals: [M, N] path length from each member's goal to every node; dist_centres: [C, N]
    from each frontier centre, weighted by centre_weights [C]. Unreachable = inf."""
    n = dist_goals.shape[1] if dist_goals.ndim == 2 else dist_centres.shape[1]
    cost = np.mean(dist_goals, axis=0) if len(dist_goals) else np.zeros(n)
    if frontier_weight > 0 and len(dist_centres) and centre_weights.sum() > 0:
        w = centre_weights / centre_weights.sum()
        with np.errstate(invalid="ignore"):  # (0 * inf where a node is unreachable; masked below)
            mass = (w[:, None] * dist_centres).sum(axis=0)
            mixed = (1.0 - frontier_weight) * cost + frontier_weight * mass
        cost = np.where(np.isfinite(cost) & np.isfinite(mass), mixed, np.inf)
    return cost


def choose_rendezvous(adjacency, goals: list[int], candidates: np.ndarray, centres: np.ndarray,
                      centre_weights: np.ndarray, frontier_weight: float) -> tuple[int, np.ndarray]:
    """The candidate node of least weighted travel (see the module docstring) and the cost of all nodes."""
    n = adjacency.shape[0]
    sources = np.asarray(list(goals) + list(centres), dtype=np.int64)
    dist = sp_dijkstra(adjacency, directed=False, indices=sources) if len(sources) else np.zeros((0, n))
    dist = np.asarray(dist).reshape(len(sources), n)
    cost = rendezvous_costs(dist[: len(goals)], dist[len(goals):], np.asarray(centre_weights, float), frontier_weight)
    candidates = np.asarray(candidates, dtype=np.int64)
    if len(candidates) == 0:
        candidates = np.arange(n)
    c = cost[candidates]
    if not np.isfinite(c).any():
        return int(goals[0]) if goals else 0, cost
    return int(candidates[int(np.argmin(c))]), cost


class PreplannedPlanner(NearestFrontierPlanner):
    name = "preplanned"

    def __init__(self, robot_id, n_robots, map_shape, params=None, rng=None, graph=None):
        GraphPlanner.__init__(self, robot_id, n_robots, map_shape, params, rng, graph)
        self.knobs = check_params(self.name, self.params, DEFAULTS)
        self.goal: tuple[int, int] | None = None
        self.agreement: Optional[Agreement] = None
        self.phase = EXPLORE
        self.allocated: tuple[int, int] | None = None  # this robot's goal in the agreement (exempt from timing)
        self.fresh = False  # no goal chosen yet under the current agreement
        self.parted = False  # some member was out of this robot's group since the agreement was adopted
        self.log: list[tuple[int, str, Any]] = []  # (step, event, detail), for tests and debugging
        self._last_move: tuple | None = None  # (position, target) of the previous decision
        self._fallback: tuple[int, int] | None = None  # frontier cell reached through a bridge
        self._point_bridged = -1  # step of the last bridge toward the agreed point
        # (key, state before) of a proposal made to a group at the previous decision: checked
        # once for whether anybody heard it (see unheard_proposal)
        self._proposed: tuple | None = None

    # -- agreements --------------------------------------------------------------------------------
    def steps_along(self, g, pred: np.ndarray, source: int) -> np.ndarray:
        """Decisions `step_toward` takes from `source` to every node along the tree `pred`."""
        return hop_depth(pred, source, self.edge_steps(g, pred))

    def adopt(self, a: Agreement, step: int) -> None:
        self.agreement = {k: (list(v) if isinstance(v, list) else v) for k, v in a.items()}
        self.phase = EXPLORE
        mine = [xy[1:] for xy in a.get("goals", []) if xy[0] == self.robot_id]
        self.goal = (int(mine[0][0]), int(mine[0][1])) if mine else None
        self.allocated = self.goal
        self.fresh = True
        self.parted = False
        self.route = []
        self.log.append((step, "adopt", agreement_key(a)))

    def members(self, view: RobotView) -> set[int]:
        """Robots expected at this agreement's meeting: its members and anybody heard following it."""
        a = self.agreement
        out = set(a["members"]) | {self.robot_id}
        key = agreement_key(a)
        for t, rec in view.teammates.items():
            if agreement_key((rec.intent or {}).get("agreement")) == key:
                out.add(t)
        return out

    def meeting_done(self, view: RobotView, group: list[int]) -> bool:
        """Whether the connected group (this robot its proposer) should agree anew now."""
        a = self.agreement
        present = set(group) | {self.robot_id}
        expected = self.members(view)
        if view.step >= a["deadline"] + self.knobs["max_wait"]:
            if not expected <= present:
                self.log.append((view.step, "timeout", tuple(sorted(expected - present))))
            return True
        if not expected <= present or len(present) < 2:
            return False  # (alone, a meeting shares nothing: renew at the timeout only)
        if (self.knobs["replan_on_contact"] and self.parted) or view.step >= a["deadline"]:
            return True
        # before the deadline only once everybody has given up exploring for this round
        key = agreement_key(a)
        if self.phase != MEET:
            return False
        for t in group:
            intent = (view.teammates[t].intent or {}) if t in view.teammates else {}
            if intent.get("phase") != MEET and agreement_key(intent.get("agreement")) == key:
                return False
        return True

    def allocate(self, view: RobotView, g, group: list[int]):
        """Greedy sequential frontier allocation (ids in order, nearest's score and claim discount)."""
        k = self.knobs
        positions = [view.position if t == self.robot_id else view.teammates[t].position for t in group]
        starts = [g.nearest(xy) for xy in positions]
        dist, pred = sp_dijkstra(g.adjacency, directed=False, indices=np.asarray(starts), return_predecessors=True)
        dist, pred = dist.reshape(len(group), len(g)), pred.reshape(len(group), len(g))
        # standing where the proposer stood left those frontiers unresolved: nobody is sent there
        useful = (g.utility > 0) & ~np.isin(g.ids, self.visited_ids())
        goals, goal_xy = [], []
        for row in range(len(group)):
            d = dist[row]
            gain = g.utility.astype(float) ** k["utility_power"] / (d + k["cost_offset"])
            score = np.where(useful & np.isfinite(d), gain, 0.0)
            if goal_xy:
                d2 = ((g.xy[:, None, :] - np.asarray(goal_xy, float)[None]) ** 2).sum(-1).min(1)
                score = np.where(d2 <= k["claim_radius"] ** 2, score * k["claim_discount"], score)
            best = int(np.argmax(score))
            goals.append(best if score[best] > 0 else -1)
            if score[best] > 0:
                goal_xy.append(g.xy[best].astype(float))
        return starts, dist, pred, goals

    def propose(self, view: RobotView, g, group: list[int]) -> Agreement:
        """The next (deadline, point) for the connected group, with a frontier goal for each member."""
        k = self.knobs
        group = sorted(set(group) | {self.robot_id})
        starts, dist, pred, goals = self.allocate(view, g, group)
        if max(goals) < 0 and view.belief.frontier.any():
            fb = self.fallback_goal(view)  # frontiers no graph node sees: bridge to the nearest one
            if fb is not None:
                g = self.graph.combined
                starts, dist, pred, goals = self.allocate(view, g, group)
                i = self.node_for(g, np.isfinite(dist).all(axis=0), fb)
                goals = [i if gl < 0 else gl for gl in goals]
        goals = [gl if gl >= 0 else st for gl, st in zip(goals, starts)]
        reach = np.isfinite(dist).all(axis=0)
        lost = self.regroup_target(view) if group == [self.robot_id] and goals == starts else None
        if lost is not None:
            # alone with nothing left to explore: meet where a teammate was last heard to be heading
            point = self.node_for(g, reach, lost)
        else:
            candidates = np.flatnonzero(g.is_global & reach)
            if len(candidates) == 0:
                candidates = np.flatnonzero(reach)
            centres = np.asarray(g.centres, dtype=np.int64)
            point, _ = choose_rendezvous(g.adjacency, goals, candidates, centres, g.utility[centres].astype(float),
                                         k["frontier_weight"])
        point = max(point, 0)
        # T is the budget; a round whose allocated goals cannot be reached and left within T (the
        # last frontiers far from everybody) gets just long enough for them: else the robots would
        # meet, find no goal they can explore in time, and meet again forever
        _, pred_point = g.dijkstra(point)
        back = self.steps_along(g, pred_point, point)
        need = max(self.steps_along(g, pred[row], starts[row])[goal] + back[goal] for row, goal in enumerate(goals))
        need = int(need) + k["travel_margin"] + 1 if np.isfinite(need) else 0
        epoch = agreement_key(self.agreement)[0] + 1
        a = {"epoch": epoch, "proposer": self.robot_id, "members": group,
             "deadline": view.step + max(k["budget"], need),
             "point": [int(g.xy[point, 0]), int(g.xy[point, 1])],
             "goals": [[t, int(g.xy[i, 0]), int(g.xy[i, 1])] for t, i in zip(group, goals)]}
        self.log.append((view.step, "propose", (agreement_key(a), tuple(group), tuple(a["point"]), a["deadline"])))
        return a

    def regroup_target(self, view: RobotView):
        """Where the most recently heard teammate is expected: its agreed point while that
        agreement runs, else its last known position (None without teammates)."""
        if not view.teammates:
            return None
        t, rec = max(view.teammates.items(), key=lambda kv: (kv[1].step, -kv[0]))
        a = (rec.intent or {}).get("agreement")
        running = a and a["deadline"] + self.knobs["max_wait"] >= view.step
        if running and a["point"] != (self.agreement or {}).get("point"):
            return a["point"]
        return [int(rec.position[0]), int(rec.position[1])]

    # -- moving ------------------------------------------------------------------------------------
    def point_index(self, g, reach: np.ndarray) -> int:
        """The graph node standing for the agreed point (-1: none reachable)."""
        return self.node_for(g, reach, self.agreement["point"])

    def node_for(self, g, reach: np.ndarray, xy) -> int:
        """The node at cell xy if held and reachable, else the nearest reachable node in sight of
        it, else the nearest reachable node (-1: none reachable)."""
        xy = [int(xy[0]), int(xy[1])]
        i = int(g.index_of(self.graph.node_id(xy)))
        if i >= 0 and reach[i]:
            return i
        cand = np.flatnonzero(reach)
        if len(cand) == 0:
            return -1
        d2 = ((g.xy[cand] - np.asarray(xy)) ** 2).sum(1)
        order = cand[np.argsort(d2, kind="stable")][:8]
        free = self.graph.free.copy()
        free[xy[1], xy[0]] = True
        clear = segments_clear(free, g.xy[order], np.repeat(np.asarray([xy]), len(order), axis=0))
        return int(order[np.flatnonzero(clear)[0]]) if clear.any() else int(order[0])

    def bridge_to_point(self, view: RobotView) -> bool:
        """Sparsifying and pruning the global graph can drop the agreed point (and the way there);
        robots heading to different stand-ins may then never see each other. Grow the graph along
        a grid path to the point itself (at most every few steps: the grid search is slow)."""
        if view.step - self._point_bridged < 5:
            return False
        self._point_bridged = view.step
        xy = self.agreement["point"]
        target = np.zeros(view.belief.grid.shape, dtype=bool)
        target[xy[1], xy[0]] = True
        if self.bridge_to(view, target) is None:
            return False
        self.log.append((view.step, "bridge", tuple(xy)))
        return True

    def fallback_goal(self, view: RobotView):
        """A frontier cell no graph node sees, with the global graph bridged to it (cached while it
        stays a frontier: the grid search behind it is slow)."""
        b = view.belief
        fb = self._fallback
        if fb is not None and b.frontier[fb[1], fb[0]] and self.graph.node_id(fb) in self.graph.globals:
            return fb
        self._fallback = self.bridge_to(view)
        return self._fallback

    def decide(self, view: RobotView) -> Decision:
        d = self.unstick(view, self._decide(view))
        self._last_move = ((int(view.position[0]), int(view.position[1])), d.target)
        return d

    def unstick(self, view: RobotView, d: Decision) -> Decision:
        """Safety net: a move the simulator refused (same position, same target as last time) is
        retried as one axis-aligned cell, so a robot never pushes against a wall forever (motion
        and edge line of sight once disagreed on exact diagonal corner grazes, which did that)."""
        here = (int(view.position[0]), int(view.position[1]))
        if d.target is None or tuple(d.target) == here or self._last_move != (here, tuple(d.target)):
            return d
        dx, dy = int(np.sign(d.target[0] - here[0])), int(np.sign(d.target[1] - here[1]))
        free = self.graph.free
        for cand in ((here[0] + dx, here[1]), (here[0], here[1] + dy)):
            inside = 0 <= cand[1] < free.shape[0] and 0 <= cand[0] < free.shape[1]
            if cand != here and inside and free[cand[1], cand[0]]:
                self.route = []
                self.log.append((view.step, "unstick", cand))
                return Decision(cand, d.intent)
        return d

    def _decide(self, view: RobotView) -> Decision:
        k = self.knobs
        g = self.refresh(view)
        if len(g) == 0:
            return Decision(None, self._intent())
        self.unheard_proposal(view)
        heard = newest_agreement(self.agreement, view.teammates)
        if agreement_key(heard) > agreement_key(self.agreement):
            self.adopt(heard, view.step)
        group = sorted(view.connected)
        if self.agreement is not None and not self.members(view) <= set(group) | {self.robot_id}:
            self.parted = True
        proposer = all(self.robot_id < t for t in group)
        if proposer and (self.agreement is None or self.meeting_done(view, group)):
            before = self.state()
            self.adopt(self.propose(view, g, group), view.step)
            if group:
                self._proposed = (agreement_key(self.agreement), before)
                # hold still for one step so the group, still in range, hears the proposal
                return Decision(None, self._intent())
            g = self.graph.combined
        # (no agreement yet and not the proposer: it arrives with the next exchange; explore)
        cur = g.nearest(view.position)
        dist, pred = g.dijkstra(cur)
        if self.agreement is None:
            return self.explore(view, g, cur, dist, pred, None) or Decision(None, self._intent())
        rv = self.point_index(g, np.isfinite(dist))
        near = self.graph.params.merge_radius  # (sparsifying keeps a node about this close)
        if (rv < 0 or np.hypot(*(g.xy[rv] - self.agreement["point"])) > near) and self.bridge_to_point(view):
            g = self.graph.combined
            cur = g.nearest(view.position)
            dist, pred = g.dijkstra(cur)
            rv = self.point_index(g, np.isfinite(dist))
        if rv < 0:
            return self.explore(view, g, cur, dist, pred, None) or Decision(None, self._intent())
        hops = self.steps_along(g, pred, cur)
        deadline = self.agreement["deadline"]
        if self.phase == EXPLORE and view.step + hops[rv] + k["travel_margin"] >= deadline and not self.fresh:
            self.depart(view.step, "deadline", float(hops[rv]))
        if self.phase == EXPLORE:
            d = self.explore(view, g, cur, dist, pred, deadline)
            if d is not None:
                return d
            self.depart(view.step, "no goal", float(hops[rv]))
            g = self.graph.combined  # (explore may have bridged)
            cur = g.nearest(view.position)
            dist, pred = g.dijkstra(cur)
            rv = self.point_index(g, np.isfinite(dist))
        self.goal = None
        if rv < 0 or (rv == cur and np.hypot(*(g.xy[rv] - view.position)) < 1):
            return Decision(None, self._intent())
        return Decision(self.step_toward(g, pred, cur, rv, view.position), self._intent())

    def state(self) -> dict:
        return {"agreement": self.agreement, "phase": self.phase, "goal": self.goal, "allocated": self.allocated,
                "fresh": self.fresh, "parted": self.parted, "route": list(self.route)}

    def unheard_proposal(self, view: RobotView) -> None:
        """Take back the previous decision's proposal if nobody heard it.

        A proposal reaches the robots linked to the proposer after that step's moves (first or
        second hand), i.e. `view.connected` now. Links through walls come and go: a contact of
        one step (say, robots heading for the agreed point glimpsing each other) let the proposer
        set off on a new round that nobody else knew of, while they waited for it at the old
        point until the timeout (in 10 of the 16 corridor failures of eval seed 2, session 28).
        Taken back, the proposer keeps the old agreement and meets them there. When some heard
        it, it stands: they follow it, and the others adopt it when they hear of it. (Taking that
        case back too, with the retraction passed on, finished fewer corridor episodes: 90 % on
        60 maps of seed 1000 and on 100 of eval seed 2, against 95 % and 92 %. Flickering links
        mostly bring the missing member the proposal within a few steps.)"""
        if self._proposed is None:
            return
        key, before = self._proposed
        self._proposed = None
        if agreement_key(self.agreement) != key:
            return
        heard = set(view.connected) | {t for t, rec in view.teammates.items()
                                       if agreement_key((rec.intent or {}).get("agreement")) >= key}
        if heard:  # (a robot that joined after the proposal heard it too, and follows it now)
            return
        for name, value in before.items():
            setattr(self, name, value)
        self.parted = True  # (the members were away: the next complete contact is a meeting)
        self.log.append((view.step, "unheard", key))

    def depart(self, step: int, why: str, hops: float) -> None:
        self.phase = MEET
        self.fresh = False
        self.log.append((step, "depart", (why, hops, self.agreement["deadline"])))

    def explore(self, view: RobotView, g, cur: int, dist, pred, deadline) -> Optional[Decision]:
        """A step toward the best frontier goal that leaves time to be back at the point by the
        deadline (any goal without a deadline); None when there is none."""
        k = self.knobs
        score = self.scores(view, g, dist)
        if not (score > 0).any() and view.belief.frontier.any():
            fb = self.fallback_goal(view)
            if fb is not None:
                g = self.graph.combined
                cur = g.nearest(view.position)
                dist, pred = g.dijkstra(cur)
                score = self.scores(view, g, dist)
                i = self.node_for(g, np.isfinite(dist), fb)
                if not (score > 0).any() and i >= 0 and i != cur:
                    score[i] = 1e-9  # the bridged frontier cell itself
        if not (score > 0).any():
            return None
        if deadline is not None and k["return_feasible"]:
            rv = self.point_index(g, np.isfinite(dist))
            if rv >= 0:
                _, pred_rv = g.dijkstra(rv)
                spare = k["travel_margin"] + k["return_slack"]
                late = view.step + self.steps_along(g, pred, cur) + self.steps_along(g, pred_rv, rv) + spare > deadline
                if self.allocated is not None:
                    # the goal the proposer allocated (and sized the deadline for) stays allowed
                    i = int(g.index_of(self.graph.node_id(self.allocated)))
                    if i >= 0:
                        late[i] = False
                if self.fresh and not ((score > 0) & ~late).any():
                    # nothing fits a round that just began: go anyway (late) rather than straight back
                    late[:] = False
                score = np.where(late, 0.0, score)
        self.fresh = False
        best = int(np.argmax(score))
        if score[best] <= 0:
            return None
        if self.goal is not None:
            held = g.index_of(self.graph.node_id(self.goal))
            if held >= 0 and score[held] > 0 and score[best] < k["switch_margin"] * score[held]:
                best = int(held)
        self.goal = self.waypoint(g, best)
        if self.goal != self.allocated:
            self.allocated = None  # moved on: from now on every goal must fit the deadline
        return Decision(self.step_toward(g, pred, cur, best, view.position), self._intent())

    def _intent(self) -> dict:
        return {"goal": list(self.goal) if self.goal is not None else None, "agreement": self.agreement,
                "phase": self.phase}
