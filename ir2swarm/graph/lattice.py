"""Candidate viewpoints: a fixed lattice over the map whose points become nodes once known free.

Node ids everywhere are flat cell indices (y * W + x), so every robot names a cell the same way
and a node's position is its id. Dense (local-graph) edges join lattice points to the offsets of
a fixed stencil: the k-1 nearest lattice offsets in complete distance shells (28 offsets up to 3
steps for k=30), which is the kNN of a full lattice. Their line-of-sight results are cached per
(point, offset) and invalidated only where cells changed free-status.
"""

from __future__ import annotations

import cv2
import numpy as np

from ir2swarm.graph.los import segments_clear

UNKNOWN_LOS, BLOCKED, CLEAR = -1, 0, 1


def stencil_offsets(max_count: int) -> np.ndarray:
    """Lattice offsets (di, dj) of the complete distance shells holding at most max_count offsets."""
    r = int(np.ceil(np.sqrt(max_count))) + 1
    dj, di = np.mgrid[-r : r + 1, -r : r + 1]
    d2 = (di * di + dj * dj).ravel()
    keep = d2 > 0
    shells = np.unique(d2[keep])
    counts = np.array([np.count_nonzero(d2 <= s) - 1 for s in shells])
    limit = shells[counts <= max_count].max() if (counts <= max_count).any() else shells[0]
    sel = keep & (d2 <= limit)
    return np.stack([di.ravel()[sel], dj.ravel()[sel]], axis=1)


class Lattice:
    def __init__(self, shape: tuple[int, int], spacing: int, k_neighbors: int):
        self.height, self.width = int(shape[0]), int(shape[1])
        self.spacing = s = int(spacing)
        self.origin = o = s // 2  # centred so the outer wall row is not a lattice row
        self.nx = max(0, (self.width - 1 - o) // s + 1)
        self.ny = max(0, (self.height - 1 - o) // s + 1)
        self.xs = o + s * np.arange(self.nx)
        self.ys = o + s * np.arange(self.ny)
        self.ids = self.ys[:, None].astype(np.int64) * self.width + self.xs[None, :]  # (ny, nx)
        offsets = stencil_offsets(k_neighbors - 1)
        # each undirected stencil edge once: the half with dj > 0, or dj == 0 and di > 0
        self.half = offsets[(offsets[:, 1] > 0) | ((offsets[:, 1] == 0) & (offsets[:, 0] > 0))]
        self.stencil_reach = float(np.hypot(*self.half.T).max() * s)
        self._column = np.full(self.width, -1, dtype=np.int64)  # lattice index of a column, or -1
        self._column[self.xs] = np.arange(self.nx)
        self._row = np.full(self.height, -1, dtype=np.int64)
        self._row[self.ys] = np.arange(self.ny)
        self.reset()

    def reset(self) -> None:
        self.active = np.zeros((self.ny, self.nx), dtype=bool)
        self.los = np.full((self.ny, self.nx, len(self.half)), UNKNOWN_LOS, dtype=np.int8)

    # -- geometry ------------------------------------------------------------------------------
    def on_lattice(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (self._column[x] >= 0) & (self._row[y] >= 0)

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(j, i) lattice indices of lattice cells."""
        return self._row[y], self._column[x]

    def block(self, v: np.ndarray, n: int) -> np.ndarray:
        """Index of the lattice block (cells nearest one lattice row/column) holding coordinate v."""
        return np.clip((v - self.origin + self.spacing // 2) // self.spacing, 0, n - 1)

    def box(self, cx: int, cy: int, half: int) -> tuple[slice, slice]:
        """Lattice index slices (rows, cols) of the points with |x-cx| <= half and |y-cy| <= half."""
        s, o = self.spacing, self.origin
        i0, i1 = max(0, -((o - cx + half) // s)), min(self.nx, (cx + half - o) // s + 1)
        j0, j1 = max(0, -((o - cy + half) // s)), min(self.ny, (cy + half - o) // s + 1)
        return slice(j0, max(j0, j1)), slice(i0, max(i0, i1))

    # -- incremental state -----------------------------------------------------------------------
    def refresh_active(self, free: np.ndarray, cells: np.ndarray | None) -> None:
        """Re-read the free state of the lattice points among `cells` (flat; None = everywhere)."""
        if cells is None:
            self.active = free[self.ys[:, None], self.xs[None, :]] if self.nx and self.ny else self.active
            return
        y, x = np.divmod(cells, self.width)
        on = self.on_lattice(x, y)
        if on.any():
            j, i = self.index(x[on], y[on])
            self.active[j, i] = free[y[on], x[on]]

    def invalidate(self, gained: np.ndarray, lost: np.ndarray) -> None:
        """Forget cached LOS results that cells turning free (gained) or non-free (lost) may flip."""
        for cells, stale in ((gained, BLOCKED), (lost, CLEAR)):
            if cells.size == 0:
                continue
            y, x = np.divmod(cells, self.width)
            hit = np.zeros((self.ny, self.nx), dtype=np.uint8)
            hit[self.block(y, self.ny), self.block(x, self.nx)] = 1
            for h, (di, dj) in enumerate(self.half):
                # a segment u -> u+o stays inside the lattice blocks between its endpoints
                kernel = np.ones((abs(dj) + 1, abs(di) + 1), np.uint8)
                near = cv2.dilate(hit, kernel, anchor=(0 if di >= 0 else -di, 0 if dj >= 0 else -dj))
                cache = self.los[:, :, h]
                cache[(near > 0) & (cache == stale)] = UNKNOWN_LOS

    def _pair_slices(self, di: int, dj: int):
        u = (slice(max(0, -dj), self.ny - max(0, dj)), slice(max(0, -di), self.nx - max(0, di)))
        v = (slice(max(0, dj), self.ny - max(0, -dj)), slice(max(0, di), self.nx - max(0, -di)))
        return u, v

    def dense_edges(self, in_graph: np.ndarray, local: np.ndarray, free: np.ndarray) -> np.ndarray:
        """(E, 2) node-id pairs of stencil edges with both ends in the graph and one end local."""
        candidates = []
        for h, (di, dj) in enumerate(self.half):
            u, v = self._pair_slices(di, dj)
            want = in_graph[u] & in_graph[v] & (local[u] | local[v])
            candidates.append((u, v, want))
        # line of sight for every wanted pair not cached yet, in one batch
        todo = []  # (offset, row, column) of each such pair's first end
        for h, (u, _, want) in enumerate(candidates):
            j, i = np.nonzero(want & (self.los[u][..., h] == UNKNOWN_LOS))
            todo.append((np.full(j.size, h), j + u[0].start, i + u[1].start))
        hs, ju, iu = (np.concatenate(part) for part in zip(*todo))
        if hs.size:
            jv, iv = ju + self.half[hs, 1], iu + self.half[hs, 0]
            a = np.stack([self.xs[iu], self.ys[ju]], axis=1)
            b = np.stack([self.xs[iv], self.ys[jv]], axis=1)
            self.los[ju, iu, hs] = np.where(segments_clear(free, a, b), CLEAR, BLOCKED)
        pairs = []
        for h, (u, v, want) in enumerate(candidates):
            ok = want & (self.los[u][..., h] == CLEAR)
            pairs.append(np.stack([self.ids[u][ok], self.ids[v][ok]], axis=1))
        return np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)
