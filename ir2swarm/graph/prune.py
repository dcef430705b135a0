"""Global graph pruning (paper, "Global Graph Pruning"): keep only what connects robots and frontiers.

One multi-source Dijkstra on the combined graph from every robot the own robot can reach; the
union of the shortest paths robot -> frontier centre and robot -> robot becomes the new global
graph (its path edges included), so everything reachable before stays reachable, and the result
is one connected tree-like graph rooted at the own robot.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from ir2swarm.graph.combined import CombinedGraph, walk
from ir2swarm.graph.global_graph import GlobalGraph


def prune(gg: GlobalGraph, combined: CombinedGraph, robots: list[int]) -> bool:
    """Rebuild gg from shortest paths; robots = combined indices, own robot first. False = skipped."""
    if not robots or robots[0] < 0:
        return False
    dist, pred = dijkstra(combined.adjacency, directed=False, indices=robots, return_predecessors=True)
    dist, pred = np.atleast_2d(dist), np.atleast_2d(pred)
    reachable = np.isfinite(dist[0])
    roots = [r for r in range(len(robots)) if robots[r] >= 0 and reachable[robots[r]]]
    targets = [int(t) for t in combined.centres if reachable[t]] + [robots[r] for r in roots]
    if len(targets) <= 1:
        return False  # nothing to connect: keep the graph as it is
    keep: set[int] = set()
    path_edges: set[tuple[int, int]] = set()
    for r in roots:
        for t in targets:
            path = walk(pred[r], robots[r], t)
            keep.update(path)
            path_edges.update(zip(path[:-1], path[1:]))
    ids = combined.ids
    keep_ids = {int(ids[i]) for i in keep}
    for node in [n for n in gg.adj if n not in keep_ids]:
        gg.remove_node(node)
    for node in sorted(keep_ids):
        gg.add_node(node)
    for a, b in path_edges:
        gg.add_edge(int(ids[a]), int(ids[b]))
    return True
