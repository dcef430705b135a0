"""360-degree lidar on an occupancy grid: every cell in range and in line of sight, nothing behind a wall.

A fan of N rays misses cells near the rim of the range disc (those cells then look like fake
frontiers). Instead every cell of the disc is a target, and its line of sight is a *ray tree*:
the ray to cell c is the ray to parent(c) followed by c, where parent(c) is an 8-neighbour of c one
ring closer to the origin. The tree is exact per cell (no gaps by construction) and lets
visibility be computed ring by ring with two numpy operations per ring:

    blocked_after[c] = blocked_after[parent(c)] | obstacle[c]
    visible[c]       = not blocked_after[parent(c)]

so a ray stops at the first obstacle cell, which is itself seen (and marked occupied). Walls met at a
grazing angle are seen on their face: an obstacle cell next to a seen free cell is seen as well.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

_KERNEL = np.ones((3, 3), dtype=np.uint8)


class RayTree:
    """Cells of the radius-r disc ordered by Chebyshev ring, each with the index of its parent.

    The parent of a ring-k cell is one of its 8-neighbours on ring k-1, chosen so that the whole
    chain back to the origin stays closest to the straight segment (a per-ring dynamic programme).
    Plain Bresenham parents drift up to ~10 cells from the true segment at r=80; these stay within
    `max_deviation` (~1.7 cells at r=80).
    """

    def __init__(self, range_cells: int):
        if range_cells < 1:
            raise ValueError(f"lidar range must be >= 1 cell, got {range_cells}")
        r = int(range_cells)
        self.range = r
        ys, xs = np.mgrid[-r : r + 1, -r : r + 1]
        inside = xs * xs + ys * ys <= r * r
        ring = np.maximum(np.abs(xs[inside]), np.abs(ys[inside]))
        order = np.lexsort((ys[inside], xs[inside], ring))  # origin first, then ring by ring
        dx = xs[inside][order].astype(np.int64)
        dy = ys[inside][order].astype(np.int64)
        ring = ring[order]
        n, width = len(dx), 2 * r + 1
        lookup = np.full((width, width), -1, dtype=np.int64)
        lookup[dy + r, dx + r] = np.arange(n)
        # ancestors[c, j] = the ancestor of c on ring j (c itself on its own ring)
        ancestors = np.zeros((n, r + 1), dtype=np.int64)
        parent = np.zeros(n, dtype=np.int64)
        deviation = np.zeros(n)
        bounds = np.searchsorted(ring, np.arange(r + 2)).astype(np.int64)
        for k in range(1, r + 1):
            s, e = bounds[k], bounds[k + 1]
            cx, cy = dx[s:e], dy[s:e]
            length = np.hypot(cx, cy)
            best = np.full(e - s, np.inf)
            best_parent = np.zeros(e - s, dtype=np.int64)
            best_dev = np.zeros(e - s)
            for ox in (-1, 0, 1):
                for oy in (-1, 0, 1):
                    px, py = cx + ox, cy + oy
                    ok = (np.maximum(np.abs(px), np.abs(py)) == k - 1) & (np.abs(px) <= r) & (np.abs(py) <= r)
                    cand = lookup[np.clip(py + r, 0, width - 1), np.clip(px + r, 0, width - 1)]
                    ok &= cand >= 0
                    cand = np.where(ok, cand, 0)
                    chain = ancestors[cand, :k]
                    dev = np.abs(dx[chain] * cy[:, None] - dy[chain] * cx[:, None]).max(axis=1) / length
                    score = np.where(ok, dev + 1e-3 * np.abs(px * cy - py * cx) / length, np.inf)
                    better = score < best
                    best = np.where(better, score, best)
                    best_parent = np.where(better, cand, best_parent)
                    best_dev = np.where(better, dev, best_dev)
            parent[s:e] = best_parent
            deviation[s:e] = best_dev
            ancestors[s:e, :k] = ancestors[best_parent, :k]
            ancestors[s:e, k] = np.arange(s, e)
        self.dx = dx.astype(np.int32)
        self.dy = dy.astype(np.int32)
        self.parent = parent
        self.max_deviation = float(deviation.max())
        # ring k occupies [bounds[k], bounds[k+1]); ring 0 is the origin alone
        self.bounds = bounds
        self.window = width
        # flat offsets into a (2r+1)-wide window centred on the origin
        self.flat = (dy + r) * width + (dx + r)

    def __len__(self) -> int:
        return len(self.dx)

    def ray(self, index: int) -> list[tuple[int, int]]:
        """Offsets of the cells on the ray to cell `index`, origin excluded, target last."""
        cells = []
        while index != 0:
            cells.append((int(self.dx[index]), int(self.dy[index])))
            index = int(self.parent[index])
        return cells[::-1]


@lru_cache(maxsize=8)
def ray_tree(range_cells: int) -> RayTree:
    return RayTree(range_cells)


class Lidar:
    """A lidar of fixed range (cells) on a ground-truth map padded once with obstacles.

    `scan(pos)` returns the seen cells as (rows, cols, is_obstacle) in map coordinates.
    """

    def __init__(self, free: np.ndarray, range_cells: int):
        self.tree = ray_tree(int(range_cells))
        r = self.tree.range
        self.shape = free.shape
        # Outside the map counts as obstacle, so rays never leave it and slicing needs no bounds checks.
        self._padded_obstacle = np.pad(~np.asarray(free, dtype=bool), r, constant_values=True)
        self._blocked = np.empty(len(self.tree), dtype=bool)
        self._face_window = np.zeros((self.tree.window, self.tree.window), dtype=np.uint8)

    def visible_mask(self, x: int, y: int) -> tuple[np.ndarray, np.ndarray]:
        """(visible, obstacle) bool arrays over the ray-tree cells for a robot at cell (x, y)."""
        t = self.tree
        r = t.range
        window = self._padded_obstacle[y : y + 2 * r + 1, x : x + 2 * r + 1]
        obstacle = window.reshape(-1)[t.flat] if window.flags.c_contiguous else window.ravel()[t.flat]
        blocked = self._blocked
        parent = t.parent
        bounds = t.bounds
        blocked[0] = False  # the robot's own cell never blocks its rays
        for k in range(1, r + 1):
            s, e = bounds[k], bounds[k + 1]
            np.logical_or(blocked[parent[s:e]], obstacle[s:e], out=blocked[s:e])
        visible = ~blocked[parent]
        visible[0] = True
        return visible, obstacle

    def scan(self, position) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, y = int(position[0]), int(position[1])
        h, w = self.shape
        if not (0 <= x < w and 0 <= y < h):
            raise ValueError(f"lidar position {(x, y)} is outside the {w}x{h} map")
        visible, obstacle = self.visible_mask(x, y)
        t = self.tree
        # A wall met at a grazing angle is hit on its face, not at its centre: every obstacle cell
        # next to a seen free cell is seen too, so walls leave no unknown seams (fake frontiers).
        window = self._face_window
        window.fill(0)
        window.reshape(-1)[t.flat] = visible & ~obstacle
        faces = cv2.dilate(window, _KERNEL).reshape(-1)[t.flat].astype(bool)
        visible |= obstacle & faces
        rows = t.dy[visible] + y
        cols = t.dx[visible] + x
        occ = obstacle[visible]
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        return rows[inside], cols[inside], occ[inside]


def reference_visible(free: np.ndarray, position, range_cells: int) -> np.ndarray:
    """Brute-force per-cell line of sight (for tests): walk each target's ray cell by cell.

    Independent of the ring-by-ring vectorisation: for every cell of the disc it follows that cell's
    ray (`RayTree.ray`) in plain Python and stops at the first cell that is an obstacle or off the map.
    Returns a bool [H, W] mask of the seen cells.
    """
    h, w = free.shape
    x0, y0 = int(position[0]), int(position[1])
    tree = ray_tree(int(range_cells))
    seen = np.zeros((h, w), dtype=bool)
    for i in range(len(tree)):
        ray = tree.ray(i)
        clear = True
        for cx, cy in ray[:-1]:
            x, y = x0 + cx, y0 + cy
            if not (0 <= x < w and 0 <= y < h and free[y, x]):
                clear = False
                break
        x, y = x0 + int(tree.dx[i]), y0 + int(tree.dy[i])
        if clear and 0 <= x < w and 0 <= y < h:
            seen[y, x] = True
    # faces: an obstacle cell in range next to a seen free cell is seen
    faces = np.zeros_like(seen)
    for i in range(len(tree)):
        x, y = x0 + int(tree.dx[i]), y0 + int(tree.dy[i])
        if 0 <= x < w and 0 <= y < h and not free[y, x] and not seen[y, x]:
            for ny in range(y - 1, y + 2):
                for nx in range(x - 1, x + 2):
                    if 0 <= nx < w and 0 <= ny < h and seen[ny, nx] and free[ny, nx]:
                        faces[y, x] = True
    return seen | faces
