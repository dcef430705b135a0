"""Global graph merger (paper, "Global Graph Merger"): take in a teammate's global graph, then sparsify.

Incoming nodes are Euclidean down-sampled against what we hold; a dropped node is represented by
the held node it was too close to, so the incoming edges survive as edges between
representatives (if we can see along them). Sparsifying then lets each node absorb its
neighbours within r_m, but only if every node they connected stays reachable.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ir2swarm.graph.global_graph import GlobalGraph
from ir2swarm.graph.los import segments_clear


def merge_incoming(gg: GlobalGraph, nodes_xy: np.ndarray, edges: np.ndarray | None, free: np.ndarray,
                   radius: float, k: int, max_edge: float) -> list[int]:
    """Add another robot's global graph; returns the ids of the nodes it added."""
    nodes_xy = np.asarray(nodes_xy, dtype=np.int64).reshape(-1, 2)
    h, w = free.shape
    inside = (nodes_xy[:, 0] >= 0) & (nodes_xy[:, 0] < w) & (nodes_xy[:, 1] >= 0) & (nodes_xy[:, 1] < h)
    usable = inside.copy()
    usable[inside] = free[nodes_xy[inside, 1], nodes_xy[inside, 0]]  # only nodes we know are free
    own = nodes_xy[:, 1] * w + nodes_xy[:, 0]
    rep = np.full(len(nodes_xy), -1, dtype=np.int64)  # our node standing in for each incoming node
    cand = np.flatnonzero(usable)
    held_ids = gg.ids()
    if len(held_ids) and cand.size:  # represented by a node we hold within the radius
        d2 = ((nodes_xy[cand, None, :] - gg.xy(held_ids)[None, :, :]) ** 2).sum(-1)
        j = np.argmin(d2, axis=1)
        near = d2[np.arange(len(cand)), j] < max(radius**2, 1)
        rep[cand[near]] = held_ids[j[near]]
        cand = cand[~near]
    # greedy in arrival order: keep a node unless an already kept one is within the radius
    pts = nodes_xy[cand]
    close = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1) < max(radius**2, 1)
    alive = np.ones(len(cand), dtype=bool)
    kept = []
    for i in range(len(cand)):
        if alive[i]:
            kept.append(i)
            alive &= ~close[i]
    kept = np.array(kept, dtype=np.int64)
    added: list[int] = []
    for node in own[cand[kept]].tolist():
        if gg.add_node(node):
            added.append(node)
    if kept.size:
        d2 = ((pts[:, None, :] - pts[kept][None, :, :]) ** 2).sum(-1)
        rep[cand] = own[cand[kept]][np.argmin(d2, axis=1)]  # the kept themselves map to themselves
    if edges is not None and len(edges):
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        edges = edges[usable[edges].all(1)]
        first = rep[edges]  # each edge between the first representatives of its ends
        ok = _edges_ok(gg, first, free, max_edge) | (first[:, 0] == first[:, 1])
        # an edge lost to down-sampling keeps its dropped ends after all
        for i in np.unique(edges[~ok]):
            if rep[i] != own[i]:
                gg.add_node(int(own[i]))
                rep[i] = own[i]
                added.append(int(own[i]))
        # A restored end re-maps every edge at it, also those that were clear (or collapsed onto
        # one node) between the first representatives: check each moved edge as it will be added.
        # One that was clear before but is not now stays between its first representatives.
        last = rep[edges]
        moved = (last != first).any(1)
        clear = ok & ~moved
        clear[moved] = _edges_ok(gg, last[moved], free, max_edge)
        before = ok & moved & ~clear & (first[:, 0] != first[:, 1])
        for u, v in np.concatenate([last[clear], first[before]]).tolist():
            if u != v:
                gg.add_edge(u, v)
    gg.connect_knn(added, free, k, max_edge)
    return added


def _edges_ok(gg: GlobalGraph, e: np.ndarray, free: np.ndarray, max_edge: float) -> np.ndarray:
    """Which id pairs are distinct, at most max_edge long and in line of sight."""
    a, b = gg.xy(e[:, 0]), gg.xy(e[:, 1])
    ok = (e[:, 0] != e[:, 1]) & (((a - b) ** 2).sum(1) <= max_edge**2)
    ok[ok] = segments_clear(free, a[ok], b[ok])
    return ok


def sparsify(gg: GlobalGraph, free: np.ndarray, protected: set[int], radius: float, max_edge: float) -> int:
    """Remove global nodes within `radius` of a kept node while the graph stays connected."""
    ids = gg.ids()
    if len(ids) < 2:
        return 0
    xy = gg.xy(ids)
    close = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1) <= radius**2
    np.fill_diagonal(close, False)
    settled = np.isin(ids, np.fromiter(protected, np.int64, len(protected)))
    alive = np.ones(len(ids), dtype=bool)
    removed = 0
    # oldest node first; only nodes with a removable neighbour can absorb anything
    for ci in np.flatnonzero(~settled & (close & ~settled[None, :]).any(1)).tolist():
        if not alive[ci] or settled[ci]:
            continue
        near = np.flatnonzero(close[ci] & alive & ~settled)
        if near.size == 0:
            continue
        c = int(ids[ci])
        absorbed = set(ids[near].tolist())
        boundary = set(gg.adj[c]).union(*(gg.adj[r] for r in absorbed)) - absorbed - {c}
        fresh = np.array(sorted(boundary - gg.adj[c]), dtype=np.int64)
        bridges: set[int] = set()
        if fresh.size:
            a, b = np.repeat(xy[ci][None], len(fresh), 0), gg.xy(fresh)
            ok = ((a - b) ** 2).sum(1) <= max_edge**2
            ok[ok] = segments_clear(free, a[ok], b[ok])
            bridges = set(fresh[ok].tolist())
        if not _all_reachable(gg.adj, c, boundary, absorbed, bridges):
            continue
        for r in absorbed:
            gg.remove_node(r)
        for n in bridges:
            gg.add_edge(c, n)
        alive[near] = False
        settled[ci] = True
        removed += len(absorbed)
    return removed


def _all_reachable(adj: dict[int, set[int]], start: int, targets: set[int], removed: set[int],
                   bridges: set[int]) -> bool:
    """BFS from start in the graph without `removed` plus edges start-bridges: are all targets hit?"""
    left = set(targets) - bridges - adj[start]
    if not left:
        return True
    seen = {start}
    queue = deque([start])
    while queue:
        u = queue.popleft()
        for v in (adj[u] | bridges) if u == start else adj[u]:
            if v in seen or v in removed:
                continue
            seen.add(v)
            left.discard(v)
            if not left:
                return True
            queue.append(v)
    return False
