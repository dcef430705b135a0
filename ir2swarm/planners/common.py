"""What every graph-based planner shares: keeping the robot's hierarchical graph current, swapping
global graphs with connected teammates, and moving one graph edge per decision (the IR2 action
space: the next waypoint is a neighbour of the current node).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ir2swarm.belief import FREE
from ir2swarm.geometry import geodesic_from, grid_edges
from ir2swarm.graph import CombinedGraph, GraphParams, HierarchicalGraph, segments_clear
from ir2swarm.graph.combined import walk as path_nodes  # node indices source -> goal ([] if unreachable)
from ir2swarm.observation import contradicted_teammates
from ir2swarm.planners.base import Planner, RobotView, check_params

HOP_SLACK = 1.25  # a leg up to this many hops long is driven in one move (no stub hops)

# Knobs every graph planner accepts (merged into each planner's DEFAULTS).
MOTION_DEFAULTS = {
    # Longest move per decision, in graph node spacings (0 = a whole graph edge). The simulator
    # senses where a move ends, so shorter hops along the same route see more and re-decide sooner,
    # for more steps (the paper's robots move ~12 cells per step on 500-cell maps). Measured on 24
    # hybrid maps (spacing 10 cells) with `nearest`, D by hop length in cells: whole edges -> 1431,
    # 10 -> 1160 (4% over the step budget), 15 -> 1273, 20 -> 1417.
    "max_hop_spacings": 1.5,
    # Split a leg only where frontier lies within this many cells of the split point (0: always).
    # In corridor mazes long commutes through known space would otherwise spend the step budget:
    # nearest on 12 corridor maps, S / D: always 50% / 3190, 140 -> 83% / 3177, 70 -> 100% / 3364,
    # whole edges 100% / 3757; on hybrid maps always splitting is best (70 -> D 1352, 140 -> 1211,
    # always 1128), so configs/paper-corridor.yaml sets 70.
    "split_radius": 0.0,
}


class GraphPlanner(Planner):
    # Whether the graph's teammate nodes and local boxes follow `believed` (poses the robot's own
    # sensing contradicts dropped) or every record as heard; the observation reads `believed`
    # either way. Off for the baselines, as they were tuned (see README for the measurement).
    graph_uses_believed = False

    def __init__(self, robot_id, n_robots, map_shape, params=None, rng=None, graph=None):
        super().__init__(robot_id, n_robots, map_shape, params, rng, graph)
        self.graph = HierarchicalGraph(map_shape, GraphParams.for_map(map_shape, **self.graph_overrides))
        self._belief_version = 0
        self._sent: dict[int, int] = {}  # peer -> our global-graph version it has
        self.visits: Counter[int] = Counter()  # node id -> decisions made standing on it (the guidepost)
        # id -> teammate record as this robot believes it: position None where its own sensing
        # ruled the pose out (see believe()); pass this, not view.teammates, to build_observation
        self.believed: dict[int, Any] = {}
        self._dismissed: dict[int, int] = {}  # teammate -> step of the record seen contradicted
        self.route: list[tuple[int, int]] = []  # committed waypoints, current position first
        # (each planner checks all its knobs; these are checked here too, before first use)
        motion = check_params(self.name, {k: v for k, v in self.params.items() if k in MOTION_DEFAULTS}, MOTION_DEFAULTS)
        self.max_hop = motion["max_hop_spacings"] * self.graph.params.node_spacing  # cells (0: whole edges)
        self.split_radius = motion["split_radius"]
        self._frontier: np.ndarray | None = None
        # teammate -> our free cells at the last decision it was linked to us (the maps of a
        # component are merged, so: what it knew then); kept by `note_links`, read by `post_free`
        self.known_at_link: dict[int, np.ndarray] = {}
        # own map growth over decisions linked to nobody (then, and at the decision before), as
        # (cells, decisions): the pace a lost teammate explores at, for `post_free`'s "ahead"
        self.solo_growth = [0, 0]
        self._solo_last: tuple[int, bool] | None = None  # (free cells, linked) at the last note_links

    # -- graph upkeep ------------------------------------------------------------------------------
    def refresh(self, view: RobotView) -> CombinedGraph:
        """Fold the belief's changes since the last decision into the graph; return the combined graph."""
        b = view.belief
        changed = b.delta_since(self._belief_version).indices if self._belief_version else None
        self._belief_version = b.version
        self._frontier = b.frontier
        self.believed = self.believe(view)
        mates = self.believed if self.graph_uses_believed else view.teammates
        self.graph.update(b.grid, b.frontier, view.position, {k: r.position for k, r in mates.items()},
                          changed_cells=changed)
        self.visits[self.graph.node_id(view.position)] += 1
        return self.graph.combined

    def note_links(self, view: RobotView) -> None:
        """Remember the map each linked teammate holds now (ours: a component shares one map),
        and how fast our own map grows while we are linked to nobody (no merges then)."""
        if view.connected:
            free = view.belief.grid == FREE
            for k in view.connected:
                self.known_at_link[k] = free
        cells, linked = int(view.belief.free_cells), bool(view.connected)
        if self._solo_last is not None and not linked and not self._solo_last[1]:
            self.solo_growth[0] += max(0, cells - self._solo_last[0])
            self.solo_growth[1] += 1
        self._solo_last = (cells, linked)

    def solo_pace(self, view: RobotView) -> float:
        """Free cells a lone robot adds to its map per step: our own pace while linked to nobody,
        or (never alone yet) our map's mean growth, merges included."""
        cells, decisions = self.solo_growth
        if decisions:
            return cells / decisions
        return view.belief.free_cells / max(view.step, 1)

    @staticmethod
    def check_post_region(knob: str, region: str) -> str:
        """A search-post region knob's value ("map", "unseen" or "ahead", see `post_free`), or ConfigError."""
        if region not in ("map", "unseen", "ahead"):
            from ir2swarm.config import ConfigError

            raise ConfigError(f"planner.{knob}: expected map, unseen or ahead, got {region!r}")
        return region

    @staticmethod
    def check_post_cover(knob: str, radius: float) -> float:
        """A search-post coverage radius (0: region centres, see `search_post`), or ConfigError."""
        if not (np.isfinite(radius) and radius >= 0):
            from ir2swarm.config import ConfigError

            raise ConfigError(f"planner.{knob}: expected a radius >= 0 in cells, got {radius!r}")
        return radius

    def post_free(self, view: RobotView, k: int, region: str) -> np.ndarray:
        """The free cells to cut into search posts for lost teammate k: region "map", all of ours;
        "unseen", those it had not seen when last linked to us (`note_links`), which it must
        still explore, so it passes near each post sooner or later; all of ours when under 1 %
        of the map is left so (it may be done with them, or we never met it). "ahead": of the
        unseen cells, those it has most likely not seen by now either. Exploring, a lone robot
        sweeps outward from where it was, so it has seen the unseen cells nearest (geodesic) to
        where it was last heard of, as many as it adds at our own lone pace (`solo_pace`) over
        the age of that news; it comes to the rest later. At least the farthest 1 % of the map
        is kept."""
        free = view.belief.grid == FREE
        seen = self.known_at_link.get(k)
        if region == "map":
            return free
        unseen = free & ~seen if seen is not None else free
        if unseen.sum() < 0.01 * free.size:
            unseen = free
        if region == "unseen":
            return unseen
        rec = view.teammates[k]
        source = np.zeros_like(free)
        x, y = (int(round(float(c))) for c in rec.position[:2])
        source[min(max(y, 0), free.shape[0] - 1), min(max(x, 0), free.shape[1] - 1)] = True
        d = geodesic_from(free | source, source)[unseen]  # unreachable from there: inf, the farthest
        done = int(self.solo_pace(view) * max(0, view.step - rec.step))
        keep = max(len(d) - done, min(len(d), int(np.ceil(0.01 * free.size))))
        if keep >= len(d):
            return unseen
        cut = np.sort(d)[len(d) - keep]
        ahead = np.zeros_like(free)
        ahead[unseen] = d >= cut
        return ahead

    def believe(self, view: RobotView) -> dict[int, Any]:
        """view.teammates with the position set to None where `contradicted_teammates` rules it out.
        A pose seen empty stays dropped until a newer record of that teammate arrives."""
        positions = {k: rec.position for k, rec in view.teammates.items() if k not in view.connected}
        if not any(xy is not None for xy in positions.values()):
            return dict(view.teammates)
        seen, off = contradicted_teammates(view.belief.grid == FREE, view.position, positions, view.connected,
                                           view.sensor_range)
        for k in seen:
            self._dismissed[k] = view.teammates[k].step
        out = {}
        for k, rec in view.teammates.items():
            drop = rec.position is not None and (k in off or self._dismissed.get(k) == rec.step)
            out[k] = dataclasses.replace(rec, position=None) if drop else rec
        return out

    def observation(self, view: RobotView, params=None, map_surplus: bool = True, own_goal=None,
                    allocated: bool = True):
        """The IR2 observation of this decision (call after `refresh`): the believed teammates (with
        the goals they shared) and the visit counts, so training, eval and the runtime all feed the
        network the same inputs. own_goal: the goal this robot shared at its previous decision.
        allocated=False leaves the `allocated` input 0 (a model that does not read it)."""
        from ir2swarm.observation import build_observation

        return build_observation(self.graph, view.position, self.believed, view.belief.free_cells, self.visits,
                                 params, map_surplus, robot_id=self.robot_id, step=view.step, own_goal=own_goal,
                                 linked=view.connected if allocated else None)

    @property
    def visited(self) -> set[int]:
        """Node ids this robot stood on when deciding."""
        return set(self.visits)

    def share(self, peer: int) -> Any:
        since = self._sent.get(peer)
        if since == self.graph.version:
            return None
        xy, edges = self.graph.export_global(since)
        self._sent[peer] = self.graph.version
        return {"nodes": xy, "edges": edges} if len(xy) else None

    def forget(self, peer: int) -> None:
        self._sent.pop(peer, None)

    def receive(self, sender: int, payload: Any) -> None:
        if payload:
            self.graph.merge(np.asarray(payload["nodes"]), np.asarray(payload["edges"]))

    def utility_in_reach(self, g: CombinedGraph, position) -> bool:
        """Whether some node with utility is reachable on `g` from the robot's node. A merged map
        can give nodes that see frontier in a part of the graph not linked to ours: the robot must
        bridge to them (`bridge_to_frontier`) as when no node sees any."""
        seen = np.flatnonzero(g.utility > 0)
        if len(seen) == 0:
            return False
        dist, _ = g.dijkstra(g.nearest(position))
        return bool(np.isfinite(dist[seen]).any())

    def bridge_to_frontier(self, view: RobotView) -> bool:
        """When the belief holds frontiers but no graph node sees one (typically a teammate's merged
        map revealed them far outside our local box, or pruning dropped the way there), grow the
        global graph along a grid path to the nearest frontier cell. Returns whether it grew."""
        return self.bridge_to(view) is not None

    def bridge_to(self, view: RobotView, targets: np.ndarray | None = None) -> tuple[int, int] | None:
        """Grow the global graph along a grid path over known free cells to the nearest cell of the
        `targets` mask (default: the frontier). Returns the cell reached, None if the graph did not
        grow (no target reachable, or already there)."""
        path = grid_path_to_nearest(view.belief, view.position, targets)
        if path is None or len(path) < 2:
            return None
        waypoints = string_pull(self.graph.free, path, self.graph.params.max_global_edge)
        if len(waypoints) < 2:
            return None
        # A chain, not a `merge`: merging down-samples the waypoints onto held nodes, re-routing the
        # bridge through segments nobody checked.
        self.graph.add_path(waypoints)
        return int(path[-1][0]), int(path[-1][1])

    def visited_ids(self) -> np.ndarray:
        return np.fromiter(self.visits.keys(), dtype=np.int64, count=len(self.visits))

    # -- moving ------------------------------------------------------------------------------------
    def step_toward(self, g: CombinedGraph, pred: np.ndarray, source: int, goal: int, position) -> tuple[int, int] | None:
        """Next waypoint on the way to node `goal`, following the route planned when this goal was
        chosen. The graph is recomposed around the robot every step, and replanning the first edge
        each time can flip between two routes of equal length; a committed route cannot (its edges
        were clear in the belief, and known free cells stay free)."""
        goal_xy = self.waypoint(g, goal)
        here = (int(position[0]), int(position[1]))
        if not (self.route and self.route[-1] == goal_xy and self.route[0] == here):
            nodes = path_nodes(pred, source, goal)
            if not nodes:
                self.route = []
                return None
            self.route = [here] + [self.waypoint(g, i) for i in nodes[1:]]
        if len(self.route) < 2:
            return None
        self.route = self.route[1:]
        self._cap_hop(here)
        return self.route[0]

    def _cap_hop(self, here: tuple[int, int]) -> None:
        """Split the move to route[0] at max_hop cells when both pieces stay clear."""
        nxt = np.asarray(self.route[0], dtype=np.int64)
        start = np.asarray(here, dtype=np.int64)
        mid = hop_end(start, nxt, self.max_hop)
        if mid is None:
            return
        if self.split_radius > 0 and not self._frontier_near(mid, self.split_radius):
            return  # nothing new to see there: drive the whole leg
        a = np.stack([start, mid])
        b = np.stack([mid, nxt])
        if segments_clear(self.graph.free, a, b).all():
            self.route.insert(0, (int(mid[0]), int(mid[1])))

    def _frontier_near(self, xy, radius: float) -> bool:
        f = self._frontier
        if f is None:
            return True
        r = int(radius)
        x, y = int(xy[0]), int(xy[1])
        return bool(f[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1].any())

    def edge_steps(self, g: CombinedGraph, pred: np.ndarray) -> np.ndarray:
        """Decisions to cross the edge from each node to its predecessor `pred[i]` (1 where none),
        counting the splits `_cap_hop` makes (all of them: with a split_radius this is an upper
        bound, so timed plans err early)."""
        has = pred >= 0
        length = np.zeros(len(pred))
        length[has] = np.hypot(*(g.xy[has] - g.xy[pred[has]]).T)
        return hop_count(length, self.max_hop)

    @staticmethod
    def waypoint(g: CombinedGraph, index: int) -> tuple[int, int]:
        return int(g.xy[index, 0]), int(g.xy[index, 1])


