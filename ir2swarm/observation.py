"""The one observation builder used by training, evaluation and the runtime (paper, "Observation Space").

Each node of the combined graph carries six features, in the order of FEATURES:
  x, y          position times coord_scale
  utility       visible frontier points times utility_scale
  guidepost     1 if this robot has visited the node
  position      -1 on the own robot's node, +1 on a node a teammate is believed at, else 0
  map_surplus   s_j: along the graph's shortest path from the robot to each teammate k whose map
                deficit dM = own_explored - teammate_explored is at least dM_min,
                s_j = d_j (dM' - s_min) / d_k + s_min  (dM' = dM * surplus_scale; d_j the distance
                along the path, d_k its length), the maximum over overlapping paths, 0 elsewhere.
Sources of the defaults: authors = marmotlab/IR2-Multi-Robot-RL-Exploration parameter.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from ir2swarm.graph.combined import CombinedGraph, walk

FEATURES = ("x", "y", "utility", "guidepost", "position", "map_surplus")


@dataclass(frozen=True)
class ObservationParams:
    coord_scale: float | None = None
    """None = 1 / max(H, W). Authors: NODE_COORDS_SCALING_FACTOR = 1/1000 (complex), 1/640 (easy)."""
    utility_scale: float = 1 / 50
    """Authors: NODE_UTILITY_SCALING_FACTOR (their frontier points are pooled by 4, as ours by default)."""
    surplus_min_value: float = 0.1
    """s_min. Authors: MAP_DELTA_MIN_CONST."""
    surplus_min_delta: float | None = None
    """dM_min in cells; None = 1 % of the map area H*W. Authors: MIN_MAP_DELTA_MAP_RATIO=0.01 times the map area."""
    surplus_scale: float | None = None
    """dM' = dM * surplus_scale; None = 8 / (H*W). Authors: MAP_DELTA_NORM_FACTOR / map area."""


@dataclass
class Observation:
    node_ids: np.ndarray  # int64 [N], flat cell ids (stable across steps and robots)
    node_xy: np.ndarray  # int64 [N, 2]
    features: np.ndarray  # float32 [N, len(FEATURES)]
    adjacency: np.ndarray  # bool [N, N], True = edge; the diagonal is True (a node neighbours itself)
    current_index: int
    neighbor_indices: np.ndarray  # int64 [k]: the action set, current node first, padded with -1
    neighbor_mask: np.ndarray  # bool [k], True where neighbor_indices is a real node


def build_observation(graph: Any, robot_xy, teammates: Mapping[int, Any], own_explored_cells: int,
                      visited: Iterable[int] | np.ndarray, params: ObservationParams | None = None,
                      map_surplus: bool = True) -> Observation:
    """Observation of one robot from its graph (a HierarchicalGraph or a CombinedGraph).

    teammates: id -> object with `.position` ((x, y) or None when unknown) and `.explored_cells`
    (int or None). visited: node ids (y * W + x) this robot has visited. map_surplus=False is the
    ablation: that feature is all zeros.
    """
    p = params or ObservationParams()
    g: CombinedGraph = graph.combined if hasattr(graph, "combined") else graph
    area = float(g.shape[0] * g.shape[1])
    n = len(g)
    if n == 0:
        raise ValueError("the graph has no node yet: update it with a belief first")
    current = g.nearest(robot_xy)

    feats = np.zeros((n, len(FEATURES)), dtype=np.float32)
    feats[:, 0:2] = g.xy * (p.coord_scale if p.coord_scale is not None else 1.0 / max(g.shape))
    feats[:, 2] = g.utility * p.utility_scale
    visited = np.fromiter(visited, dtype=np.int64) if not isinstance(visited, np.ndarray) else visited
    feats[:, 3] = np.isin(g.ids, visited.astype(np.int64))
    known = {k: t for k, t in teammates.items() if getattr(t, "position", None) is not None}
    for t in known.values():
        feats[g.nearest(t.position), 4] = 1.0
    feats[current, 4] = -1.0
    if map_surplus:
        feats[:, 5] = surplus_utility(g, current, known, own_explored_cells, p, area)

    adjacency = np.zeros((n, n), dtype=bool)
    rows = np.repeat(np.arange(n), np.diff(g.adjacency.indptr))
    adjacency[rows, g.adjacency.indices] = True
    adjacency[np.arange(n), np.arange(n)] = True
    actions = g.neighbors(current)
    neighbor_indices = np.full(g.k, -1, dtype=np.int64)
    neighbor_indices[: len(actions)] = actions
    return Observation(g.ids, g.xy, feats, adjacency, current, neighbor_indices, neighbor_indices >= 0)


def surplus_utility(g: CombinedGraph, current: int, teammates: Mapping[int, Any], own_explored_cells: int,
                    p: ObservationParams, area: float) -> np.ndarray:
    """Map-surplus utility s per node (the paper's equation; see the module docstring)."""
    s = np.zeros(len(g), dtype=np.float32)
    min_delta = p.surplus_min_delta if p.surplus_min_delta is not None else 0.01 * area
    scale = p.surplus_scale if p.surplus_scale is not None else 8.0 / area
    s_min = p.surplus_min_value
    owed = []
    for t in teammates.values():
        explored = getattr(t, "explored_cells", None)
        if explored is not None and own_explored_cells - explored >= min_delta:
            owed.append((g.nearest(t.position), (own_explored_cells - explored) * scale))
    if not owed:
        return s
    dist, pred = g.dijkstra(current)
    for target, delta in owed:
        path = walk(pred, current, target)
        if not path:
            continue  # teammate not reachable on our graph
        d_k = dist[target]
        d_j = dist[path]
        values = d_j * (delta - s_min) / d_k + s_min if d_k > 0 else np.full(len(path), s_min)
        np.maximum.at(s, path, values.astype(np.float32))
    return s
