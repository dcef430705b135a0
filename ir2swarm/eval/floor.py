"""The physical floor under the paper's D (max distance travelled by a robot).

To finish, the team must sense the cells farthest from where it starts. Let g be the 8-connected
geodesic distance over the true free cells from the start block (unit steps, sqrt(2) diagonals).
The free cells with g >= q99 (the 99th percentile over reachable free cells) are >= 1 % of them,
so a 99 %-explored map holds one; the lidar senses a cell only in line of sight within
sensor_range R, so some robot must get within R of a cell at geodesic g >= q99:
    D >= q99(g) - R.
(The grid geodesic may overstate the any-angle length by up to 1/cos(22.5 deg) = 8 % on a
diagonal-free stretch; over mixed directions it is close, and it is the same yardstick for every
planner, so D / floor compares planners across maps of different size.)
"""

from __future__ import annotations

import numpy as np

from ir2swarm.geometry import geodesic_from


def start_mask(shape: tuple[int, int], start: tuple[int, int, int, int]) -> np.ndarray:
    x0, y0, x1, y1 = start
    mask = np.zeros(shape, dtype=bool)
    mask[y0:y1, x0:x1] = True
    return mask


def distance_floor(free: np.ndarray, start: tuple[int, int, int, int], sensor_range: float,
                   quantile: float = 0.99) -> float:
    """max(0, q(geodesic from the start block) - sensor_range) over the reachable free cells: the
    least distance some robot must travel before the team has sensed `quantile` of the map."""
    g = geodesic_from(free, start_mask(np.shape(free), start))
    reach = g[np.isfinite(g)]
    if reach.size == 0:
        return 0.0
    return max(0.0, float(np.quantile(reach, quantile)) - float(sensor_range))
