"""Tests for ir2swarm.comms: link models, components/routes and the impaired channel."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components, shortest_path

from ir2swarm.comms import (
    SHADOW_MAX_DB,
    Channel,
    LinkImpairments,
    PathLossModel,
    ProximityModel,
    component_labels,
    components,
    make_model,
    routes,
    segment_obstacle_split,
    segment_obstacle_split_naive,
)

# ------------------------------------------------------------------------------------------------
# path loss by hand
# ------------------------------------------------------------------------------------------------


def paper(**kw):
    return PathLossModel(x_g=kw.pop("x_g", 0.0), k=kw.pop("k", 0.0), **kw)


def test_path_loss_short_open_segment_is_pl0():
    m = paper()
    assert m.path_loss(0.0, 20.0) == pytest.approx(31.0)
    assert m.p_t - m.path_loss(0.0, 20.0) == pytest.approx(-51.0)  # >= -70: a link


def test_path_loss_long_open_segment():
    m = paper(x_g=0.0)
    assert m.path_loss(0.0, 100.0) == pytest.approx(31.0 + 20.0 * math.log10(100.0 / 35.0))
    # X_g is added once d_free >= d0, and only then
    assert m.path_loss(0.0, 100.0, x_g=7.5) == pytest.approx(38.5 + 20.0 * math.log10(100.0 / 35.0))
    assert m.path_loss(0.0, 34.9, x_g=7.5) == pytest.approx(31.0)
    assert m.path_loss(0.0, 35.0, x_g=7.5) == pytest.approx(38.5)


def test_path_loss_through_five_cell_wall():
    m = paper(k=3.0)
    expected = 31.0 + 40.0 * math.log10(5.0) + 3.0
    assert m.path_loss(5.0, 15.0) == pytest.approx(expected)
    assert m.p_t - m.path_loss(5.0, 15.0) < m.threshold  # no link through 5 cells of wall


def test_path_loss_vectorised_matches_scalar():
    m = paper(x_g=2.0, k=4.0)
    d_obs = np.array([0.0, 0.5, 3.0, 10.0])
    d_free = np.array([10.0, 40.0, 200.0, 0.0])
    vec = m.path_loss(d_obs, d_free)
    assert isinstance(vec, np.ndarray) and vec.shape == (4,)
    for i in range(4):
        assert vec[i] == pytest.approx(m.path_loss(float(d_obs[i]), float(d_free[i])))


@settings(max_examples=200, deadline=None)
@given(
    d_obs=st.floats(0.0, 500.0),
    d_free=st.floats(0.0, 2000.0),
    x_g=st.floats(0.0, SHADOW_MAX_DB),
    k=st.floats(0.0, SHADOW_MAX_DB),
)
def test_obstacle_never_lowers_path_loss(d_obs, d_free, x_g, k):
    # a sub-cell obstacle length must not act as a gain (log10(d_obs) < 0 for d_obs < 1)
    m = PathLossModel(x_g=x_g, k=k)
    assert m.path_loss(d_obs, d_free) >= m.path_loss(0.0, d_free) - 1e-9


# ------------------------------------------------------------------------------------------------
# geometry: obstacle split and links on maps
# ------------------------------------------------------------------------------------------------


def wall_map(thickness: int = 5) -> np.ndarray:
    free = np.ones((60, 60), dtype=bool)
    free[:, 18 : 18 + thickness] = False  # a full-height wall, columns 18..22
    return free


def test_split_of_horizontal_segment_through_wall_is_exact():
    d_obs, d_free = segment_obstacle_split(wall_map(), np.array([[10, 30]]), np.array([[30, 30]]))
    assert d_obs[0] == pytest.approx(5.0)
    assert d_free[0] == pytest.approx(15.0)


def test_thick_wall_blocks_but_open_space_at_same_distance_does_not():
    m = paper(k=0.0)
    free = wall_map()
    through = np.array([[10, 30], [30, 30]])
    pr = m.received_power(free, through)
    assert pr[0, 1] == pytest.approx(-20.0 - (31.0 + 40.0 * math.log10(5.0)))
    assert not m.links(free, through)[0, 1]
    open_space = np.ones_like(free)
    assert m.received_power(open_space, through)[0, 1] == pytest.approx(-51.0)
    assert m.links(open_space, through)[0, 1]
    # same length, parallel to the wall on its open side: linked
    beside = np.array([[40, 10], [40, 30]])
    assert m.links(free, beside)[0, 1]


def test_open_space_range_limit_of_paper_preset():
    # with X_g = 0 the free-space limit is 35 * 10**(19/20) ~ 311.9 cells
    m = paper(x_g=0.0)
    free = np.ones((5, 400), dtype=bool)
    assert m.links(free, np.array([[0, 2], [311, 2]]))[0, 1]
    assert not m.links(free, np.array([[0, 2], [313, 2]]))[0, 1]


def test_links_symmetric_false_diagonal_and_power_diagonal():
    rng = np.random.default_rng(3)
    free = rng.random((80, 80)) > 0.2
    pos = rng.integers(0, 80, size=(6, 2))
    m = PathLossModel()
    m.resample(rng)
    adj = m.links(free, pos)
    assert adj.dtype == bool and adj.shape == (6, 6)
    assert np.array_equal(adj, adj.T)
    assert not adj.diagonal().any()
    pr = m.received_power(free, pos)
    assert np.allclose(pr, pr.T)
    assert np.all(pr.diagonal() == m.p_t)
    assert np.array_equal(adj, (pr >= m.threshold) & ~np.eye(6, dtype=bool))


def test_vectorised_links_equal_naive_on_random_maps():
    rng = np.random.default_rng(12345)
    for trial in range(40):
        h, w = rng.integers(5, 120, size=2)
        free = rng.random((h, w)) > rng.uniform(0.0, 0.6)
        n = int(rng.integers(0, 9))
        if trial % 3 == 0:  # float positions inside the map
            pos = np.stack([rng.uniform(-0.5, w - 0.51, n), rng.uniform(-0.5, h - 0.51, n)], axis=1)
        else:
            pos = np.stack([rng.integers(0, w, n), rng.integers(0, h, n)], axis=1)
            if n >= 2:
                pos[1] = pos[0]  # co-located robots
        # small d0 so that both branches of the model are exercised on small maps
        m = PathLossModel(d0=float(rng.uniform(1, 40)), threshold=float(rng.uniform(-90, -40)))
        m.resample(rng)
        assert np.array_equal(m.received_power(free, pos), m.naive_received_power(free, pos))
        assert np.array_equal(m.links(free, pos), m.naive_links(free, pos))


def test_split_equals_naive_on_diagonal_segments_hitting_cell_boundaries():
    rng = np.random.default_rng(7)
    free = rng.random((40, 40)) > 0.5
    a = rng.integers(0, 40, size=(300, 2))
    b = rng.integers(0, 40, size=(300, 2))
    vec = segment_obstacle_split(free, a, b)
    ref = segment_obstacle_split_naive(free, a, b)
    assert np.array_equal(vec[0], ref[0]) and np.array_equal(vec[1], ref[1])
    assert np.allclose(vec[0] + vec[1], np.hypot(*(b - a).T))


def test_positions_outside_map_rejected():
    m = paper()
    with pytest.raises(ValueError, match="outside"):
        m.links(np.ones((10, 10), bool), np.array([[0, 0], [10, 3]]))


def test_resample_draws_per_episode_and_keeps_fixed_values():
    m = PathLossModel()
    with pytest.raises(RuntimeError, match="resample"):
        m.links(np.ones((4, 4), bool), np.array([[0, 0], [1, 1]]))
    m.resample(np.random.default_rng(0))
    first = (m.x_g, m.k)
    assert all(0.0 <= v <= SHADOW_MAX_DB for v in first)
    m.resample(np.random.default_rng(0))
    assert (m.x_g, m.k) == first  # deterministic given the rng
    m.resample(np.random.default_rng(1))
    assert (m.x_g, m.k) != first
    fixed = PathLossModel(x_g=4.0)
    fixed.resample(np.random.default_rng(0))
    assert fixed.x_g == 4.0 and fixed.k == first[1]


def test_proximity_threshold_inclusive():
    free = np.ones((10, 10), bool)
    pos = np.array([[0, 0], [3, 4], [9, 9]])
    adj = ProximityModel(5.0).links(free, pos)
    assert adj[0, 1] and adj[1, 0]
    assert not adj[0, 2] and not adj.diagonal().any()
    assert not ProximityModel(4.999).links(free, pos)[0, 1]


def test_make_model_factory_and_errors():
    prox = make_model("proximity", range=30)
    assert isinstance(prox, ProximityModel) and prox.range_cells == 30.0
    assert make_model("proximity", range_cells=12).range_cells == 12.0
    sig = make_model("signal", p_t=-10, x_g=1.0, k=2.0)
    assert isinstance(sig, PathLossModel) and sig.p_t == -10.0 and sig.k == 2.0
    assert PathLossModel.from_config({"gamma": 3.0}).gamma == 3.0
    with pytest.raises(ValueError, match="'gama'"):
        make_model("signal", gama=2.0)
    with pytest.raises(ValueError, match="'threshold'"):
        make_model("proximity", range=3, threshold=-70)
    with pytest.raises(ValueError, match="range"):
        make_model("proximity")
    with pytest.raises(ValueError, match="'wifi'"):
        make_model("wifi")
    with pytest.raises(ValueError, match="d0"):
        make_model("signal", d0=0)


# ------------------------------------------------------------------------------------------------
# components and routes
# ------------------------------------------------------------------------------------------------


def chain_abc() -> np.ndarray:
    adj = np.zeros((4, 4), dtype=bool)
    adj[0, 1] = adj[1, 0] = True  # A-B
    adj[1, 2] = adj[2, 1] = True  # B-C ; A-C not linked ; D alone
    return adj


def test_components_join_through_middle_robot():
    adj = chain_abc()
    assert components(adj) == [[0, 1, 2], [3]]
    assert component_labels(adj).tolist() == [0, 0, 0, 1]


def test_one_way_links_still_join_a_component():
    adj = np.zeros((3, 3), dtype=bool)
    adj[2, 0] = True  # only 2 -> 0
    adj[1, 2] = True  # only 1 -> 2
    assert components(adj) == [[0, 1, 2]]
    table = routes(adj)  # routes respect direction
    assert table.route(1, 0) == [1, 2, 0]
    assert table.route(0, 1) is None


def test_component_labels_ordered_by_first_member():
    adj = np.zeros((5, 5), dtype=bool)
    adj[1, 4] = adj[4, 1] = True
    adj[0, 3] = adj[3, 0] = True
    assert components(adj) == [[0, 3], [1, 4], [2]]
    assert component_labels(adj).tolist() == [0, 1, 2, 0, 1]
    assert components(np.zeros((0, 0), bool)) == []


def test_relay_route_through_middle_robot():
    table = routes(chain_abc())
    assert table.route(0, 2) == [0, 1, 2]
    assert table.route(2, 0) == [2, 1, 0]
    assert table.next_hop[0, 2] == 1
    assert table.hops[0, 2] == 2
    assert table.route(0, 3) is None and table.next_hop[0, 3] == -1
    assert table.route(1, 1) == [1]


def test_components_and_routes_match_scipy_on_random_graphs():
    rng = np.random.default_rng(99)
    for _ in range(50):
        n = int(rng.integers(1, 12))
        adj = rng.random((n, n)) < rng.uniform(0.05, 0.5)
        adj = np.triu(adj, 1)
        adj = adj | adj.T
        n_comp, ref = connected_components(adj, directed=False)
        labels = component_labels(adj)
        assert len(components(adj)) == n_comp
        # same partition
        assert np.array_equal(labels[:, None] == labels[None, :], ref[:, None] == ref[None, :])
        dist = shortest_path(adj.astype(float), unweighted=True)
        table = routes(adj)
        for s in range(n):
            for d in range(n):
                path = table.route(s, d)
                if np.isinf(dist[s, d]):
                    assert path is None
                else:
                    assert len(path) - 1 == dist[s, d] == table.hops[s, d]
                    assert path[0] == s and path[-1] == d
                    assert all(adj[u, v] for u, v in zip(path, path[1:]))


# ------------------------------------------------------------------------------------------------
# impairments and channel
# ------------------------------------------------------------------------------------------------

UP2 = np.ones((2, 2), dtype=bool)
DOWN2 = np.zeros((2, 2), dtype=bool)


@pytest.mark.parametrize(
    "kw",
    [
        {"loss": 1.0},
        {"loss": -0.1},
        {"loss": "x"},
        {"latency_ticks": -1},
        {"latency_ticks": 1.5},
        {"latency_ticks": True},
        {"bandwidth_bytes_per_tick": 0},
        {"bandwidth_bytes_per_tick": -5},
    ],
)
def test_impairments_validation(kw):
    with pytest.raises(ValueError):
        LinkImpairments(**kw)


def test_impairments_from_config_names_bad_key():
    assert LinkImpairments.from_config({"loss": 0.2}).loss == 0.2
    with pytest.raises(ValueError, match="'latency'"):
        LinkImpairments.from_config({"latency": 3})


def test_lossy_channel_needs_rng():
    with pytest.raises(ValueError):
        Channel(LinkImpairments(loss=0.5), None)


def test_loss_rate_statistically_close_to_p_and_deterministic():
    p, n = 0.3, 20000

    def run(seed):
        ch = Channel(LinkImpairments(loss=p), np.random.default_rng(seed))
        kept = [ch.send(0, 1, b"x", tick=0) for _ in range(n)]
        return ch, kept

    ch, kept = run(5)
    rate = 1.0 - sum(kept) / n
    sigma = math.sqrt(p * (1 - p) / n)
    assert abs(rate - p) < 5 * sigma
    assert ch.stats.dropped_loss == n - sum(kept) and ch.pending() == sum(kept)
    assert len(ch.deliver(0, UP2)) == sum(kept)
    assert run(5)[1] == kept  # same seed, same losses
    assert run(6)[1] != kept


def test_lossless_channel_does_not_consume_rng():
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    ch = Channel(LinkImpairments(), rng)
    ch.send(0, 1, b"abc", 0)
    assert rng.bit_generator.state == before


def test_latency_exact():
    ch = Channel(LinkImpairments(latency_ticks=3), None)
    ch.send(0, 1, b"hello", tick=5)
    assert ch.deliver(5, UP2) == []
    assert ch.deliver(7, UP2) == []
    assert ch.deliver(8, UP2) == [(0, 1, b"hello")]
    assert ch.pending() == 0


def test_zero_latency_delivers_same_tick_only_on_the_right_link():
    ch = Channel(LinkImpairments(), None)
    ch.send(0, 1, b"a", 0)
    ch.send(1, 0, b"b", 0)
    one_way = np.array([[False, True], [False, False]])
    assert ch.deliver(0, one_way) == [(0, 1, b"a")]
    assert ch.pending(1, 0) == 1


@pytest.mark.parametrize("size,cap", [(2500, 1000), (1000, 1000), (1, 1000), (3001, 1000)])
def test_bandwidth_spreads_big_message_over_ceil_size_over_cap_ticks(size, cap):
    ch = Channel(LinkImpairments(bandwidth_bytes_per_tick=cap), None)
    payload = bytes(range(256)) * (size // 256) + bytes(size % 256)
    ch.send(0, 1, payload, tick=0)
    ticks = math.ceil(size / cap)
    for t in range(ticks - 1):
        assert ch.deliver(t, UP2) == []
    assert ch.deliver(ticks - 1, UP2) == [(0, 1, payload)]


def test_bandwidth_fifo_and_leftover_credit():
    ch = Channel(LinkImpairments(bandwidth_bytes_per_tick=1000), None)
    for i in range(3):
        ch.send(0, 1, bytes([i]) * 700, tick=0)
    assert [p[0] for _, _, p in ch.deliver(0, UP2)] == [0]  # 700 + 300 of the second
    assert [p[0] for _, _, p in ch.deliver(1, UP2)] == [1]  # 400 + 600 of the third
    assert [p[0] for _, _, p in ch.deliver(2, UP2)] == [2]  # last 100
    assert ch.stats.bytes_delivered == 2100
    # unused credit does not carry over to later ticks (no bursting after idling)
    ch.send(0, 1, b"z" * 1500, tick=3)
    assert ch.deliver(3, UP2) == []
    assert ch.deliver(4, UP2) == [(0, 1, b"z" * 1500)]


def test_message_on_down_link_expires_after_max_queue_ticks():
    ch = Channel(LinkImpairments(), None, max_queue_ticks=10)
    ch.send(0, 1, b"stale", tick=0)
    for t in range(10):
        assert ch.deliver(t, DOWN2) == []
        assert ch.pending() == 1
    assert ch.deliver(10, DOWN2) == []
    assert ch.pending() == 0 and ch.stats.dropped_expired == 1
    assert ch.deliver(11, UP2) == []


def test_message_survives_outage_shorter_than_max_queue_ticks():
    ch = Channel(LinkImpairments(), None, max_queue_ticks=10)
    ch.send(0, 1, b"late", tick=0)
    for t in range(9):
        ch.deliver(t, DOWN2)
    assert ch.deliver(9, UP2) == [(0, 1, b"late")]


def test_up_tick_resets_outage_count_of_partly_sent_message():
    ch = Channel(LinkImpairments(bandwidth_bytes_per_tick=1000), None, max_queue_ticks=10)
    ch.send(0, 1, b"q" * 3000, tick=0)
    for t in range(8):
        ch.deliver(t, DOWN2)
    assert ch.deliver(8, UP2) == []  # 1000 of 3000 bytes through
    for t in range(9, 13):
        ch.deliver(t, DOWN2)  # a new outage of 4 ticks, not 12
    assert ch.pending() == 1
    assert ch.deliver(13, UP2) == []
    assert ch.deliver(14, UP2) == [(0, 1, b"q" * 3000)]  # progress kept across the outage


def test_expiry_counts_only_once_deliverable():
    # in flight (latency) time does not count as waiting on a down link
    ch = Channel(LinkImpairments(latency_ticks=5), None, max_queue_ticks=2)
    ch.send(0, 1, b"m", tick=0)
    for t in range(6):
        ch.deliver(t, DOWN2)  # deliverable from tick 5: down at 5 only
    assert ch.pending() == 1
    assert ch.deliver(6, UP2) == [(0, 1, b"m")]


def test_deliver_once_per_tick():
    ch = Channel(LinkImpairments(), None)
    ch.deliver(3, UP2)
    with pytest.raises(ValueError):
        ch.deliver(3, UP2)


def test_send_validation():
    ch = Channel(LinkImpairments(), None)
    with pytest.raises(ValueError):
        ch.send(1, 1, b"x", 0)
    with pytest.raises(TypeError):
        ch.send(0, 1, "text", 0)  # type: ignore[arg-type]
