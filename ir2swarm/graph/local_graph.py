"""The dense local graph (paper, "Local Graph Construction"): which lattice nodes are local, and
the kNN edges of off-lattice nodes (e.g. the start cell) into the dense graph."""

from __future__ import annotations

import cv2
import numpy as np

from ir2swarm.graph.lattice import Lattice
from ir2swarm.graph.los import visible_knn


def local_mask(lattice: Lattice, free: np.ndarray, anchors: list[tuple[tuple[int, int], int]]) -> np.ndarray:
    """bool [ny, nx]: known-free lattice nodes within each anchor's box ((x, y), half side), kept
    to the free component the anchor stands in (no islands seen through a window)."""
    h, w = free.shape
    local = np.zeros((lattice.ny, lattice.nx), dtype=bool)
    for (cx, cy), half in anchors:
        rows, cols = lattice.box(cx, cy, half)
        if rows.start == rows.stop or cols.start == cols.stop or not (0 <= cx < w and 0 <= cy < h):
            continue
        active = lattice.active[rows, cols]
        if free[cy, cx]:
            x0, y0 = max(0, cx - half), max(0, cy - half)
            box = free[y0 : min(h, cy + half + 1), x0 : min(w, cx + half + 1)].view(np.uint8)
            _, labels = cv2.connectedComponents(box, connectivity=8)
            lab = labels[np.ix_(lattice.ys[rows] - y0, lattice.xs[cols] - x0)]
            active = active & (lab == labels[cy - y0, cx - x0])
        local[rows, cols] |= active
    return local


def extra_edges(free: np.ndarray, extra: np.ndarray, ids: np.ndarray, k: int, reach: float) -> np.ndarray:
    """(E, 2) id pairs joining each node of `extra` to its k nearest visible `ids` within reach."""
    if extra.size == 0 or ids.size == 0:
        return np.zeros((0, 2), np.int64)
    w = free.shape[1]
    rows, cols = visible_knn(free, np.stack([extra % w, extra // w], 1), np.stack([ids % w, ids // w], 1), k, reach)
    return np.stack([extra[rows], ids[cols]], axis=1)
