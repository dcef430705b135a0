"""Hierarchical-graph parameters. Defaults are the paper preset for the 1000x1000 complex maps.

Sources: "paper" = the IR2 paper, "authors" = the constant of that name in parameter.py of
marmotlab/IR2-Multi-Robot-RL-Exploration (original values, before its later 2-robot edits).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any


@dataclass(frozen=True)
class GraphParams:
    node_spacing: int = 20
    """Lattice step (cells). Authors: NUM_DENSE_COORDS_WIDTH=50 points across the map width,
    i.e. (W-1)/49 = 20 cells on 1000 px complex maps (13 on 640 px maps; see `for_map`)."""
    local_half: int = 80
    """Half side of the dense box around the robot. Authors: CUR_AGENT_KNN_RAD=80 (paper: box
    of length d_r = 2 d_s)."""
    teammate_local_half: int = 20
    """Half side of the dense box around each teammate's believed position. Authors: OTHER_AGENT_KNN_RAD."""
    k_neighbors: int = 30
    """k of the kNN edges and size of the action set (current node + neighbours). Authors: K_SIZE=30."""
    utility_range: float = 70.0
    """Frontiers further than this from a node do not count toward its utility. Authors: UTILITY_CALC_RANGE."""
    frontier_pool: int = 4
    """Frontier cells are pooled to one point per pool x pool block before counting. Authors:
    the belief is block-reduced by resolution=4 before find_frontier. 1 = count every cell."""
    centre_radius: float = 30.0
    """r_g: non-zero-utility nodes closer than this form one frontier centre. Authors: SPARSIFICATION_CENTERS_KNN_RAD."""
    min_centre_utility: int = 1
    """Smallest utility that makes a node a frontier-centre candidate ("non-zero utility")."""
    merge_radius: float = 30.0
    """r_m: merger removes global nodes this close to a kept node. Authors: GLOBAL_GRAPH_UNIQUE_RAD."""
    downsample_radius: float = 30.0
    """Incoming global nodes this close to a node already held are dropped. Authors: GLOBAL_GRAPH_UNIQUE_RAD."""
    max_global_edge: float = 160.0
    """Longest global-graph edge (about 2x sensor range). Authors: GLOBAL_GRAPH_KNN_RAD."""
    offshoot_unique_radius: float = 40.0
    """No offshoot toward a centre that already has a global node this close. Authors: GLOBAL_GRAPH_OFFSHOOT_UNIQUE_RAD."""
    offshoot_max_radius: float = 80.0
    """Offshoots only toward centres this close to the robot. Authors: GLOBAL_GRAPH_OFFSHOOT_MAX_RAD."""
    offshoot_max_nodes: int = 6
    """Most nodes added by offshoots in one update. Authors: GLOBAL_GRAPH_OFFSHOOT_FRONTIER_NODES."""
    frontier_protect_radius: float = 120.0
    """Merger never removes a global node with a frontier this close. Authors: GLOBAL_NODES_TO_FRONTIER_AVOID_SPARSE_RAD."""
    robot_protect_radius: float = 30.0
    """Merger never removes a global node this close to a robot. Authors: GLOBAL_GRAPH_UNIQUE_RAD."""
    merge_every: int = 10
    """Sparsify the own global graph every this many updates. Authors: MERGE_GLOBAL_GRAPH_EVERY
    (the paper says every step; that is `merge_every=1`)."""
    merge_node_threshold: int = 340
    """...or whenever the global graph holds more nodes than this. Authors: GLOBAL_GRAPH_NODE_COORDS_THRESH."""
    prune_every: int = 30
    """N_p: prune every this many updates, 0 = never. Authors: PRUNE_GLOBAL_GRAPH_EVERY (their
    switch PRUNE_GLOBAL_GRAPH ships False; the paper prunes)."""

    def __post_init__(self) -> None:
        if self.node_spacing < 1 or self.k_neighbors < 2 or self.frontier_pool < 1:
            raise ValueError("node_spacing >= 1, k_neighbors >= 2 and frontier_pool >= 1 are required")
        if min(self.local_half, self.teammate_local_half, self.utility_range, self.max_global_edge) < 0:
            raise ValueError("radii must be >= 0")

    @classmethod
    def for_map(cls, shape: tuple[int, int], **overrides: Any) -> "GraphParams":
        """Paper preset scaled to a map: 50 lattice points across its width, as the authors do."""
        spacing = max(2, round((int(shape[1]) - 1) / 49))
        return replace(cls(node_spacing=spacing), **overrides)

    @classmethod
    def from_dict(cls, overrides: dict | None) -> "GraphParams":
        """From the `graph:` section of a config; unknown keys or bad types raise ConfigError."""
        from ir2swarm.config import from_dict

        return from_dict(cls, overrides or {}, "graph")
