"""Observations as compact network inputs, and padded batches of them.

`GraphInput` keeps one observation in the form a replay buffer can hold many of: node features,
the adjacency as CSR neighbour lists (self loop first), the current node and the action slots.
`collate` pads a list of them to the largest graph of the batch (no graph is ever cut or skipped).

The network reads the observation's features (`ir2swarm.observation.FEATURES`) with x, y made
relative to the robot's node (the observation keeps absolute map coordinates for every other
reader: a policy should not have to relearn a corridor for every place it appears in), plus two
features derived from the same observation, its graph and utilities (`INPUT_FEATURES`, between
the paper's six and the observation's goal features):
  path_from_robot   shortest-path length along the graph from the robot's node, / PATH_SCALE
  path_to_frontier  shortest-path length to the nearest node with utility > 0, / PATH_SCALE
(both clipped at PATH_CLIP; unreachable = PATH_CLIP; a robot farther than FAR_FRONTIER from the
nearest utility reads path_to_frontier shifted so its own node sits at FAR_FRONTIER). Attention
layers only pass information a few graph hops; these carry the whole graph's distances to every
node, so the pointer can tell which neighbour leads toward far frontiers once the robot's
surroundings are explored (without them the small network trained here stood still in explored
rooms: 83-161 of 196 steps on a hybrid map).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ir2swarm.observation import FEATURES, Observation

PAPER_FEATURES = FEATURES[:6]  # x, y, utility, guidepost, position, map_surplus
PATH_FEATURES = ("path_from_robot", "path_to_frontier")
GOAL_FEATURES = FEATURES[6:]  # goal_lower, goal_higher, own_goal, claim_lower
# Order matters: a model reads the first NetConfig.n_features columns, so models trained before the
# goal features were added (n_features 8), or before claim_lower (11), still read exactly what they
# were trained on.
INPUT_FEATURES = PAPER_FEATURES + PATH_FEATURES + GOAL_FEATURES
PATH_SCALE = 100.0  # cells
PATH_CLIP = 10.0
# path_to_frontier as read from a robot whose nearest utility is farther than this (in PATH_SCALE
# units): every node's value is lowered by the same amount so the robot's node reads FAR_FRONTIER.
# Clipped, every node of such a graph read PATH_CLIP and no neighbour looked closer to the
# frontier: on corridor mazes (remaining frontier 1200-1400 cells of path away) the policy paced
# between the same nodes for the last 90 steps (eval seed 3, map 90: D 7226 at 62.8 % explored;
# shifted, success in 131 steps). Below PATH_CLIP with room for a long edge on either side.
FAR_FRONTIER = 7.0


@dataclass
class GraphInput:
    features: np.ndarray  # float32 [N, F]
    indptr: np.ndarray  # int32 [N + 1]
    indices: np.ndarray  # int32 [E]: neighbours of node i are indices[indptr[i]:indptr[i+1]], itself first
    current: int
    slots: np.ndarray  # int64 [K], -1 = empty
    slot_mask: np.ndarray  # bool [K]

    @property
    def n_nodes(self) -> int:
        return len(self.features)

    @property
    def nbytes(self) -> int:
        return self.features.nbytes + self.indptr.nbytes + self.indices.nbytes + self.slots.nbytes + self.slot_mask.nbytes


def from_observation(obs: Observation) -> GraphInput:
    n = len(obs.features)
    feats = np.empty((n, len(INPUT_FEATURES)), dtype=np.float32)
    p, q = len(PAPER_FEATURES), len(PAPER_FEATURES) + len(PATH_FEATURES)
    feats[:, :p] = obs.features[:, :p]
    feats[:, q:] = obs.features[:, p:]
    feats[:, 0:2] -= obs.features[obs.current_index, 0:2]
    adj = np.asarray(obs.adjacency, dtype=bool)
    rows, cols = np.nonzero(adj | np.eye(n, dtype=bool))
    order = np.lexsort((cols != rows, rows))  # by row, the node itself first
    rows, cols = rows[order], cols[order]
    indptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int32)
    feats[:, p:q] = path_features(obs, rows, cols)
    return GraphInput(feats, indptr, cols.astype(np.int32), int(obs.current_index),
                      np.asarray(obs.neighbor_indices, dtype=np.int64).copy(), np.asarray(obs.neighbor_mask, dtype=bool).copy())


def path_features(obs: Observation, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """[N, 2]: graph path length from the robot's node and to the nearest node with utility."""
    n = len(obs.features)
    off = rows != cols
    r, c = rows[off], cols[off]
    length = np.hypot(*(obs.node_xy[r] - obs.node_xy[c]).T.astype(float))
    graph = csr_matrix((np.maximum(length, 1e-6), (r, c)), shape=(n, n))
    out = np.full((n, 2), PATH_CLIP, dtype=np.float32)
    out[:, 0] = dijkstra(graph, directed=False, indices=int(obs.current_index))
    sources = np.flatnonzero(obs.features[:, FEATURES.index("utility")] > 0)
    if len(sources):
        out[:, 1] = dijkstra(graph, directed=False, indices=sources, min_only=True)
    out /= PATH_SCALE
    here = out[int(obs.current_index), 1]
    if np.isfinite(here) and here > FAR_FRONTIER:  # relative distances, not a wall of PATH_CLIP
        out[:, 1] = np.maximum(out[:, 1] - (here - FAR_FRONTIER), 0.0)
    out[~np.isfinite(out)] = PATH_CLIP
    return np.minimum(out, PATH_CLIP)


def collate(items: list[GraphInput], device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """Pad to the batch's largest node count (see ir2swarm.policy.network for the shapes)."""
    b = len(items)
    n = max(g.n_nodes for g in items)
    k = len(items[0].slots)
    features = np.zeros((b, n, items[0].features.shape[1]), dtype=np.float32)
    adj = np.zeros((b, n, n), dtype=bool)
    adj[:, np.arange(n), np.arange(n)] = True  # padded nodes attend to themselves only (no empty softmax)
    node_mask = np.zeros((b, n), dtype=bool)
    current = np.zeros(b, dtype=np.int64)
    slots = np.zeros((b, k), dtype=np.int64)
    slot_mask = np.zeros((b, k), dtype=bool)
    for i, g in enumerate(items):
        m = g.n_nodes
        features[i, :m] = g.features
        node_mask[i, :m] = True
        adj[i, np.repeat(np.arange(m), np.diff(g.indptr)), g.indices] = True
        current[i] = g.current
        slots[i] = np.where(g.slot_mask, g.slots, 0)
        slot_mask[i] = g.slot_mask
    t = lambda a: torch.from_numpy(a).to(device)  # noqa: E731
    return {"features": t(features), "adj": t(adj), "node_mask": t(node_mask),
            "current": t(current), "slots": t(slots), "slot_mask": t(slot_mask)}
