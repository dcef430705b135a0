"""The sparse global graph: an ordered node set and undirected adjacency, with a change log.

Every mutation is logged with the version it will belong to, so `delta_since(v)` can report the
net change after v (a node added and removed again is no change) in plain lists (msgpack-able).
"""

from __future__ import annotations

import bisect

import numpy as np

from ir2swarm.graph.los import visible_knn

NODE, EDGE = 0, 1
ADD, REMOVE = 1, -1


def edge_key(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


class GlobalGraph:
    def __init__(self, width: int, max_log: int = 200_000):
        self.width = int(width)
        self.adj: dict[int, set[int]] = {}  # insertion ordered: oldest node first
        self.version = 0
        self._log_versions: list[int] = []
        self._log: list[tuple[int, int, object]] = []  # (kind, ADD/REMOVE, key)
        self._log_base = 0  # deltas since versions older than this need a full snapshot
        self._max_log = max_log
        self._ids_cache: tuple[int, np.ndarray] | None = None
        self._edges_cache: tuple[int, np.ndarray] | None = None
        self._mutations = 0
        self._node_mutations = 0

    # -- mutation ------------------------------------------------------------------------------
    def _record(self, kind: int, op: int, key) -> None:
        self._mutations += 1
        self._node_mutations += kind == NODE
        self._log_versions.append(self.version + 1)
        self._log.append((kind, op, key))

    def commit(self) -> int:
        """Close the current batch of changes as one new version (no-op if nothing changed)."""
        if self._log_versions and self._log_versions[-1] == self.version + 1:
            self.version += 1
            if len(self._log) > self._max_log:
                cut = len(self._log) // 2
                self._log_base = self._log_versions[cut - 1]
                cut = bisect.bisect_right(self._log_versions, self._log_base)
                del self._log[:cut], self._log_versions[:cut]
        return self.version

    def add_node(self, node: int) -> bool:
        if node in self.adj:
            return False
        self.adj[node] = set()
        self._record(NODE, ADD, node)
        return True

    def remove_node(self, node: int) -> None:
        for other in list(self.adj[node]):
            self.remove_edge(node, other)
        del self.adj[node]
        self._record(NODE, REMOVE, node)

    def add_edge(self, a: int, b: int) -> None:
        if a == b or b in self.adj[a]:
            return
        self.adj[a].add(b)
        self.adj[b].add(a)
        self._record(EDGE, ADD, edge_key(a, b))

    def remove_edge(self, a: int, b: int) -> None:
        if b in self.adj[a]:
            self.adj[a].discard(b)
            self.adj[b].discard(a)
            self._record(EDGE, REMOVE, edge_key(a, b))

    # -- views ---------------------------------------------------------------------------------
    def __contains__(self, node: int) -> bool:
        return node in self.adj

    def __len__(self) -> int:
        return len(self.adj)

    def ids(self) -> np.ndarray:
        """int64[G] node ids, oldest first (cached until the node set changes)."""
        if self._ids_cache is None or self._ids_cache[0] != self._node_mutations:
            self._ids_cache = (self._node_mutations, np.fromiter(self.adj.keys(), dtype=np.int64, count=len(self.adj)))
        return self._ids_cache[1]

    def edges(self) -> np.ndarray:
        """int64[E, 2] id pairs with a < b (cached until anything changes)."""
        if self._edges_cache is None or self._edges_cache[0] != self._mutations:
            flat = [x for a, nbrs in self.adj.items() for b in nbrs if a < b for x in (a, b)]
            self._edges_cache = (self._mutations, np.array(flat, dtype=np.int64).reshape(-1, 2))
        return self._edges_cache[1]

    def xy(self, ids: np.ndarray) -> np.ndarray:
        y, x = np.divmod(np.asarray(ids, dtype=np.int64), self.width)
        return np.stack([x, y], axis=1)

    def connect_knn(self, nodes, free: np.ndarray, k: int, max_len: float) -> None:
        """Join each of `nodes` to its k nearest global nodes within max_len that it can see."""
        nodes = np.asarray(list(nodes), dtype=np.int64)
        if nodes.size == 0 or len(self.adj) < 2:
            return
        ids = self.ids()
        rows, cols = visible_knn(free, self.xy(nodes), self.xy(ids), k, max_len)
        for a, b in zip(nodes[rows].tolist(), ids[cols].tolist()):
            self.add_edge(a, b)

    # -- deltas --------------------------------------------------------------------------------
    def delta_since(self, version: int) -> dict:
        """Net change after `version`: plain lists, ready for msgpack."""
        if version < 0 or version > self.version:
            raise ValueError(f"no global-graph version {version} (graph is at {self.version})")
        if version < self._log_base:
            return self.snapshot()
        first: dict = {}
        last: dict = {}
        for kind, op, key in self._log[bisect.bisect_right(self._log_versions, version):]:
            first.setdefault((kind, key), op)
            last[(kind, key)] = op
        out: dict = {"nodes_added": [], "nodes_removed": [], "edges_added": [], "edges_removed": []}
        for (kind, key), op in last.items():
            before, now = first[(kind, key)] == REMOVE, op == ADD
            if before == now:
                continue
            if kind == NODE:
                out["nodes_added" if now else "nodes_removed"].append(int(key))
            else:
                out["edges_added" if now else "edges_removed"].append([int(key[0]), int(key[1])])
        out["nodes_added"] = [[n, n % self.width, n // self.width] for n in out["nodes_added"]]
        out.update(version=self.version, base_version=int(version), full=False)
        return out

    def snapshot(self) -> dict:
        ids, edges = self.ids(), self.edges()
        return {"nodes_added": [[int(n), int(n % self.width), int(n // self.width)] for n in ids],
                "nodes_removed": [], "edges_added": edges.tolist(), "edges_removed": [],
                "version": self.version, "base_version": 0, "full": True}

    def apply_delta(self, delta: dict) -> int:
        """Mirror another graph's delta (no belief checks: the sender vouched for it)."""
        if delta.get("full"):
            for node in list(self.adj):
                self.remove_node(node)
        for a, b in delta["edges_removed"]:
            if a in self.adj and b in self.adj:
                self.remove_edge(int(a), int(b))
        for node in delta["nodes_removed"]:
            if node in self.adj:
                self.remove_node(int(node))
        for node, x, y in delta["nodes_added"]:
            if int(node) != int(y) * self.width + int(x):
                raise ValueError(f"delta node {node} does not match its position ({x}, {y})")
            self.add_node(int(node))
        for a, b in delta["edges_added"]:
            self.add_node(int(a))
            self.add_node(int(b))
            self.add_edge(int(a), int(b))
        return self.commit()
