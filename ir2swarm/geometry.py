"""Line of sight between cell centres on a boolean free mask, shared by motion, graph and planners.

All segments of a batch become the rows of one array of sample cells (one or two per step along
the major axis), looked up in the mask at once and reduced per row, so the cost is a handful of
numpy passes whatever the number of segments. Rounding is exact (see _EPS), so (a, b) and (b, a)
give the same answer.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra


_EPS = 1e-9  # makes floor(v + 1/2) round exact ties up; every other v is >= 1/(2n) from a tie


def segments_clear(free: np.ndarray, a: np.ndarray, b: np.ndarray, conservative: bool = True) -> np.ndarray:
    """bool[M]: whether every cell the segment a[i] -> b[i] passes through is free.

    free: bool [H, W]; a, b: int (M, 2) as (x, y), inside the map.
    conservative=True checks every cell the segment touches (the exact supercover: a segment that
    only grazes a cell corner counts as touching it), so an edge that passes never crosses a
    non-free cell. conservative=False samples one cell per step (Bresenham-like, rounding half
    up): a third of the work, good enough for counting visible frontiers.
    """
    a = np.asarray(a, dtype=np.int64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.int64).reshape(-1, 2)
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    width = free.shape[1]
    flat_free = free.reshape(-1)
    d = b - a
    x_major = np.abs(d[:, 0]) >= np.abs(d[:, 1])
    n = np.maximum(np.abs(d[:, 0]), np.abs(d[:, 1]))
    # per segment: flat index of the major-axis cell at step t is base + step * t, and the minor
    # coordinate at step t is a_min + t * slope (rounded), counted in units of minor_stride
    a_maj, a_min = np.where(x_major, a[:, 0], a[:, 1]), np.where(x_major, a[:, 1], a[:, 0])
    d_maj, d_min = np.where(x_major, d[:, 0], d[:, 1]), np.where(x_major, d[:, 1], d[:, 0])
    major_stride = np.where(x_major, 1, width)
    base = (a_maj * major_stride)[:, None]
    step = (np.sign(d_maj) * major_stride)[:, None]
    offset = (a_min + 0.5 + _EPS)[:, None]
    slope = (d_min / np.maximum(n, 1))[:, None]
    minor_stride = np.where(x_major, width, 1)[:, None]
    nn = n[:, None]
    # one row per segment; past its end a row repeats the end cell, so rows need no ragged layout
    t = np.minimum(np.arange(int(n.max()) + 1)[None, :], nn)
    major = base + step * t
    if conservative:
        # Within one major-axis step the segment spans minor coordinates [m(t-1/2), m(t+1/2)]
        # (clipped to the endpoints), at most one cell apart since |slope| <= 1: check both ends.
        lo = np.floor(offset + np.maximum(t - 0.5, 0) * slope).astype(np.int64)
        hi = np.floor(offset + np.minimum(t + 0.5, nn) * slope).astype(np.int64)
        ok = flat_free[major + lo * minor_stride] & flat_free[major + hi * minor_stride]
    else:
        ok = flat_free[major + np.floor(offset + t * slope).astype(np.int64) * minor_stride]
    return ok.all(axis=1)


def grid_edges(free: np.ndarray, corner_cutting: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The 8-connected grid over free cells, each undirected edge once: (flat, index, rows, cols, weights).

    flat: flat indices of the free cells; index: flat cell -> node number (-1 where blocked);
    rows, cols: node numbers of each edge; weights: 1 or sqrt(2). corner_cutting=False lets a
    diagonal step through only when both side cells are free (as graph edges and motion require)."""
    h, w = free.shape
    flat = np.flatnonzero(free)
    index = np.full(free.size, -1, dtype=np.int64)
    index[flat] = np.arange(len(flat))
    ys, xs = np.divmod(flat, w)
    rows, cols, weights = [], [], []
    for dy, dx, step in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, float(np.sqrt(2.0))), (1, -1, float(np.sqrt(2.0)))):
        ny, nx = ys + dy, xs + dx
        ok = (ny < h) & (nx >= 0) & (nx < w)
        ok[ok] = free[ny[ok], nx[ok]]
        if dy and dx and not corner_cutting:
            ok[ok] = free[ys[ok] + dy, xs[ok]] & free[ys[ok], xs[ok] + dx]
        rows.append(index[flat[ok]])
        cols.append(index[ny[ok] * w + nx[ok]])
        weights.append(np.full(int(ok.sum()), step))
    return flat, index, np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)


def geodesic_from(free: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """8-connected geodesic distance (1 per side step, sqrt(2) per diagonal; a diagonal may pass
    between two blocked cells, which keeps this a lower bound) from the nearest `sources` cell
    (bool [H, W] mask) to every cell; inf where blocked or unreachable."""
    free = np.asarray(free, dtype=bool)
    src = np.asarray(sources, dtype=bool) & free
    h, w = free.shape
    out = np.full((h, w), np.inf)
    if not src.any():
        return out
    flat, index, r, c, wt = grid_edges(free, corner_cutting=True)
    graph = csr_matrix((wt, (r, c)), shape=(len(flat), len(flat)))
    dist = dijkstra(graph, directed=False, indices=index[np.flatnonzero(src)], min_only=True)
    out.reshape(-1)[flat] = dist
    return out
