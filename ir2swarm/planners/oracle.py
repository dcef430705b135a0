"""`pursuit-oracle`: pursuit that knows what the whole team has explored. A teacher, not a baseline.

It is the `pursuit` planner with one privileged input, `RobotView.team_frontier` (the frontier of
the merged belief of every robot, connected or not): a viewpoint none of whose surroundings are
frontier for the team any more (a teammate out of contact has explored them) scores
`oracle_discount` times as much. It still explores its own map to the end, so every robot's map
gets complete, as success demands. A planner trained to imitate it learns to guess what absent
teammates have covered instead of re-exploring it.

Measured on the first 30 hybrid maps of eval seed 2 (D): pursuit 1148, this oracle 1096
(discount 0.05, radius 70; 0.2 / 70: 1168; 0.05 / 40: 1127). Pursuit travels about a fifth of its
D after the union of the maps is complete, so a second privilege was tried and dropped: from 99 %
of the union on, every robot drives to robot 0's true position (robot 0 waits) to merge the maps:
1102, no better (rendezvous chasing a moving teammate instead: 1139, one failure).

It is never a fair comparison (the runtime refuses it) and is registered for training and as an
upper reference in evaluation only.
"""

from __future__ import annotations

import cv2
import numpy as np

from ir2swarm.planners.base import RobotView
from ir2swarm.planners.pursuit import DEFAULTS as PURSUIT_DEFAULTS
from ir2swarm.planners.pursuit import PursuitPlanner

DEFAULTS = {
    **PURSUIT_DEFAULTS,
    "oracle_radius": 70.0,  # a viewpoint with no team frontier this close (cells) is explored by others ...
    "oracle_discount": 0.05,  # ... and scores this much (> 0: still taken when nothing else is left)
}


_last_distance: tuple[np.ndarray, np.ndarray] | None = None  # (team frontier, its distance map)


def team_frontier_distance(team_frontier: np.ndarray) -> np.ndarray:
    """Distance (cells) from every cell to the nearest team-frontier cell. Every robot's view of a
    step holds the same frontier array, so the transform (~7 ms on 1000x1000) runs once a step."""
    global _last_distance
    if _last_distance is None or _last_distance[0] is not team_frontier:
        # zeros of the source image are the frontier cells
        _last_distance = (team_frontier, cv2.distanceTransform((~team_frontier).astype(np.uint8), cv2.DIST_L2, 3))
    return _last_distance[1]


class OraclePursuitPlanner(PursuitPlanner):
    name = "pursuit-oracle"
    privileged = True
    DEFAULTS = DEFAULTS

    def viewpoint_weights(self, view: RobotView, vxy: np.ndarray) -> np.ndarray:
        w = super().viewpoint_weights(view, vxy)
        if view.team_frontier is None or len(vxy) == 0:
            return w
        dist = team_frontier_distance(view.team_frontier)
        xy = np.asarray(vxy, int)
        w[dist[xy[:, 1], xy[:, 0]] > self.knobs["oracle_radius"]] *= self.knobs["oracle_discount"]
        return w
