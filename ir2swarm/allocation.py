"""Greedy frontier allocation among robots in contact (pure numpy, no I/O).

`greedy_assign` is the allocation step of the `pursuit` baseline (MTARE-style): every robot of a
connected team runs it on the same scores and gets the same answer. `allocated_path` runs the same
allocation from one robot's IR2 observation inputs (its graph, linked teammates, shared headings)
and marks the graph path to the viewpoint it assigns this robot: the `allocated` input of the IR2
observation (session 22), so the network can read what the team's allocation suggests instead of
inferring it from utilities and poses through a few attention hops.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from scipy.sparse.csgraph import dijkstra


def greedy_assign(scores: np.ndarray, cluster_xy: np.ndarray, radius: float, discount: float) -> np.ndarray:
    """One cluster per robot (rows, in robot-id order): repeatedly fix the best (robot, cluster)
    pair (the first maximum: lowest robot id, then lowest cluster index); that cluster is taken
    and every cluster within `radius` of it is discounted for the robots still unassigned.
    Returns the cluster index per row (-1 where no positive score is left)."""
    s = np.array(scores, dtype=float)
    r, c = s.shape
    out = np.full(r, -1, dtype=np.int64)
    if c == 0:
        return out
    pts = np.asarray(cluster_xy, float)
    near = ((pts[:, None] - pts[None]) ** 2).sum(-1) <= radius**2
    open_rows = np.ones(r, bool)
    for _ in range(r):
        masked = np.where(open_rows[:, None], s, -np.inf)
        best = int(np.argmax(masked))
        i, j = divmod(best, c)
        if not masked[i, j] > 0:
            break
        out[i] = j
        open_rows[i] = False
        s[:, near[j]] *= discount
        s[:, j] = 0.0  # taken
    return out


def allocated_path(g, current: int, teammates: Mapping[int, Any], linked, robot_id: int, own_goal, step: int,
                   visited_ids: np.ndarray, p) -> np.ndarray:
    """float32 [N]: 1 on the graph path from `current` to the viewpoint (node with utility) the
    team's greedy allocation gives this robot (`allocated_viewpoint`; the current node itself
    excluded unless it is that viewpoint), 0 elsewhere or when nothing is left to allocate."""
    out = np.zeros(len(g), dtype=np.float32)
    target, pred = allocated_viewpoint(g, current, teammates, linked, robot_id, own_goal, step, visited_ids, p)
    if target < 0:
        return out
    if target == current:
        out[current] = 1.0
        return out
    node = target
    while node != current and node >= 0:
        out[node] = 1.0
        node = int(pred[node])
    return out


def allocated_viewpoint(g, current: int, teammates: Mapping[int, Any], linked, robot_id: int, own_goal, step: int,
                        visited_ids: np.ndarray, p) -> tuple[int, np.ndarray]:
    """(node index of the viewpoint the team's greedy allocation gives this robot, or -1 when
    nothing is left to allocate; the Dijkstra predecessors from `current`).

    Pursuit's scores with the inputs an IR2 robot has: frontier points per path cost (+ offset)
    from each team member's node (team = this robot and its `linked` teammates with a known pose,
    robot-id order), times `alloc_goal_bonus` at the viewpoint nearest each member's heading (the
    own one: `own_goal`; hysteresis), `alloc_claim_discount` near the heading of an absent teammate
    heard at most `alloc_claim_max_age` steps ago, `alloc_rival_discount` where another member is
    nearer by more than `alloc_rival_margin`, 0.01 on viewpoints this robot decided on before (it
    sensed there: no news). `p`: ObservationParams."""
    vp = np.flatnonzero(g.utility > 0)
    if len(vp) == 0:
        return -1, np.full(len(g), -9999)  # scipy's mark for "no predecessor"
    team = sorted({robot_id, *(k for k in linked if k in teammates and getattr(teammates[k], "position", None) is not None)})
    me = team.index(robot_id)
    srcs = [current if r == robot_id else g.nearest(teammates[r].position) for r in team]
    dist, pred = dijkstra(g.adjacency, directed=False, indices=srcs, return_predecessors=True)
    cost = dist[:, vp]
    vxy = g.xy[vp].astype(float)
    S = np.where(np.isfinite(cost), g.utility[vp][None, :].astype(float) / (cost + p.alloc_cost_offset), 0.0)
    near2 = p.alloc_seed_radius ** 2
    for k, t in teammates.items():
        intent = getattr(t, "intent", None) or {}
        goal = intent.get("heading") if isinstance(intent, Mapping) else None
        if k in team or goal is None or step - int(getattr(t, "step", step)) > p.alloc_claim_max_age:
            continue
        S[:, ((vxy - np.asarray(goal[:2], float)) ** 2).sum(1) <= near2] *= p.alloc_claim_discount
    if len(team) > 1:
        for row in range(len(team)):
            others = np.delete(cost, row, axis=0)
            S[row, (others + p.alloc_rival_margin < cost[row]).any(0)] *= p.alloc_rival_discount
    for row, r in enumerate(team):
        goal = own_goal if r == robot_id else ((getattr(teammates[r], "intent", None) or {}).get("heading"))
        if goal is None:
            continue
        d2 = ((vxy - np.asarray(goal[:2], float)) ** 2).sum(1)
        c = int(d2.argmin())
        if d2[c] <= near2:
            S[row, c] *= p.alloc_goal_bonus
    S[me, np.isin(g.ids[vp], visited_ids)] *= 0.01
    assign = greedy_assign(S, vxy, p.alloc_radius, p.alloc_discount)
    mine = int(assign[me])
    if mine < 0:
        if not (S[me] > 0).any():
            return -1, pred[me]
        mine = int(np.argmax(S[me]))  # more robots than viewpoints: help at the best one
    return int(vp[mine]), pred[me]
