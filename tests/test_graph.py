"""Hierarchical graph: invariants on explored beliefs, incremental == rebuild, merge, prune, deltas."""

import copy

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components, dijkstra

from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN
from ir2swarm.config import CommsConfig, ConfigError, SimConfig
from ir2swarm.graph import GraphParams, HierarchicalGraph, segments_clear
from ir2swarm.graph.global_graph import GlobalGraph
from ir2swarm.graph.lattice import stencil_offsets
from ir2swarm.graph.merge import merge_incoming, sparsify
from ir2swarm.maps import generate
from ir2swarm.sim import Simulator

PARAMS = GraphParams(node_spacing=12, local_half=60, utility_range=50, frontier_pool=2, max_global_edge=100,
                     offshoot_max_radius=60, merge_every=5, prune_every=0)


# -- independent references ---------------------------------------------------------------------
def dense_clear(free: np.ndarray, a, b, per_cell: int = 64) -> bool:
    """Walk the segment in tiny steps and look at the cell under every sample point."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(np.ceil(np.abs(b - a).max() * per_cell)) + 2
    t = np.linspace(0.0, 1.0, n)[:, None]
    cells = np.floor(a + t * (b - a) + 0.5).astype(int)
    return bool(free[cells[:, 1], cells[:, 0]].all())


def global_components(g: HierarchicalGraph) -> int:
    ids = list(g.globals.adj)
    index = {n: i for i, n in enumerate(ids)}
    rows = [index[a] for a in ids for b in g.globals.adj[a]]
    cols = [index[b] for a in ids for b in g.globals.adj[a]]
    from scipy.sparse import csr_matrix

    m = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(ids), len(ids)))
    return connected_components(m, directed=False)[0] if ids else 0


def edge_set(c) -> set:
    coo = c.adjacency.tocoo()
    return {(int(c.ids[i]), int(c.ids[j])) for i, j in zip(coo.row, coo.col) if i < j}


# -- an explored belief: 3 robots driven by their own graphs on a generated map ----------------
def _drive(g: HierarchicalGraph, position, rng) -> np.ndarray:
    c = g.combined
    me = c.nearest(position)
    actions = c.neighbors(me)[1:]
    if actions.size and c.utility[actions].max() > 0:
        return c.xy[actions[np.argmax(c.utility[actions] + rng.random(len(actions)))]]
    if c.centres.size:
        dist, pred = c.dijkstra(me)
        best = c.centres[np.argmin(dist[c.centres])]
        if np.isfinite(dist[best]) and best != me:
            while pred[best] != me:
                best = pred[best]
            return c.xy[best]
    return c.xy[rng.choice(actions)] if actions.size else c.xy[me]


def explore(steps: int, seed: int = 3, n_robots: int = 3, params: GraphParams = PARAMS, on_step=None, size=300):
    gt = generate("hybrid", seed, width=size, height=size)
    sim = Simulator(SimConfig(n_robots=n_robots, max_steps=10_000), CommsConfig(model="proximity", range=60))
    info = sim.reset(gt, seed=seed)
    graphs = [HierarchicalGraph(gt.shape, params) for _ in range(n_robots)]
    seen = [0] * n_robots
    rng = np.random.default_rng(seed)
    for step in range(steps + 1):
        targets = []
        for r, g in zip(sim.robots, graphs):
            cells = r.belief.delta_since(seen[r.id]).indices
            seen[r.id] = r.belief.version
            g.update(r.belief.grid, r.belief.frontier, r.position,
                     {k: t.position for k, t in r.teammates.items()}, changed_cells=cells)
            for comp in info.components:
                if r.id in comp and len(comp) > 1 and step % 4 == 0:
                    for j in comp:
                        if j != r.id:
                            g.merge(*graphs[j].export_global())
            targets.append(_drive(g, r.position, rng))
        if on_step:
            on_step(step, sim, graphs)
        if step < steps:  # the last round only updates, so graphs and beliefs end in step
            info = sim.step(targets)
    return sim, graphs


@pytest.fixture(scope="module")
def explored():
    checks = []

    def check(step, sim, graphs):
        if step in (3, 8):
            checks.append((step, copy.deepcopy(graphs[0]), sim.robots[0].belief.grid.copy()))

    sim, graphs = explore(16, on_step=check, size=500)  # ends mid-exploration (~half known)
    return sim, graphs, checks


# -- line of sight --------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_los_is_sound_against_a_dense_sampler(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((24, 24)) > rng.uniform(0.02, 0.2)
    pts = rng.integers(0, 24, size=(200, 2))
    a, b = pts[:100], pts[100:]
    fast = segments_clear(free, a, b)
    assert (fast == segments_clear(free, b, a)).all()  # symmetric
    for i in np.flatnonzero(fast):
        assert dense_clear(free, a[i], b[i]), (a[i], b[i])
    # conservative only at corner grazes: on a free grid everything is clear
    assert segments_clear(np.ones_like(free), a, b).all()


def test_los_blocks_a_diagonal_through_a_corner_and_sees_along_a_wall():
    free = np.ones((5, 5), bool)
    free[1, 2] = False  # the segment (0,0)->(4,2) passes through cell (2,1)
    assert not segments_clear(free, [[0, 0]], [[4, 2]])[0]
    assert segments_clear(free, [[0, 0]], [[4, 0]])[0]  # row 0 is untouched
    assert dense_clear(free, [0, 0], [4, 0])


def test_stencil_is_symmetric_and_complete_shells():
    off = stencil_offsets(29)
    assert len(off) == 28 and np.hypot(*off.T).max() == 3
    assert {tuple(o) for o in off} == {tuple(-o) for o in off}


# -- graph invariants on explored beliefs ---------------------------------------------------------
def _assert_invariants(g: HierarchicalGraph, grid: np.ndarray, connected: bool = True):
    c = g.combined
    free = grid == FREE
    assert free[c.xy[:, 1], c.xy[:, 0]].all(), "a node off the known free space"
    ids = np.fromiter(g.globals.adj, np.int64)
    assert free.reshape(-1)[ids].all(), "a global node off the known free space"
    for a, b in edge_set(c):
        pa, pb = (a % g.width, a // g.width), (b % g.width, b // g.width)
        assert dense_clear(free, pa, pb), f"edge {pa}-{pb} crosses unknown or occupied cells"
    if connected:
        assert global_components(g) <= 1, "global graph split"


def test_graph_invariants_hold_while_exploring(explored):
    sim, graphs, checks = explored
    for _, g, grid in checks:
        _assert_invariants(g, grid)
    for r, g in zip(sim.robots, graphs):
        _assert_invariants(g, r.belief.grid)


def test_local_nodes_are_free_lattice_points_in_the_robot_box(explored):
    sim, graphs, _ = explored
    g = graphs[0]
    c = g.combined
    lat = g.lattice
    assert g.robot is not None
    local = c.xy[c.is_local]
    x, y = local.T
    assert lat.on_lattice(x, y).all()
    near_someone = np.zeros(len(local), bool)
    for (px, py), half in [(g.robot, PARAMS.local_half)] + [(t, PARAMS.teammate_local_half) for t in g.teammates.values()]:
        near_someone |= (np.abs(x - px) <= half) & (np.abs(y - py) <= half)
    assert near_someone.all()
    # every free lattice point within the box that the robot can see directly is local
    free = g.free
    rows, cols = lat.box(*g.robot, PARAMS.local_half)
    pts = np.array([(lat.xs[i], lat.ys[j]) for j in range(rows.start, rows.stop) for i in range(cols.start, cols.stop)])
    seen = pts[free[pts[:, 1], pts[:, 0]] & segments_clear(free, np.repeat([g.robot], len(pts), 0), pts)]
    assert set(map(tuple, seen)) <= set(map(tuple, local))
    # and nothing behind a wall: own-box nodes lie in the robot's 8-connected free component
    from scipy.ndimage import label

    x0, y0 = g.robot[0] - PARAMS.local_half, g.robot[1] - PARAMS.local_half
    sub = free[max(0, y0) : g.robot[1] + PARAMS.local_half + 1, max(0, x0) : g.robot[0] + PARAMS.local_half + 1]
    labels, _ = label(sub, structure=np.ones((3, 3)))
    ox, oy = max(0, x0), max(0, y0)
    mine = labels[g.robot[1] - oy, g.robot[0] - ox]
    in_box = (np.abs(x - g.robot[0]) <= PARAMS.local_half) & (np.abs(y - g.robot[1]) <= PARAMS.local_half)
    near_mates = np.zeros(len(local), bool)
    for px, py in g.teammates.values():
        near_mates |= (np.abs(x - px) <= PARAMS.teammate_local_half) & (np.abs(y - py) <= PARAMS.teammate_local_half)
    own = in_box & ~near_mates
    assert (labels[y[own] - oy, x[own] - ox] == mine).all()


def test_incremental_update_equals_a_rebuild(explored):
    sim, graphs, checks = explored
    for g, grid in [(checks[-1][1], checks[-1][2]), (graphs[1], sim.robots[1].belief.grid)]:
        before = g.combined
        twin = copy.deepcopy(g)
        assert np.array_equal(twin._grid, grid)  # the graph's copy of the belief is exact
        after = twin.rebuild(grid, twin._frontier.copy())
        assert np.array_equal(before.ids, after.ids)
        assert edge_set(before) == edge_set(after)
        assert np.array_equal(before.utility, after.utility)
        assert np.array_equal(before.centres, after.centres)
        # the lattice part is exactly the free lattice points
        lat = g.lattice
        assert np.array_equal(lat.active, (grid == FREE)[lat.ys[:, None], lat.xs[None, :]])


def test_utility_counts_visible_frontier_points(explored):
    sim, graphs, _ = explored
    g = graphs[2]
    c = g.combined
    free, pool = g.free, g.pool
    reps = pool.rep[pool.rep >= 0]
    fy, fx = np.divmod(reps, g.width)
    assert g._frontier.reshape(-1)[reps].all()
    rng = np.random.default_rng(0)
    for i in rng.choice(len(c), size=min(12, len(c)), replace=False):
        x0, y0 = c.xy[i]
        count = 0
        for x1, y1 in zip(fx, fy):
            if (x1 - x0) ** 2 + (y1 - y0) ** 2 > PARAMS.utility_range**2:
                continue
            n = max(abs(x1 - x0), abs(y1 - y0))
            ok = True
            for t in range(n + 1):  # one cell per major step, rounded half up (Bresenham-like)
                if abs(x1 - x0) >= abs(y1 - y0):
                    x, y = x0 + np.sign(x1 - x0) * t, int(np.floor(y0 + (t / n) * (y1 - y0) + 0.5 + 1e-9))
                else:
                    y, x = y0 + np.sign(y1 - y0) * t, int(np.floor(x0 + (t / n) * (x1 - x0) + 0.5 + 1e-9))
                ok &= bool(free[y, x])
            count += ok
        assert c.utility[i] == count


def test_frontier_centres_are_spread_nonzero_utility_nodes(explored):
    _, graphs, _ = explored
    c = graphs[0].combined
    assert c.centres.size > 0
    assert (c.utility[c.centres] >= PARAMS.min_centre_utility).all()
    pts = c.xy[c.centres].astype(float)
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    assert (d[~np.eye(len(pts), dtype=bool)] > PARAMS.centre_radius).all()
    # every candidate is within r_g of some centre
    cand = np.flatnonzero(c.utility >= PARAMS.min_centre_utility)
    dc = np.hypot(*(c.xy[cand][:, None] - pts[None]).transpose(2, 0, 1))
    assert (dc.min(1) <= PARAMS.centre_radius).all()


def test_queries_action_set_and_shortest_path(explored):
    sim, graphs, _ = explored
    g = graphs[0]
    c = g.combined
    me = g.nearest_node(sim.robots[0].position)
    acts = g.neighbors(me)
    assert acts[0] == me and 1 < len(acts) <= PARAMS.k_neighbors
    assert all(c.adjacency[me, j] > 0 for j in acts[1:])
    far = int(np.argmax(np.hypot(*(c.xy - c.xy[me]).T)))
    path, length = g.shortest_path(c.xy[me], c.xy[far])
    assert path[0] == tuple(c.xy[me]) and path[-1] == tuple(c.xy[far])
    steps = [np.hypot(path[i + 1][0] - path[i][0], path[i + 1][1] - path[i][1]) for i in range(len(path) - 1)]
    assert length == pytest.approx(sum(steps))
    ref = dijkstra(c.adjacency, directed=False, indices=me)[far]
    assert length == pytest.approx(ref)


# -- merge and prune ------------------------------------------------------------------------------
def _reachable_centres(g: HierarchicalGraph, position) -> set:
    c = g.combined
    dist = dijkstra(c.adjacency, directed=False, indices=c.nearest(position))
    return {int(c.ids[i]) for i in c.centres if np.isfinite(dist[i])}


def test_merge_keeps_graph_connected_and_centres_reachable(explored):
    sim, graphs, _ = explored
    g = copy.deepcopy(graphs[0])
    for other in graphs[1:]:
        xy, edges = other.export_global()
        g.merge(xy, edges)
        assert global_components(g) <= 1
        c = g.combined
        assert _reachable_centres(g, sim.robots[0].position) == set(c.ids[c.centres].tolist())
    _assert_invariants(g, sim.robots[0].belief.grid)


def test_merge_downsamples_incoming_nodes(explored):
    sim, graphs, checks = explored
    g = copy.deepcopy(checks[0][1])  # robot 0 early on, once it holds the final map
    r = sim.robots[0]
    g.update(r.belief.grid, r.belief.frontier, g.robot)
    held = g.globals.xy(np.fromiter(g.globals.adj, np.int64))
    xy, edges = graphs[2].export_global()
    pure = copy.deepcopy(g.globals)  # nodes only: pure down-sampling, and before sparsifying
    added = merge_incoming(pure, xy, None, g.free, PARAMS.downsample_radius, PARAMS.k_neighbors,
                           PARAMS.max_global_edge)
    assert 0 < len(added) < len(xy)
    pts = g.globals.xy(added)
    for i, p in enumerate(pts):
        assert (np.hypot(*(held - p).T) >= PARAMS.downsample_radius).all()
        others = np.delete(pts, i, axis=0)
        assert (np.hypot(*(others - p).T) >= PARAMS.downsample_radius).all()
    # with edges, an incoming edge survives between the representatives of its ends (or keeps
    # its dropped ends), so the merged graph stays in one piece
    g.merge(xy, edges)
    assert global_components(g) == 1
    assert g.merge(xy, edges) == []  # the same graph again brings nothing new


def test_sparsify_never_disconnects():
    rng = np.random.default_rng(1)
    free = np.ones((120, 120), bool)
    free[40:80, 58:62] = False  # a wall the graph must go around
    gg = GlobalGraph(120)
    pts = rng.integers(2, 118, size=(150, 2))
    pts = pts[free[pts[:, 1], pts[:, 0]]]
    for x, y in pts:
        gg.add_node(int(y * 120 + x))
    gg.connect_knn(list(gg.adj), free, 6, 40)
    comps = lambda: connected_components(_matrix(gg), directed=False)[0]
    before = comps()
    removed = sparsify(gg, free, set(), 15.0, 40.0)
    assert removed > 0 and comps() == before


def test_sparsify_keeps_a_node_whose_only_link_it_would_cut():
    # c=(10,10) would absorb r=(20,10); x=(20,40) hangs off r alone and c cannot see x
    free = np.ones((60, 60), bool)
    free[20:30, 5:18] = False
    gg = GlobalGraph(60)
    c, r, x = 10 * 60 + 10, 10 * 60 + 20, 40 * 60 + 20
    for n in (c, r, x):
        gg.add_node(n)
    gg.add_edge(c, r)
    gg.add_edge(r, x)
    assert not segments_clear(free, [[10, 10]], [[20, 40]])[0]
    twin = copy.deepcopy(gg)
    sparsify(gg, free, set(), 15.0, 100.0)
    assert r in gg and x in gg.adj[r]  # r may absorb c instead, never the other way round
    free[20:30, 5:18] = True  # with the wall gone, c (the older node) takes over r's link to x
    assert sparsify(twin, free, set(), 15.0, 100.0) == 1 and r not in twin and x in twin.adj[c]


def _matrix(gg):
    from scipy.sparse import csr_matrix

    ids = list(gg.adj)
    index = {n: i for i, n in enumerate(ids)}
    pairs = [(index[a], index[b]) for a in ids for b in gg.adj[a]]
    r, c = zip(*pairs) if pairs else ((), ())
    return csr_matrix((np.ones(len(r)), (r, c)), shape=(len(ids), len(ids)))


def test_prune_keeps_centres_and_robots_reachable(explored):
    sim, graphs, _ = explored
    g = copy.deepcopy(graphs[0])
    c = g.combined
    me = c.nearest(sim.robots[0].position)
    dist = dijkstra(c.adjacency, directed=False, indices=me)
    centres = {int(c.ids[i]) for i in c.centres if np.isfinite(dist[i])}
    mates = {int(c.ids[c.nearest(t)]) for t in g.teammates.values() if np.isfinite(dist[c.nearest(t)])}
    assert g.prune()
    assert global_components(g) == 1
    after = g.combined
    assert g.node_id(g.robot) in g.globals and mates <= set(g.globals.adj)
    idx = after.index_of(sorted(centres))
    assert (idx >= 0).all()
    dist = dijkstra(after.adjacency, directed=False, indices=after.nearest(sim.robots[0].position))
    assert np.isfinite(dist[idx]).all()
    _assert_invariants(g, sim.robots[0].belief.grid)


# -- deltas -----------------------------------------------------------------------------------------
def _global_state(g):
    return set(g.globals.adj), {(a, b) for a in g.globals.adj for b in g.globals.adj[a] if a < b}


def test_delta_round_trips_to_an_equal_global_graph():
    mirror = HierarchicalGraph((300, 300), PARAMS)  # explore() uses 300x300 maps by default
    marks = {}

    def follow(step, sim, graphs):
        g = graphs[0]
        v = marks.get("v", 0)
        delta = msgpack.unpackb(msgpack.packb(g.delta_since(v)))  # it must survive the wire
        mirror.apply_delta(delta)
        marks["v"] = g.version
        assert _global_state(mirror) == _global_state(g)

    sim, graphs = explore(20, seed=5, on_step=follow)
    fresh = HierarchicalGraph((300, 300), PARAMS)
    fresh.apply_delta(graphs[0].delta_since(0))
    assert _global_state(fresh) == _global_state(graphs[0])
    # a delta since the current version is empty
    empty = graphs[0].delta_since(graphs[0].version)
    assert not any(empty[k] for k in ("nodes_added", "nodes_removed", "edges_added", "edges_removed"))


def test_delta_nets_out_add_then_remove():
    gg = GlobalGraph(50)
    gg.add_node(10)
    gg.commit()
    v = gg.version
    gg.add_node(20)
    gg.add_edge(10, 20)
    gg.remove_node(20)
    gg.add_node(30)
    gg.remove_node(10)
    gg.commit()
    d = gg.delta_since(v)
    assert d["nodes_added"] == [[30, 30, 0]] and d["nodes_removed"] == [10]
    assert d["edges_added"] == [] and d["edges_removed"] == []


# -- belief edge cases ---------------------------------------------------------------------------
def test_cells_turning_occupied_remove_nodes_and_edges():
    h, w = 40, 80
    grid = np.full((h, w), OCCUPIED, np.uint8)
    grid[5:35, 5:75] = FREE
    grid[5:35, 60:75] = UNKNOWN
    frontier = np.zeros((h, w), bool)
    frontier[5:35, 59] = True
    p = GraphParams(node_spacing=10, local_half=40, max_global_edge=60, prune_every=0, merge_every=0)
    g = HierarchicalGraph((h, w), p)
    g.update(grid, frontier, (25, 25))
    g.update(grid, frontier, (45, 25))
    assert g.node_id((45, 25)) in g.globals
    merged = grid.copy()
    merged[20:30, 30:40] = OCCUPIED  # a teammate saw an obstacle where we thought it free
    early = copy.deepcopy(g)  # a rebuild on the new belief drops the blocked edge as well
    early.rebuild(merged, frontier)
    _assert_edges_clear(early, "rebuild on a belief that lost cells")
    g.update(merged, frontier, (25, 15), changed=(30, 20, 40, 30))
    # the only global edge crossed the new obstacle: dropping it may split the global graph,
    # but the dense graph still joins the two visited cells
    _assert_invariants(g, merged, connected=False)
    path, length = g.shortest_path((25, 25), (45, 25))
    assert path and np.isfinite(length)
    twin = copy.deepcopy(g)
    assert edge_set(twin.rebuild(merged, frontier)) == edge_set(g.combined)


def test_changed_box_and_full_diff_agree():
    sim, graphs = explore(3, seed=7, n_robots=1)
    r = sim.robots[0]
    a = copy.deepcopy(graphs[0])
    b = copy.deepcopy(graphs[0])
    old = a._grid.copy()
    diff = np.argwhere(r.belief.grid != old)
    box = (diff[:, 1].min(), diff[:, 0].min(), diff[:, 1].max() + 1, diff[:, 0].max() + 1) if len(diff) else (0, 0, 0, 0)
    a.update(r.belief.grid, r.belief.frontier, r.position, changed=box)
    b.update(r.belief.grid, r.belief.frontier, r.position)
    assert edge_set(a.combined) == edge_set(b.combined)
    assert np.array_equal(a.combined.utility, b.combined.utility)


# -- parameters -------------------------------------------------------------------------------------
def test_params_presets_and_validation():
    assert GraphParams.for_map((1000, 1000)).node_spacing == 20
    assert GraphParams.for_map((480, 640)).node_spacing == 13
    assert GraphParams.from_dict({"k_neighbors": 9}).k_neighbors == 9
    with pytest.raises(ConfigError):
        GraphParams.from_dict({"node_spaceing": 3})
    with pytest.raises(ConfigError):
        GraphParams.from_dict({"k_neighbors": "many"})


def test_add_path_and_incoming_merge(explored):
    sim, graphs, _ = explored
    g = copy.deepcopy(graphs[0])
    c = g.combined
    far = c.xy[np.argsort(np.hypot(*(c.xy - c.xy[0]).T))[-3:]]
    assert g.add_path([tuple(c.xy[0]), tuple(far[-1])]) == bool(segments_clear(g.free, c.xy[:1], far[-1:])[0])
    # update(incoming=...) merges like merge() does, after the new belief is in
    a, b = copy.deepcopy(graphs[0]), copy.deepcopy(graphs[0])
    r = sim.robots[0]
    sent = graphs[1].export_global()
    a.update(r.belief.grid, r.belief.frontier, r.position, r.teammates, incoming=[sent])
    b.merge(*sent)
    b.update(r.belief.grid, r.belief.frontier, r.position, {k: t.position for k, t in r.teammates.items()})
    assert _global_state(a) == _global_state(b)
    assert global_components(a) == 1
    assert a.teammates == b.teammates  # records with .position and bare positions are the same


# -- every edge in line of sight, whatever the sequence of operations ------------------------------
def _assert_edges_clear(g: HierarchicalGraph, what: str) -> None:
    """Every global and combined edge passes the conservative check against g's own known-free
    cells: a robot following any of them never enters a cell it does not know to be free."""
    gg, free = g.globals, g.free
    e = gg.edges()
    if len(e):
        ok = segments_clear(free, gg.xy(e[:, 0]), gg.xy(e[:, 1]))
        assert ok.all(), f"{what}: global edges {gg.xy(e[~ok][:3].ravel()).tolist()} not clear"
    c = g.combined
    coo = c.adjacency.tocoo()
    up = coo.row < coo.col
    ok = segments_clear(free, c.xy[coo.row[up]], c.xy[coo.col[up]])
    assert ok.all(), f"{what}: combined edges {c.xy[coo.row[up][~ok][:3]].tolist()} -> " \
                     f"{c.xy[coo.col[up][~ok][:3]].tolist()} not clear"


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_every_edge_stays_clear_through_merges_sparsify_and_prune(seed):
    # Beliefs are shared only between robots that meet (short range), so the graphs that get
    # merged were built on beliefs other than the receiver's. Each round every robot updates, then
    # a random mix of full and delta merges from any teammate, sparsify and prune follows.
    n, size = 4, 300
    gt = generate("hybrid", 100 + seed, width=size, height=size)
    sim = Simulator(SimConfig(n_robots=n, max_steps=10_000), CommsConfig(model="proximity", range=25))
    sim.reset(gt, seed=seed)
    params = GraphParams(node_spacing=12, local_half=60, utility_range=50, frontier_pool=2, max_global_edge=100,
                         offshoot_max_radius=60, merge_every=3, prune_every=7)
    graphs = [HierarchicalGraph(gt.shape, params) for _ in range(n)]
    seen, sent = [0] * n, [[None] * n for _ in range(n)]
    rng = np.random.default_rng(seed)
    for step in range(40):
        targets = []
        for r, g in zip(sim.robots, graphs):
            cells = r.belief.delta_since(seen[r.id]).indices if seen[r.id] else None
            seen[r.id] = r.belief.version
            g.update(r.belief.grid, r.belief.frontier, r.position,
                     {k: t.position for k, t in r.teammates.items()}, changed_cells=cells)
            _assert_edges_clear(g, f"step {step} robot {r.id} update")
            for j in rng.permutation(n).tolist():
                if j == r.id or rng.random() < 0.4:
                    continue
                since = sent[r.id][j] if rng.random() < 0.7 else None
                g.merge(*graphs[j].export_global(since))
                sent[r.id][j] = graphs[j].version
                _assert_edges_clear(g, f"step {step} robot {r.id} merge of {j}")
            if rng.random() < 0.3:
                g._sparsify()
                _assert_edges_clear(g, f"step {step} robot {r.id} sparsify")
            if rng.random() < 0.2:
                g.prune()
                _assert_edges_clear(g, f"step {step} robot {r.id} prune")
            targets.append(_drive(g, r.position, rng))
        sim.step(targets)
