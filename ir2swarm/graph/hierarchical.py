"""The hierarchical graph of one robot (paper, "Hierarchical Graph Formulation"), kept incrementally.

State that persists between updates: a copy of the belief (to see which cells changed), lattice
activity and LOS caches, pooled frontiers, per-node utilities with dirty flags, and the global
graph. An update touches only what the changed cells can affect; `rebuild` recomputes every cache
from scratch (same result, used as the reference in tests and in the bench).
"""

from __future__ import annotations

from typing import Iterable, Mapping

import cv2
import numpy as np

from ir2swarm.belief import FREE
from ir2swarm.graph.combined import CombinedGraph, walk
from ir2swarm.graph.global_graph import GlobalGraph
from ir2swarm.graph.lattice import Lattice
from ir2swarm.graph.local_graph import extra_edges, local_mask
from ir2swarm.graph.los import segments_clear
from ir2swarm.graph.merge import merge_incoming, sparsify
from ir2swarm.graph.params import GraphParams
from ir2swarm.graph.prune import prune
from ir2swarm.graph.utility import FrontierPool, UtilityCache

Box = tuple[int, int, int, int]


class HierarchicalGraph:
    def __init__(self, map_shape: tuple[int, int], params: GraphParams | None = None):
        self.params = p = params or GraphParams()
        self.shape = (int(map_shape[0]), int(map_shape[1]))
        self.width = self.shape[1]
        self.lattice = Lattice(self.shape, p.node_spacing, p.k_neighbors)
        self.pool = FrontierPool(self.shape, p.frontier_pool, p.utility_range)
        self._utility = UtilityCache(self.pool, self.lattice.xs, self.lattice.ys, self.width)
        self.globals = GlobalGraph(self.width)
        self.robot: tuple[int, int] | None = None
        self.teammates: dict[int, tuple[int, int]] = {}
        self.steps = 0
        self._last_visited: int | None = None
        self._reset_caches()

    def _reset_caches(self) -> None:
        self.lattice.reset()
        self.pool.reset()
        self._grid = np.zeros(self.shape, dtype=np.uint8)
        self._free = np.zeros(self.shape, dtype=bool)
        self._frontier = np.zeros(self.shape, dtype=bool)
        self._utility.reset()
        self._combined: CombinedGraph | None = None
        self._last_composed: CombinedGraph | None = None
        self._epoch = 0  # bumped whenever the belief changed; keys the caches below
        self._local_cache: tuple | None = None
        self._dense_cache: tuple | None = None
        self._frontier_dist: tuple | None = None  # (pool mask bytes, its distance transform)

    @property
    def version(self) -> int:
        return self.globals.version

    @property
    def free(self) -> np.ndarray:
        """bool [H, W]: the known-free cells this graph was last updated with (read-only use)."""
        return self._free

    def node_id(self, xy) -> int:
        return int(xy[1]) * self.width + int(xy[0])

    # -- updates -------------------------------------------------------------------------------
    def update(self, grid: np.ndarray, frontier: np.ndarray, robot_xy, teammates: Mapping[int, object] | None = None,
               changed: Box | Iterable[Box] | None = None, changed_cells: np.ndarray | None = None,
               incoming: Iterable[tuple[np.ndarray, np.ndarray | None]] = ()) -> None:
        """One decision step: fold in the belief, merge what linked teammates sent, add the robot's
        position, grow offshoots, and every merge_every / prune_every steps sparsify / prune.

        teammates: id -> believed (x, y), or None, or a record with `.position`. changed: a box
        (x0, y0, x1, y1), half-open, or a list of boxes, holding every cell that changed since the
        last update; changed_cells: their flat indices (e.g. Belief.delta_since(v).indices). With
        neither, the whole grid is compared. incoming: (nodes_xy, edges) global graphs of linked
        teammates (see `merge`), merged once the new belief is in.
        """
        p = self.params
        self.steps += 1
        self._absorb(grid, frontier, self._changed_cells(grid, changed, changed_cells))
        self.robot = (int(robot_xy[0]), int(robot_xy[1]))
        believed = {k: getattr(v, "position", v) for k, v in (teammates or {}).items()}
        self.teammates = {int(k): (int(v[0]), int(v[1])) for k, v in believed.items() if v is not None}
        self._combined = None  # the local boxes moved with the robots
        merged = False
        for nodes_xy, edges in incoming:
            merged |= bool(self._take_in(nodes_xy, edges))
        self._visit(self.robot)
        if self._grow_offshoots(self.combined):
            self._combined = None
        if merged or (p.merge_every and (self.steps % p.merge_every == 0 or len(self.globals) > p.merge_node_threshold)):
            self._sparsify()
        if p.prune_every and self.steps % p.prune_every == 0:
            self.prune()
        self.globals.commit()

    def rebuild(self, grid: np.ndarray, frontier: np.ndarray) -> CombinedGraph:
        """Forget every cache and recompute from the belief (global graph and positions kept)."""
        self._reset_caches()
        self._absorb(grid, frontier, None)
        # the caches start from an empty belief, so no cell counts as lost: check the kept global
        # graph against the new one here (a no-op when it is the belief of the last update)
        self._drop_blocked_globals()
        return self.combined

    def merge(self, nodes_xy: np.ndarray, edges: np.ndarray | None = None) -> list[int]:
        """Take in another robot's global graph (nodes (M, 2) xy, edges (E, 2) indices into
        nodes_xy), then sparsify. Returns the ids of the nodes added."""
        added = self._take_in(nodes_xy, edges)
        self._sparsify()
        self.globals.commit()
        return [n for n in added if n in self.globals]

    def add_path(self, points) -> bool:
        """Add a chain of known-free cells (x, y) to the global graph, e.g. a bridge toward a
        frontier no node sees. Consecutive points are joined where the segment between them is
        clear; returns whether every link was."""
        pts = np.asarray(points, dtype=np.int64).reshape(-1, 2)
        pts = pts[self._free[pts[:, 1], pts[:, 0]]]
        gg = self.globals
        ids = (pts[:, 1] * self.width + pts[:, 0]).tolist()
        for node in ids:
            gg.add_node(node)
        clear = segments_clear(self._free, pts[:-1], pts[1:]) if len(pts) > 1 else np.zeros(0, bool)
        for a, b, ok in zip(ids[:-1], ids[1:], clear.tolist()):
            if ok:
                gg.add_edge(a, b)
        gg.commit()
        self._combined = None
        return bool(clear.all()) and len(pts) == len(np.asarray(points).reshape(-1, 2))

    def _take_in(self, nodes_xy, edges) -> list[int]:
        p = self.params
        added = merge_incoming(self.globals, nodes_xy, edges, self._free, p.downsample_radius, p.k_neighbors,
                               p.max_global_edge)
        if added:
            self._combined = None
        return added

    def prune(self, robot_positions: Iterable | None = None) -> bool:
        """Keep the union of shortest paths from each robot to every frontier centre and robot.
        robot_positions: own robot first; defaults to the positions of the last update."""
        positions = list(robot_positions) if robot_positions is not None else \
            ([self.robot] if self.robot else []) + list(self.teammates.values())
        g = self.combined
        done = prune(self.globals, g, [g.nearest(xy) for xy in positions])
        if done:
            self._combined = None
            self.globals.commit()
        return done

    # -- belief ingestion -------------------------------------------------------------------------
    def _changed_cells(self, grid, boxes, cells) -> np.ndarray | None:
        if cells is not None:
            cells = np.asarray(cells, dtype=np.int64).ravel()
            return cells if cells.size < 2 or (np.diff(cells) > 0).all() else np.unique(cells)
        if boxes is None:
            return None
        boxes = [boxes] if len(boxes) == 4 and np.isscalar(boxes[0]) else list(boxes)
        h, w = self.shape
        found = []
        for x0, y0, x1, y1 in boxes:
            x0, y0, x1, y1 = max(0, int(x0)), max(0, int(y0)), min(w, int(x1)), min(h, int(y1))
            if x1 > x0 and y1 > y0:
                ys, xs = np.nonzero(grid[y0:y1, x0:x1] != self._grid[y0:y1, x0:x1])
                found.append((ys + y0).astype(np.int64) * w + xs + x0)
        return np.unique(np.concatenate(found)) if found else np.zeros(0, np.int64)

    def _absorb(self, grid: np.ndarray, frontier: np.ndarray, cells: np.ndarray | None) -> None:
        if grid.shape != self.shape or frontier.shape != self.shape:
            raise ValueError(f"belief of shape {grid.shape} for a graph of shape {self.shape}")
        old_flat, new_flat = self._grid.reshape(-1), grid.reshape(-1)
        if cells is None:
            cells = np.flatnonzero(new_flat != old_flat)
            fcells = np.flatnonzero(frontier.reshape(-1) != self._frontier.reshape(-1))
        else:
            cells = cells[new_flat[cells] != old_flat[cells]]
            if cells.size * 9 < new_flat.size // 4:
                near = self._around(cells)
                fcells = np.unique(near[frontier.reshape(-1)[near] != self._frontier.reshape(-1)[near]])
            else:  # a big merge: one pass over the grid is cheaper than visiting every neighbour
                fcells = np.flatnonzero(frontier.reshape(-1) != self._frontier.reshape(-1))
        old, new = old_flat[cells], new_flat[cells]
        gained, lost = cells[(new == FREE) & (old != FREE)], cells[(old == FREE) & (new != FREE)]
        old_flat[cells] = new
        self._free.reshape(-1)[cells] = new == FREE
        self._frontier.reshape(-1)[fcells] = frontier.reshape(-1)[fcells]
        lat = self.lattice
        lat.refresh_active(self._free, cells)
        lat.invalidate(gained, lost)
        self.pool.refresh(self._frontier, fcells)
        if cells.size or fcells.size:
            self._utility.mark_stale(np.concatenate([cells, fcells]))
            self._combined = None
            self._epoch += 1
        if lost.size:
            self._drop_blocked_globals()

    def _around(self, cells: np.ndarray) -> np.ndarray:
        """cells and their 8-neighbours, with repeats (a frontier cell can only change next to a
        changed cell)."""
        h, w = self.shape
        y, x = np.divmod(cells, w)
        ys = np.clip(y[:, None] + np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1]), 0, h - 1)
        xs = np.clip(x[:, None] + np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1]), 0, w - 1)
        return (ys * w + xs).ravel()

    def _drop_blocked_globals(self) -> None:
        """A merge marked cells occupied: drop global nodes and edges that are no longer free."""
        gg = self.globals
        ids = gg.ids()
        for node in ids[~self._free.reshape(-1)[ids]].tolist():
            gg.remove_node(node)
        edges = gg.edges()
        if len(edges):
            clear = segments_clear(self._free, gg.xy(edges[:, 0]), gg.xy(edges[:, 1]))
            for a, b in edges[~clear].tolist():
                gg.remove_edge(a, b)

    # -- global graph growth ----------------------------------------------------------------------
    def _visit(self, xy: tuple[int, int]) -> None:
        """The robot's position joins the global graph: it is known traversable."""
        x, y = xy
        if not self._free[y, x]:
            return
        gg, p = self.globals, self.params
        node = y * self.width + x
        if gg.add_node(node):
            self._combined = None
            last = self._last_visited
            if last is not None and last in gg:
                a, b = gg.xy([last]), gg.xy([node])
                if np.hypot(*(a - b)[0]) <= p.max_global_edge and segments_clear(self._free, a, b)[0]:
                    gg.add_edge(last, node)
            gg.connect_knn([node], self._free, p.k_neighbors, p.max_global_edge)
        self._last_visited = node

    def _grow_offshoots(self, g: CombinedGraph) -> bool:
        """Extend the global graph along shortest paths toward nearby frontier centres."""
        p, gg = self.params, self.globals
        me = g.index_of(self.node_id(self.robot)) if self.robot else -1
        if me < 0 or g.centres.size == 0:
            return False
        near_me = ((g.xy[g.centres] - g.xy[me]) ** 2).sum(1) <= p.offshoot_max_radius**2
        centres = g.centres[near_me & g.is_local[g.centres]]
        if centres.size == 0:
            return False
        dist, pred = g.dijkstra(me)
        budget, added = p.offshoot_max_nodes, []
        held = gg.xy(gg.ids())
        for c in centres.tolist():
            if (((held - g.xy[c]) ** 2).sum(1) < p.offshoot_unique_radius**2).any() or \
                    (added and (((gg.xy(added) - g.xy[c]) ** 2).sum(1) < p.offshoot_unique_radius**2).any()):
                continue
            path = walk(pred, me, c)
            for a, b in zip(path[:-1], path[1:]):
                if budget == 0:
                    break
                nb = int(g.ids[b])
                if gg.add_node(nb):
                    added.append(nb)
                    budget -= 1
                gg.add_edge(int(g.ids[a]), nb)
            if budget == 0:
                break
        gg.connect_knn(added, self._free, p.k_neighbors, p.max_global_edge)
        return bool(added)

    def _sparsify(self) -> int:
        p, gg = self.params, self.globals
        ids = gg.ids()
        if len(ids) < 2:
            return 0
        xy = gg.xy(ids)
        keep = np.zeros(len(ids), dtype=bool)
        for r in ([self.robot] if self.robot else []) + list(self.teammates.values()):
            keep |= ((xy - np.asarray(r)) ** 2).sum(1) <= p.robot_protect_radius**2
        # distance (in pool blocks) to the nearest block holding a frontier point
        no_frontier = (self.pool.rep < 0).astype(np.uint8)
        if not no_frontier.all():
            dist = self._frontier_distance(no_frontier)
            b = self.pool.pool
            keep |= dist[xy[:, 1] // b, xy[:, 0] // b] * b <= p.frontier_protect_radius + b
        removed = sparsify(gg, self._free, set(ids[keep].tolist()), p.merge_radius, p.max_global_edge)
        if removed:
            self._combined = None
        return removed

    def _frontier_distance(self, no_frontier: np.ndarray) -> np.ndarray:
        """Distance transform of the pool's frontier-free blocks, reused while they are unchanged
        (a tick's merges of several teammates' graphs all see the same belief)."""
        key = no_frontier.tobytes()
        cached = getattr(self, "_frontier_dist", None)  # (absent in a graph pickled before it existed)
        if cached is None or cached[0] != key:
            self._frontier_dist = (key, cv2.distanceTransform(no_frontier, cv2.DIST_L2, 5))
        return self._frontier_dist[1]

    # -- the combined graph ------------------------------------------------------------------------
    @property
    def combined(self) -> CombinedGraph:
        """Global ∪ local graph for the planners (recomposed lazily after any change)."""
        if self._combined is None:
            self._combined = self._compose()
        return self._combined

    def _local_mask(self) -> np.ndarray:
        """Lattice nodes in the box around each robot, in the free component that robot is in."""
        key = (self._epoch, self.robot, tuple(sorted(self.teammates.items())))
        if self._local_cache is None or self._local_cache[0] != key:
            p = self.params
            anchors = ([(self.robot, p.local_half)] if self.robot else []) + \
                [(t, p.teammate_local_half) for t in self.teammates.values()]
            self._local_cache = (key, local_mask(self.lattice, self._free, anchors))
        return self._local_cache[1]

    def _compose(self) -> CombinedGraph:
        lat, p, gg = self.lattice, self.params, self.globals
        local = self._local_mask()
        g_ids, g_edges = gg.ids(), gg.edges()
        gy, gx = np.divmod(g_ids, self.width)
        on = lat.on_lattice(gx, gy)
        on_global = np.zeros_like(local)
        on_global[lat.index(gx[on], gy[on])] = True
        in_graph = (lat.active & local) | on_global
        key = (self._local_cache[0], in_graph.tobytes())
        if self._dense_cache is None or self._dense_cache[0] != key:
            self._dense_cache = (key, lat.dense_edges(in_graph, local, self._free))
        dense = self._dense_cache[1]
        extra = np.union1d(g_ids[~on], self._teammate_nodes(lat.ids[in_graph], g_ids))
        ids = np.concatenate([lat.ids[in_graph], extra])
        utility = self._utility.values(self._free, in_graph, extra)
        edges = [dense, g_edges, extra_edges(self._free, extra, ids, p.k_neighbors - 1, lat.stencil_reach)]
        is_local = np.concatenate([local[in_graph], np.zeros(len(extra), bool)])
        # same nodes and utilities as last time (e.g. only global edges changed): same centres
        prev = self._last_composed
        same = prev is not None and np.array_equal(prev.ids, np.sort(ids)) and \
            np.array_equal(prev.utility, utility[np.argsort(ids, kind="stable")])
        g = CombinedGraph.build(self.shape, ids, utility, np.isin(ids, g_ids), is_local, np.concatenate(edges),
                                p.k_neighbors, p.centre_radius, p.min_centre_utility, prev.centres if same else None)
        self._last_composed = g
        return g

    def _teammate_nodes(self, lattice_ids: np.ndarray, global_ids: np.ndarray) -> np.ndarray:
        """Node ids for the believed teammate cells that are known free and not yet a node, so the
        position indicator marks the teammate's own cell (not the nearest node, which may be far
        off or shared by two teammates). Not global nodes: a belief about a teammate is no proof
        of a path, and it moves on; these join through the same visible-kNN edges as other
        off-lattice nodes."""
        if not self.teammates:
            return np.zeros(0, np.int64)
        xy = np.array(list(self.teammates.values()), dtype=np.int64).reshape(-1, 2)
        xy = xy[self._free[xy[:, 1], xy[:, 0]]]
        ids = np.unique(xy[:, 1] * self.width + xy[:, 0])
        return ids[~np.isin(ids, lattice_ids) & ~np.isin(ids, global_ids)]

    # -- queries for planners -----------------------------------------------------------------------
    def node_xy(self) -> np.ndarray:
        return self.combined.xy

    def node_ids(self) -> np.ndarray:
        return self.combined.ids

    def adjacency(self):
        """scipy.sparse.csr_matrix [N, N] of edge lengths (symmetric) of the combined graph."""
        return self.combined.adjacency

    def utilities(self) -> np.ndarray:
        return self.combined.utility

    def nearest_node(self, xy) -> int:
        return self.combined.nearest(xy)

    def neighbors(self, index: int) -> np.ndarray:
        return self.combined.neighbors(index)

    def frontier_centres(self) -> np.ndarray:
        g = self.combined
        return g.xy[g.centres]

    def shortest_path(self, a_xy, b_xy) -> tuple[list[tuple[int, int]], float]:
        """Shortest path between the nodes nearest a_xy and b_xy: ([(x, y), ...], length)."""
        g = self.combined
        a, b = g.nearest(a_xy), g.nearest(b_xy)
        if a < 0 or b < 0:
            return [], float("inf")
        path, length = g.path(a, b)
        return [(int(g.xy[i, 0]), int(g.xy[i, 1])) for i in path], length

    # -- sharing -------------------------------------------------------------------------------------
    def export_global(self, since: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The global graph (or what it gained after version `since`) as (xy (M, 2), edges (E, 2)
        indices into xy): the arguments of a teammate's `merge`."""
        if since is None:
            ids, edges = self.globals.ids(), self.globals.edges()
        else:
            d = self.globals.delta_since(since)
            ids = np.array([n for n, _, _ in d["nodes_added"]], dtype=np.int64)
            edges = np.array(d["edges_added"], dtype=np.int64).reshape(-1, 2)
            ends = np.unique(edges)
            ids = np.union1d(ids, ends[np.isin(ends, np.fromiter(self.globals.adj, np.int64))])
            edges = edges[np.isin(edges, ids).all(1)]
        ids = np.sort(ids)
        return self.globals.xy(ids), np.searchsorted(ids, edges).reshape(-1, 2)

    def delta_since(self, version: int) -> dict:
        """Net change of the global graph after `version` (plain lists; see GlobalGraph)."""
        return self.globals.delta_since(version)

    def apply_delta(self, delta: dict) -> int:
        self._combined = None
        return self.globals.apply_delta(delta)
