"""The graph the planners see: global ∪ local nodes with every edge, frozen for one decision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra


@dataclass(frozen=True)
class CombinedGraph:
    shape: tuple[int, int]  # (H, W) of the map
    ids: np.ndarray  # int64 [N], sorted node ids (flat cell index y * W + x)
    xy: np.ndarray  # int64 [N, 2] (x, y)
    utility: np.ndarray  # int32 [N], visible frontier points
    is_global: np.ndarray  # bool [N]
    is_local: np.ndarray  # bool [N]
    adjacency: csr_matrix  # float [N, N], symmetric, edge lengths in cells
    centres: np.ndarray  # int64 [C], indices of the frontier-centre nodes
    k: int  # action-set size

    @staticmethod
    def build(shape: tuple[int, int], ids: np.ndarray, utility: np.ndarray, is_global: np.ndarray, is_local: np.ndarray,
              edges: np.ndarray, k: int, centre_radius: float, min_centre_utility: int,
              centres: np.ndarray | None = None) -> "CombinedGraph":
        """Sort the nodes, index the edges; `centres` (indices after sorting) skips re-clustering
        when the nodes and their utilities are the same as in a previous build."""
        order = np.argsort(ids, kind="stable")
        ids = ids[order]
        y, x = np.divmod(ids, shape[1])
        xy = np.stack([x, y], axis=1)
        n = len(ids)
        e = np.searchsorted(ids, np.asarray(edges, dtype=np.int64).reshape(-1, 2))
        lo, hi = e.min(axis=1), e.max(axis=1)
        key = np.unique(lo[lo != hi] * n + hi[lo != hi])  # each undirected edge once
        lo, hi = np.divmod(key, n)
        rows, cols = np.concatenate([lo, hi]), np.concatenate([hi, lo])
        order_e = np.argsort(rows * n + cols, kind="stable")
        rows, cols = rows[order_e], cols[order_e]
        length = np.hypot(*(xy[rows] - xy[cols]).T)
        indptr = np.searchsorted(rows, np.arange(n + 1))
        adj = csr_matrix((length, cols, indptr), shape=(n, n))
        utility = utility[order]
        if centres is None:
            centres = frontier_centres(xy, utility, centre_radius, min_centre_utility)
        return CombinedGraph(shape, ids, xy, utility, is_global[order], is_local[order], adj, centres, k)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def width(self) -> int:
        return self.shape[1]

    def index_of(self, node_ids) -> np.ndarray:
        """Indices of node ids (-1 where absent)."""
        node_ids = np.asarray(node_ids, dtype=np.int64)
        if len(self.ids) == 0:
            return np.full(node_ids.shape, -1, dtype=np.int64)
        i = np.minimum(np.searchsorted(self.ids, node_ids), len(self.ids) - 1)
        return np.where(self.ids[i] == node_ids, i, -1)

    def nearest(self, xy) -> int:
        """Index of the node closest (Euclidean) to the cell xy; -1 for an empty graph."""
        if len(self.ids) == 0:
            return -1
        d = ((self.xy - np.asarray(xy, dtype=np.int64)[:2]) ** 2).sum(1)
        return int(np.argmin(d))

    def neighbors(self, index: int) -> np.ndarray:
        """Action set: the node itself, then its neighbours by edge length, at most k in all."""
        s, e = self.adjacency.indptr[index], self.adjacency.indptr[index + 1]
        nbrs = self.adjacency.indices[s:e][np.argsort(self.adjacency.data[s:e], kind="stable")]
        return np.concatenate([[index], nbrs])[: self.k].astype(np.int64)

    def dijkstra(self, source: int) -> tuple[np.ndarray, np.ndarray]:
        """(distance along the graph, predecessor) from `source` to every node."""
        dist, pred = dijkstra(self.adjacency, directed=False, indices=source, return_predecessors=True)
        return dist, pred

    def path(self, a: int, b: int) -> tuple[list[int], float]:
        """Shortest path a -> b as node indices and its length ([] and inf if unreachable)."""
        dist, pred = self.dijkstra(a)
        return walk(pred, a, b), float(dist[b])


def walk(pred: np.ndarray, source: int, target: int) -> list[int]:
    """Path source -> target from a Dijkstra predecessor row ([] if unreachable)."""
    if source == target:
        return [source]
    if pred[target] < 0:
        return []
    path = [target]
    while path[-1] != source:
        path.append(int(pred[path[-1]]))
    return path[::-1]


def frontier_centres(xy: np.ndarray, utility: np.ndarray, radius: float, min_utility: int) -> np.ndarray:
    """Greedy clustering: the best remaining viewpoint is a centre and claims all within radius."""
    cand = np.flatnonzero(utility >= min_utility)
    if cand.size == 0:
        return cand.astype(np.int64)
    cand = cand[np.argsort(-utility[cand], kind="stable")]
    pts = xy[cand].astype(float)
    close = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1) <= radius**2
    alive = np.ones(len(cand), dtype=bool)
    centres = []
    for i in range(len(cand)):
        if alive[i]:
            centres.append(cand[i])
            alive &= ~close[i]
    return np.array(centres, dtype=np.int64)
