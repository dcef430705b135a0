"""Exploration utility: how many frontier points a node sees within range.

Frontier cells are pooled to one representative cell per pool x pool block (the authors count
frontiers on a belief block-reduced by 4), kept per block and refreshed only where the frontier
changed. A batch of nodes gathers its candidate blocks through a precomputed disc of block
offsets and checks all (node, frontier point) pairs with one vectorised LOS call.
"""

from __future__ import annotations

import cv2
import numpy as np

from ir2swarm.graph.los import segments_clear


class FrontierPool:
    def __init__(self, shape: tuple[int, int], pool: int, utility_range: float):
        self.height, self.width = int(shape[0]), int(shape[1])
        self.pool = b = int(pool)
        self.nby, self.nbx = -(-self.height // b), -(-self.width // b)
        self.range = float(utility_range)
        # blocks that may hold a point within range of a node in block (0, 0)
        r = int(np.ceil(self.range / b)) + 1
        dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
        near = np.maximum(np.abs(dx) - 1, 0) ** 2 + np.maximum(np.abs(dy) - 1, 0) ** 2 <= (self.range / b) ** 2
        self.pad = r
        self._padded_width = self.nbx + 2 * r
        self.disc = (dy[near] * self._padded_width + dx[near]).astype(np.int64)  # flat offsets
        self.reset()

    def reset(self) -> None:
        # padded with empty blocks, so a node's disc of blocks never needs bounds checks
        r = self.pad
        self._padded = np.full((self.nby + 2 * r, self.nbx + 2 * r), -1, dtype=np.int64)

    @property
    def rep(self) -> np.ndarray:
        """int64 [nby, nbx]: flat index of each block's frontier representative, -1 if none (a view;
        computed on access so that copies of the pool stay consistent)."""
        r = self.pad
        return self._padded[r : r + self.nby, r : r + self.nbx]

    def refresh(self, frontier: np.ndarray, cells: np.ndarray | None) -> None:
        """Re-pick representatives of the blocks holding `cells` (flat; None = every block)."""
        b, w = self.pool, self.width
        if cells is None:
            blocks = np.arange(self.nby * self.nbx)
        else:
            y, x = np.divmod(cells, w)
            blocks = np.unique((y // b) * self.nbx + x // b)
        by, bx = np.divmod(blocks, self.nbx)
        oy, ox = np.divmod(np.arange(b * b), b)
        cy = by[:, None] * b + oy[None, :]
        cx = bx[:, None] * b + ox[None, :]
        inside = (cy < self.height) & (cx < w)
        hit = np.zeros(cy.shape, dtype=bool)
        hit[inside] = frontier[cy[inside], cx[inside]]
        first = np.argmax(hit, axis=1)
        rows = np.arange(len(blocks))
        self.rep[by, bx] = np.where(hit[rows, first], cy[rows, first] * w + cx[rows, first], -1)

    def dirty_blocks(self, cells: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
        """(bool mask, (row0, col0)): blocks with a point within range of any of `cells`, over the
        window of blocks starting at (row0, col0) that can hold such blocks (all False elsewhere)."""
        y, x = np.divmod(cells, self.width)
        by, bx = y // self.pool, x // self.pool
        # centre distance d (blocks) between blocks whose points are within range: d <= range/b + sqrt 2
        reach = self.range / self.pool + np.sqrt(2)
        pad = int(np.ceil(reach))
        y0, x0 = max(0, by.min() - pad), max(0, bx.min() - pad)
        y1, x1 = min(self.nby, by.max() + pad + 1), min(self.nbx, bx.max() + pad + 1)
        clear = np.ones((y1 - y0, x1 - x0), dtype=np.uint8)
        clear[by - y0, bx - x0] = 0
        dist = cv2.distanceTransform(clear, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return dist <= reach, (y0, x0)

    def block_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return xy[:, 1] // self.pool, xy[:, 0] // self.pool

    def utilities(self, free: np.ndarray, nodes_xy: np.ndarray) -> np.ndarray:
        """int32[N]: frontier points within range and in line of sight of each node."""
        n = len(nodes_xy)
        if n == 0:
            return np.zeros(0, dtype=np.int32)
        nodes_xy = np.asarray(nodes_xy, dtype=np.int64)
        by, bx = self.block_of(nodes_xy)
        centre = (by + self.pad) * self._padded_width + bx + self.pad
        reps = self._padded.reshape(-1)[centre[:, None] + self.disc[None, :]]
        node_idx, col = np.nonzero(reps >= 0)
        cells = reps[node_idx, col]
        ty, tx = np.divmod(cells, self.width)
        src = nodes_xy[node_idx]
        near = (tx - src[:, 0]) ** 2 + (ty - src[:, 1]) ** 2 <= self.range**2
        node_idx, src = node_idx[near], src[near]
        dst = np.stack([tx[near], ty[near]], axis=1)
        seen = segments_clear(free, src, dst, conservative=False)
        return np.bincount(node_idx[seen], minlength=n).astype(np.int32)


class UtilityCache:
    """Per-node utilities with stale flags: lattice nodes in (ny, nx) arrays, off-lattice nodes
    in a dict. A node is recounted only when it is in the graph and something within utility
    range of it changed since its last count."""

    def __init__(self, pool: FrontierPool, xs: np.ndarray, ys: np.ndarray, width: int):
        self.pool, self.xs, self.ys, self.width = pool, xs, ys, int(width)
        self.reset()

    def reset(self) -> None:
        self.lattice = np.zeros((len(self.ys), len(self.xs)), dtype=np.int32)
        self.lattice_stale = np.ones((len(self.ys), len(self.xs)), dtype=bool)
        self.extra: dict[int, int | None] = {}  # None = stale

    def mark_stale(self, cells: np.ndarray) -> None:
        """Cells changed (state or frontier): nodes within range of them must be recounted."""
        dirty, (r0, c0) = self.pool.dirty_blocks(cells)
        b = self.pool.pool
        rows, cols = self.ys // b - r0, self.xs // b - c0
        rin = (rows >= 0) & (rows < dirty.shape[0])
        cin = (cols >= 0) & (cols < dirty.shape[1])
        if rin.any() and cin.any():
            self.lattice_stale[np.ix_(np.flatnonzero(rin), np.flatnonzero(cin))] |= dirty[np.ix_(rows[rin], cols[cin])]
        for node in self.extra:
            r, c = node // self.width // b - r0, node % self.width // b - c0
            if 0 <= r < dirty.shape[0] and 0 <= c < dirty.shape[1] and dirty[r, c]:
                self.extra[node] = None

    def values(self, free: np.ndarray, lattice_mask: np.ndarray, extra_ids: np.ndarray) -> np.ndarray:
        """Utilities of the lattice nodes under lattice_mask (row-major) then of extra_ids."""
        stale = lattice_mask & self.lattice_stale
        if stale.any():
            j, i = np.nonzero(stale)
            self.lattice[j, i] = self.pool.utilities(free, np.stack([self.xs[i], self.ys[j]], axis=1))
            self.lattice_stale[j, i] = False
        extra = extra_ids.tolist()
        self.extra = {n: self.extra.get(n) for n in extra}  # forget nodes that left the graph
        todo = [n for n in extra if self.extra[n] is None]
        if todo:
            xy = np.stack([np.array(todo) % self.width, np.array(todo) // self.width], axis=1)
            self.extra.update(zip(todo, self.pool.utilities(free, xy).tolist()))
        return np.concatenate([self.lattice[lattice_mask], np.array([self.extra[n] for n in extra], dtype=np.int32)])