def hop_end(start, target, max_hop: float) -> np.ndarray | None:
    """Where one hop from `start` toward `target` ends (cell, int64), or None when the leg is
    driven whole (no limit, or at most HOP_SLACK hops long)."""
    a = np.asarray(start, dtype=float)
    b = np.asarray(target, dtype=float)
    length = float(np.hypot(*(b - a)))
    if max_hop <= 0 or length <= HOP_SLACK * max_hop:
        return None
    return np.floor(a + (b - a) * (max_hop / length) + 0.5).astype(np.int64)


def hop_count(length: np.ndarray, max_hop: float) -> np.ndarray:
    """Decisions to drive straight segments of these lengths when a move may span max_hop cells
    (0: any length) and a leg up to HOP_SLACK hops is driven whole."""
    length = np.asarray(length, dtype=float)
    if max_hop <= 0:
        return np.ones(length.shape, dtype=np.int64)
    return 1 + np.maximum(0, np.ceil((length - HOP_SLACK * max_hop) / max_hop)).astype(np.int64)


def split_route(points: list, max_hop: float) -> list[list[int]]:
    """The route as the points a robot stands on after each decision: every leg longer than the
    hop limit cut the way `_cap_hop` cuts it (one point per decision, so a teammate can predict
    "point i at step planned + i")."""
    out = [list(map(int, points[0]))] if len(points) else []
    for b in points[1:]:
        while (mid := hop_end(out[-1], b, max_hop)) is not None:
            out.append([int(mid[0]), int(mid[1])])
        out.append([int(b[0]), int(b[1])])
    return out


