"""Where an absent teammate has most likely gone: a replay of its exploration on our own map.

A robot that has finished exploring holds (almost) the whole map, which is the ground truth its
absent teammate is exploring. It also knows what that teammate knew when they last met (the
merged map of that step: both held the same union then). So it can replay the teammate's
search as a nearest-frontier explorer (the behaviour every planner here shares): from where it was
last heard, on its map of then, sensing our map with its lidar, always driving along our graph to
the nearest place that shows it something new. The replayed way is where to look for it (the
`handover` rule's meeting points, `handover_way: ghost`) in place of the straight chain through
the frontier it shared, whose order and timing ignore walls and what it saw on the way.
"""

from __future__ import annotations

import cv2
import numpy as np

from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN
from ir2swarm.graph.combined import walk
from ir2swarm.sensing import Lidar

_KERNEL = np.ones((3, 3), dtype=np.uint8)


def ghost_way(g, world: np.ndarray, start_grid: np.ndarray, start_xy, sensor_range: float,
              max_length: float, reach: float = 20.0, max_legs: int = 40, heading=None) -> tuple[np.ndarray, np.ndarray]:
    """The replayed way of a teammate last heard at start_xy holding the map start_grid.

    world: our belief grid (the replay's ground truth; cells unknown to us stay unknown to it).
    Each leg drives along the graph `g` to the nearest node within `reach` cells of the replayed
    map's frontier (free next to unknown that our map knows free), sensing at every node passed.
    heading: where it said it was going; the first leg goes there.
    Returns (points [M, 2] float, cumulative path length [M]) from start_xy, at most max_length
    long; just start_xy when no node of our graph is reachable from it or nothing is left to see."""
    start = np.asarray(start_xy, float)[:2]
    points, cum = [start], [0.0]
    if len(g) == 0:
        return np.asarray(points), np.asarray(cum)
    pos = int(((g.xy - start) ** 2).sum(1).argmin())
    grid = start_grid.copy()
    free = world == FREE
    lidar = Lidar(free, int(round(sensor_range)))
    cols, rows = g.xy[:, 0].astype(np.int64), g.xy[:, 1].astype(np.int64)
    sense_at(lidar, grid, g.xy[pos])
    points.append(g.xy[pos].astype(float))
    cum.append(float(np.hypot(*(g.xy[pos] - start))))
    for leg in range(max_legs):
        dist, pred = g.dijkstra(pos)
        if leg == 0 and heading is not None:
            ok = np.flatnonzero(np.isfinite(dist))
            target = int(ok[((g.xy[ok] - np.asarray(heading, float)[:2]) ** 2).sum(1).argmin()])
            if target != pos:
                pos, done = drive(g, lidar, grid, pred, pos, target, points, cum, max_length)
                if done:
                    break
                continue
        new_to_it = cv2.dilate(((grid == UNKNOWN) & free).view(np.uint8), _KERNEL)
        frontier = (grid == FREE) & (new_to_it > 0)
        if not frontier.any():
            break
        gap = cv2.distanceTransform((~frontier).view(np.uint8), cv2.DIST_L2, 3)
        near = (gap[rows, cols] <= reach) & np.isfinite(dist)
        near[pos] = False
        if not near.any():
            break
        target = int(np.flatnonzero(near)[np.argmin(dist[near])])
        pos, done = drive(g, lidar, grid, pred, pos, target, points, cum, max_length)
        if done:
            break
    return np.asarray(points), np.asarray(cum)


def drive(g, lidar, grid, pred, pos: int, target: int, points: list, cum: list, max_length: float):
    """Replay one leg pos -> target along the graph, sensing at every node; appends to points and
    cum. Returns (the node reached, whether max_length is used up)."""
    path = walk(pred, pos, target)
    for a, b in zip(path, path[1:]):
        cum.append(cum[-1] + float(np.hypot(*(g.xy[b] - g.xy[a]))))
        sense_at(lidar, grid, g.xy[b])
        points.append(g.xy[b].astype(float))
        if cum[-1] >= max_length:
            return b, True
    return target, False


def sense_at(lidar: Lidar, grid: np.ndarray, xy) -> None:
    """Fold one replayed lidar scan at xy into grid (known cells are kept: merge is a maximum)."""
    r, c, occ = lidar.scan((int(xy[0]), int(xy[1])))
    seen = np.where(occ, OCCUPIED, FREE).astype(grid.dtype)
    np.maximum(grid[r, c], seen, out=seen)
    grid[r, c] = seen
