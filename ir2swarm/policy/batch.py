"""Observations as compact network inputs, and padded batches of them.

`GraphInput` keeps one observation in the form a replay buffer can hold many of: node features,
the adjacency as CSR neighbour lists (self loop first), the current node and the action slots.
`collate` pads a list of them to the largest graph of the batch (no graph is ever cut or skipped).

The x, y features are made relative to the robot's node here (the observation keeps absolute
map coordinates for every other reader): a policy should not have to relearn a corridor for every
place it appears in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ir2swarm.observation import Observation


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
    feats = obs.features.astype(np.float32, copy=True)
    feats[:, 0:2] -= feats[obs.current_index, 0:2]
    adj = np.asarray(obs.adjacency, dtype=bool)
    n = len(feats)
    rows, cols = np.nonzero(adj | np.eye(n, dtype=bool))
    order = np.lexsort((cols != rows, rows))  # by row, the node itself first
    rows, cols = rows[order], cols[order]
    indptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int32)
    return GraphInput(feats, indptr, cols.astype(np.int32), int(obs.current_index),
                      np.asarray(obs.neighbor_indices, dtype=np.int64).copy(), np.asarray(obs.neighbor_mask, dtype=bool).copy())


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