def grid_path_to_nearest(belief, start, targets: np.ndarray | None = None) -> np.ndarray | None:
    """Shortest 8-connected path over known-free cells from `start` to the nearest target cell
    (default: the frontier). (L, 2) xy cells, or None when no target is reachable. Costs one
    Dijkstra over the free cells: meant for rare fallbacks, not every decision."""
    free = belief.grid == FREE
    w = free.shape[1]
    target_mask = belief.frontier if targets is None else targets
    if not target_mask.any():
        return None
    flat_free, ids, r, c, wv = grid_edges(free, corner_cutting=False)
    n = len(flat_free)
    graph = csr_matrix((np.concatenate([wv, wv]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n))
    sx, sy = int(start[0]), int(start[1])
    source = ids[sy * w + sx]
    if source < 0:
        return None
    dist, pred = dijkstra(graph, indices=int(source), return_predecessors=True)
    goal_cells = np.flatnonzero(target_mask.reshape(-1) & free.reshape(-1))
    goal_nodes = ids[goal_cells]
    reach = np.isfinite(dist[goal_nodes])
    if not reach.any():
        return None
    goal = int(goal_nodes[reach][np.argmin(dist[goal_nodes[reach]])])
    chain = [goal]
    while chain[-1] != source:
        chain.append(int(pred[chain[-1]]))
    cells = flat_free[np.array(chain[::-1])]
    y, x = np.divmod(cells, w)
    return np.stack([x, y], axis=1)


def string_pull(free: np.ndarray, path: np.ndarray, max_len: float) -> np.ndarray:
    """Few waypoints along `path` joined by straight segments through free cells (<= max_len)."""
    out = [0]
    i = 0
    while i < len(path) - 1:
        j = np.arange(i + 1, min(len(path), i + 1 + int(max_len)))
        j = j[np.hypot(*(path[j] - path[i]).T) <= max_len]
        clear = segments_clear(free, np.repeat(path[i : i + 1], len(j), axis=0), path[j])
        nxt = int(j[np.flatnonzero(clear)[-1]]) if clear.any() else i + 1
        out.append(nxt)
        i = nxt
    return path[out]


def search_posts(free: np.ndarray, parts: int, stride: int = 8, iterations: int = 10) -> np.ndarray:
    """[parts, 2] free cells (x, y), one per region of a k-means cut of the free space into
    `parts`, ordered by x then y: robots that hold the same map compute the same posts without
    talking. Free cells are sampled on a `stride` grid; the centres start farthest-first (from the
    sample farthest from the mean), and each post is the sample nearest its region's centre."""
    ys, xs = np.nonzero(free[::stride, ::stride])
    pts = np.stack([xs, ys], axis=1).astype(float) * stride
    if len(pts) == 0:
        raise ValueError("search_posts: the map has no free cell")
    parts = max(1, min(parts, len(pts)))
    centres = [pts[int(np.argmax(((pts - pts.mean(0)) ** 2).sum(1)))]]
    while len(centres) < parts:
        gap = ((pts[:, None] - np.asarray(centres)[None]) ** 2).sum(-1).min(1)
        centres.append(pts[int(np.argmax(gap))])
    c = np.asarray(centres)
    for _ in range(iterations):
        label = ((pts[:, None] - c[None]) ** 2).sum(-1).argmin(1)
        c = np.stack([pts[label == i].mean(0) if (label == i).any() else c[i] for i in range(parts)])
    posts = pts[((pts[None] - c[:, None]) ** 2).sum(-1).argmin(1)].astype(int)
    return posts[np.lexsort((posts[:, 1], posts[:, 0]))]


def coverage_posts(free: np.ndarray, parts: int, radius: float, targets: np.ndarray | None = None,
                   samples: int = 1500) -> np.ndarray:
    """[parts, 2] free cells (x, y) that together see the most of `targets` (default: all free
    space): greedy maximum coverage, where a post covers the target samples in line of sight
    through `free` within `radius` cells (the link model's reach: walls stop the signal), ordered
    by x then y like `search_posts`. A lone robot re-exploring the map is linked once it comes into
    view of any post, so posts at junctions that overlook several corridors catch it sooner than
    region centres inside rooms. Free cells are sampled on a square grid of about `samples`
    points; deterministic."""
    from ir2swarm.comms.models import segment_obstacle_split

    stride = max(4, int(np.ceil(np.sqrt(free.sum() / max(samples, 1)))))
    ys, xs = np.nonzero(free[stride // 2::stride, stride // 2::stride])
    pts = np.stack([xs, ys], axis=1) * stride + stride // 2
    if len(pts) == 0:
        raise ValueError("coverage_posts: the map has no free cell")
    parts = max(1, min(parts, len(pts)))
    d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1)
    i, j = np.nonzero(np.triu(d2 <= radius * radius, 1))
    d_obs, _ = segment_obstacle_split(free, pts[i].astype(float), pts[j].astype(float))
    seen = d_obs == 0
    cover = np.eye(len(pts), dtype=bool)
    cover[i[seen], j[seen]] = cover[j[seen], i[seen]] = True
    covered = np.zeros(len(pts), dtype=bool) if targets is None else ~targets[pts[:, 1], pts[:, 0]]
    chosen = []
    for _ in range(parts):
        gain = (cover & ~covered[None, :]).sum(1)
        best = int(np.argmax(gain))  # ties: the first sample (row-major), the same on every robot
        chosen.append(best)
        covered |= cover[best]
    posts = pts[chosen].astype(int)
    return posts[np.lexsort((posts[:, 1], posts[:, 0]))]


def search_post(free: np.ndarray, n_robots: int, robot_id: int, lost: int, cover: float = 0.0,
                region: np.ndarray | None = None) -> tuple[int, int]:
    """Where robot `robot_id` waits for teammate `lost`, whose news is stale: the post of its own
    part of `region` (default: all of `free`; `search_posts`, one part per robot but `lost`, by
    id), or with `cover` > 0 its own of the free cells that together see the most of `region`
    within that many cells (`coverage_posts`)."""
    others = [i for i in range(n_robots) if i != lost]
    if cover > 0:
        posts = coverage_posts(free, len(others), cover, region)
    else:
        posts = search_posts(free if region is None else region, len(others))
    x, y = posts[others.index(robot_id) % len(posts)]
    return int(x), int(y)
