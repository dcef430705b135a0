"""Observation builder: features on a hand-built corridor, map-surplus values, masks, ablation."""

from dataclasses import dataclass

import numpy as np
import pytest

from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN
from ir2swarm.graph import GraphParams, HierarchicalGraph
from ir2swarm.observation import FEATURES, ObservationParams, build_observation

S_MIN = 0.1
OBS = ObservationParams(coord_scale=1 / 200, surplus_min_delta=100, surplus_scale=0.01, surplus_min_value=S_MIN)
SURPLUS = FEATURES.index("map_surplus")
POSITION = FEATURES.index("position")
GUIDEPOST = FEATURES.index("guidepost")


@dataclass
class Mate:
    position: tuple | None
    explored_cells: int | None


def corridor(frontier_at: int | None = None):
    """A 5-cell-wide straight corridor, fully known; lattice nodes at x = 10, 30, ..., 190 (y = 10).
    k=5 keeps only the 4-neighbour stencil, so the graph is a chain along the corridor."""
    h, w = 21, 201
    grid = np.full((h, w), OCCUPIED, np.uint8)
    grid[8:13, 1:200] = FREE
    frontier = np.zeros((h, w), bool)
    if frontier_at is not None:  # open the corridor's end to the unknown
        grid[8:13, frontier_at + 1 :] = UNKNOWN
        frontier[8:13, frontier_at] = True
    p = GraphParams(node_spacing=20, k_neighbors=5, local_half=200, frontier_pool=1, utility_range=45,
                    prune_every=0, merge_every=0)
    g = HierarchicalGraph((h, w), p)
    return g, grid, frontier


def observe(teammates, own=1000, map_surplus=True, robot=(10, 10), visited=()):
    g, grid, frontier = corridor()
    g.update(grid, frontier, robot, {k: t.position for k, t in teammates.items()})
    return g, build_observation(g, robot, teammates, own, visited, OBS, map_surplus=map_surplus)


def test_corridor_is_a_chain():
    g, obs = observe({})
    assert obs.node_xy[:, 0].tolist() == list(range(10, 200, 20)) and (obs.node_xy[:, 1] == 10).all()
    n = len(obs.node_ids)
    expected = np.eye(n, dtype=bool) | np.eye(n, k=1, dtype=bool) | np.eye(n, k=-1, dtype=bool)
    assert np.array_equal(obs.adjacency, expected)


def test_map_surplus_rises_linearly_toward_the_teammate():
    # dM = 1000 - 500 = 500 cells -> dM' = 5; path 10 -> 190 has length d_k = 180
    g, obs = observe({1: Mate((190, 10), 500)})
    x = obs.node_xy[:, 0]
    d = x - 10.0
    expected = d * (5.0 - S_MIN) / 180.0 + S_MIN
    assert np.allclose(obs.features[:, SURPLUS], expected, atol=1e-6)
    assert obs.features[0, SURPLUS] == pytest.approx(S_MIN) and obs.features[-1, SURPLUS] == pytest.approx(5.0)


def test_map_surplus_takes_the_max_over_overlapping_paths():
    # teammate 1 at the far end (dM' = 5), teammate 2 half way (dM' = 8, d_k = 100)
    g, obs = observe({1: Mate((190, 10), 500), 2: Mate((110, 10), 200)})
    d = obs.node_xy[:, 0] - 10.0
    far = d * (5.0 - S_MIN) / 180.0 + S_MIN
    mid = np.where(d <= 100, d * (8.0 - S_MIN) / 100.0 + S_MIN, 0.0)
    assert np.allclose(obs.features[:, SURPLUS], np.maximum(far, mid), atol=1e-6)
    assert (mid[d <= 100] > far[d <= 100]).any() and (far[d > 100] > 0).all()


def test_map_surplus_is_zero_below_the_minimum_difference_or_without_a_position():
    _, obs = observe({1: Mate((190, 10), 950)})  # dM = 50 < dM_min = 100
    assert not obs.features[:, SURPLUS].any()
    _, obs = observe({1: Mate(None, 0)})  # position unknown: no path, no indicator
    assert not obs.features[:, SURPLUS].any()
    assert (obs.features[:, POSITION] == np.where(np.arange(len(obs.node_ids)) == obs.current_index, -1, 0)).all()
    _, obs = observe({1: Mate((190, 10), None)})  # explored count unknown
    assert not obs.features[:, SURPLUS].any()


def test_ablation_switch_zeroes_only_the_surplus_feature():
    mates = {1: Mate((190, 10), 500)}
    _, on = observe(mates)
    _, off = observe(mates, map_surplus=False)
    assert on.features[:, SURPLUS].any() and not off.features[:, SURPLUS].any()
    keep = [i for i in range(len(FEATURES)) if i != SURPLUS]
    assert np.array_equal(on.features[:, keep], off.features[:, keep])


def test_position_indicator_guidepost_and_coordinates():
    visited = [10 * 201 + 10, 10 * 201 + 50]  # node ids are y * W + x
    g, obs = observe({1: Mate((130, 10), 990), 2: Mate((70, 10), 990)}, robot=(30, 10), visited=visited)
    x = obs.node_xy[:, 0]
    assert obs.node_xy[obs.current_index].tolist() == [30, 10]
    pos = obs.features[:, POSITION]
    assert pos[x == 30] == -1 and pos[x == 130] == 1 and pos[x == 70] == 1
    assert np.count_nonzero(pos) == 3
    guide = obs.features[:, GUIDEPOST]
    assert guide[np.isin(x, [10, 50])].all() and guide.sum() == 2
    assert np.allclose(obs.features[:, 0], x / 200) and np.allclose(obs.features[:, 1], 10 / 200)


def test_teammates_off_the_lattice_get_their_own_nodes():
    # two teammates between lattice nodes (x = 130 is one): the nearest node would be shared
    g, obs = observe({1: Mate((127, 11), 990), 2: Mate((133, 9), 990)}, robot=(30, 10))
    xy = [tuple(v) for v in obs.node_xy.tolist()]
    assert (127, 11) in xy and (133, 9) in xy and (130, 10) in xy
    pos = obs.features[:, POSITION]
    assert pos[xy.index((127, 11))] == 1 and pos[xy.index((133, 9))] == 1 and pos[xy.index((130, 10))] == 0
    assert np.count_nonzero(pos == 1) == 2
    # the teammate nodes are joined to the graph, so the map surplus path reaches them
    for cell in ((127, 11), (133, 9)):
        assert obs.adjacency[xy.index(cell)].sum() > 1
    _, far = observe({1: Mate((127, 11), 500)}, robot=(30, 10))
    at = [tuple(v) for v in far.node_xy.tolist()].index((127, 11))
    assert far.features[at, SURPLUS] == pytest.approx(5.0)  # the path ends on the teammate's node


def test_a_teammate_on_an_unknown_cell_gets_no_node():
    g, grid, frontier = corridor()
    grid[2, 50] = UNKNOWN
    g.update(grid, frontier, (10, 10), {1: (50, 2)})
    assert g.node_id((50, 2)) not in g.combined.ids.tolist()


def test_guidepost_is_log2_of_the_visit_count_capped():
    ids = {x: 10 * 201 + x for x in (10, 30, 50, 70, 90)}
    counts = {ids[10]: 1, ids[30]: 3, ids[50]: 7, ids[70]: 500}
    _, obs = observe({}, visited=counts)
    guide = dict(zip(obs.node_xy[:, 0].tolist(), obs.features[:, GUIDEPOST].tolist()))
    assert guide[10] == 1 and guide[30] == pytest.approx(2) and guide[50] == pytest.approx(3)
    assert guide[70] == pytest.approx(OBS.guidepost_cap) and guide[90] == 0
    # a set or array of ids reads as one visit each (the paper's binary flag)
    for plain in ([ids[10], ids[30], ids[30]], np.array([ids[10], ids[30]]), {ids[10], ids[30]}):
        _, obs = observe({}, visited=plain)
        assert sorted(obs.features[:, GUIDEPOST].tolist())[-2:] == [1.0, 1.0] and obs.features[:, GUIDEPOST].sum() == 2


def test_teammate_on_the_own_node_stays_minus_one():
    _, obs = observe({1: Mate((10, 10), 990)})
    assert obs.features[obs.current_index, POSITION] == -1 and np.count_nonzero(obs.features[:, POSITION]) == 1


def test_action_set_is_current_node_then_neighbours_padded():
    g, obs = observe({}, robot=(70, 10))
    k = g.params.k_neighbors
    assert obs.neighbor_indices.shape == (k,) and obs.neighbor_mask.shape == (k,)
    valid = obs.neighbor_indices[obs.neighbor_mask]
    assert valid[0] == obs.current_index
    assert sorted(obs.node_xy[valid[1:], 0].tolist()) == [50, 90]
    assert (obs.neighbor_indices[~obs.neighbor_mask] == -1).all()
    assert obs.adjacency[obs.current_index, valid].all()


def test_utility_feature_counts_visible_frontier_cells():
    g, grid, frontier = corridor(frontier_at=150)
    g.update(grid, frontier, (10, 10))
    obs = build_observation(g, (10, 10), {}, 0, (), ObservationParams(utility_scale=1.0))
    util = dict(zip(obs.node_xy[:, 0].tolist(), obs.features[:, FEATURES.index("utility")].tolist()))
    # the corridor is unknown past x=150; its 5 frontier cells are within 45 cells of x = 110..150
    assert util == {10: 0, 30: 0, 50: 0, 70: 0, 90: 0, 110: 5, 130: 5, 150: 5}


def test_default_scales_follow_the_map():
    g, grid, frontier = corridor()
    g.update(grid, frontier, (10, 10))
    obs = build_observation(g, (10, 10), {}, 0, ())
    assert np.allclose(obs.features[:, 0], obs.node_xy[:, 0] / 201)
    assert obs.features.dtype == np.float32


def test_contradicted_teammates_rule():
    from ir2swarm.observation import contradicted_teammates

    free = np.zeros((40, 300), bool)
    free[5:16, 1:299] = True  # the robot's corridor
    free[25:36, 1:299] = True  # a parallel one behind a wall (rows 16..24)
    mates = {1: (50, 10),  # in range and in sight: seen empty
             2: (120, 10),  # in sight but 110 cells away, past the 80-cell range
             3: (60, 30),  # 54 cells away but behind the wall
             4: (50, 20),  # inside the wall: not a free cell of the belief
             5: (40, 10),  # in sight, but linked: its pose is exact
             6: None}
    seen, off = contradicted_teammates(free, (10, 10), mates, connected=[5], sensor_range=80)
    assert seen == {1} and off == {4}
    seen, off = contradicted_teammates(free, (10, 10), mates, connected=[5], sensor_range=None)
    assert seen == set() and off == {4}


def test_planner_forgets_a_pose_seen_empty_until_a_newer_record():
    from ir2swarm.belief import Belief
    from ir2swarm.planners import make_planner
    from ir2swarm.planners.base import RobotView
    from ir2swarm.sim import TeammateRecord

    b = Belief((30, 400))
    rows, cols = np.mgrid[10:17, 1:399]
    b.observe(rows.ravel(), cols.ravel(), np.zeros(rows.size, bool))
    p = make_planner("nearest", 0, 2, b.shape)
    p.graph_uses_believed = True
    old = TeammateRecord(np.array([60, 13]), 0, 100)
    mate_id = p.graph.node_id((60, 13))

    def decide(step, pos, rec, sensor_range=80.0, connected=()):
        p.decide(RobotView(0, 2, step, np.array(pos), b, {1: rec}, list(connected), 0.0, sensor_range))
        return p.believed[1].position

    assert decide(1, (10, 13), old, sensor_range=None) is not None  # range unknown: kept
    assert mate_id in p.graph.combined.ids.tolist()
    assert decide(2, (10, 13), old) is None  # 50 cells off in plain sight, and not linked
    assert mate_id not in p.graph.combined.ids.tolist() and p.believed[1].explored_cells == 100
    assert decide(3, (250, 13), old) is None  # out of view now: still known to be wrong
    newer = TeammateRecord(np.array([60, 13]), 3, 120)
    assert decide(4, (250, 13), newer) is not None  # news after the sighting: believed again
    assert decide(5, (30, 13), newer, connected=[1]) is not None  # linked: exact, never dropped
    assert p.visits[p.graph.node_id((10, 13))] == 2 and p.visits[p.graph.node_id((250, 13))] == 2
    obs = p.observation(RobotView(0, 2, 5, np.array([30, 13]), b, {1: newer}, [1], 0.0, 80.0))
    guide = dict(zip(map(tuple, obs.node_xy.tolist()), obs.features[:, GUIDEPOST].tolist()))
    assert guide[(10, 13)] == pytest.approx(np.log2(3)) and guide[(30, 13)] == 1
    assert obs.features[[tuple(v) for v in obs.node_xy.tolist()].index((60, 13)), POSITION] == 1


@dataclass
class Heard:
    position: tuple | None
    explored_cells: int | None
    step: int
    intent: dict


GOAL_LOWER, GOAL_HIGHER, OWN_GOAL, CLAIM_LOWER = (FEATURES.index(f) for f in ("goal_lower", "goal_higher", "own_goal",
                                                                              "claim_lower"))


def test_teammates_goals_mark_nodes_within_the_claim_radius_split_by_id():
    g, grid, frontier = corridor()
    mates = {0: Heard((10, 10), 0, 95, {"heading": [190, 10], "goal": [10, 10]}),  # lower id than robot 1: marks x >= 130 (a baseline's goal is not read)
             2: Heard((30, 10), 0, 99, {"heading": [10, 10]}),  # higher id: marks x <= 70
             3: Heard((50, 10), 0, 50, {"heading": [110, 10]})}  # heard 50 steps ago: too old, ignored
    g.update(grid, frontier, (10, 10), {k: t.position for k, t in mates.items()})
    obs = build_observation(g, (10, 10), mates, 1000, (), OBS, robot_id=1, step=100)
    x = obs.node_xy[:, 0]
    assert obs.features[:, GOAL_LOWER].tolist() == (x >= 130).astype(float).tolist()
    assert obs.features[:, GOAL_HIGHER].tolist() == (x <= 70).astype(float).tolist()
    assert not obs.features[:, OWN_GOAL].any()
    # graded: 1 at the lower id's heading, falling to 0 at twice the claim radius (60), so the
    # slots of a robot inside the disc (all goal_lower 1) still differ; the higher id's is not read
    assert np.allclose(obs.features[:, CLAIM_LOWER], np.clip(1 - np.abs(x - 190) / 120, 0, None), atol=1e-6)
    inside = obs.features[:, GOAL_LOWER] == 1
    assert len(np.unique(obs.features[inside, CLAIM_LOWER])) == inside.sum() > 2
    # without the robot's id and the step no goal is read (a caller that has neither)
    bare = build_observation(g, (10, 10), mates, 1000, (), OBS)
    assert not bare.features[:, [GOAL_LOWER, GOAL_HIGHER, CLAIM_LOWER]].any()


def test_own_goal_marks_the_node_at_the_previous_decision_s_goal():
    g, grid, frontier = corridor()
    g.update(grid, frontier, (10, 10), {})
    obs = build_observation(g, (10, 10), {}, 1000, (), OBS, robot_id=0, step=5, own_goal=(148, 11))
    assert obs.node_xy[obs.features[:, OWN_GOAL] == 1].tolist() == [[150, 10]]  # the nearest node


def test_ir2_heading_is_the_best_utility_per_distance_node_the_move_brings_closer():
    from ir2swarm.planners.ir2 import heading

    g, grid, frontier = corridor(frontier_at=150)
    g.update(grid, frontier, (70, 10), {})
    obs = build_observation(g, (70, 10), {}, 1000, (), OBS)
    c = g.combined
    x = obs.node_xy[:, 0]
    cur = obs.current_index
    seeing = np.flatnonzero(c.utility > 0)
    assert len(seeing) and x[seeing].min() > 70
    ahead, behind = int(np.flatnonzero(x == 90)[0]), int(np.flatnonzero(x == 50)[0])
    best = seeing[np.argmax(np.sqrt(c.utility[seeing]) / (np.abs(x[seeing] - 70) + 10.0))]
    assert heading(c, obs, ahead) == (int(x[best]), 10)
    assert heading(c, obs, behind) is None  # moving away from every frontier heads nowhere
    assert heading(c, obs, cur) is None  # nor does staying
    visited = build_observation(g, (70, 10), {}, 1000, c.ids[seeing], OBS)  # every seeing node visited
    assert heading(c, visited, ahead) is None


def test_near_team_falls_off_past_the_radius_from_the_nearest_known_teammate():
    """`near_team` = exp(-max(0, d - near_radius) / near_length), d to the nearest teammate known
    where it is: linked, or heard at most near_max_age steps ago; 1 with none; 0 unless the
    caller passes `linked` (a model that does not read the team inputs)."""
    near = FEATURES.index("near_team")
    p = ObservationParams(coord_scale=1 / 200, near_radius=40.0, near_length=20.0, near_max_age=30)
    g, grid, frontier = corridor()
    mates = {1: Heard((10, 10), 500, 90, {}),  # linked: counts however old its record
             2: Heard((190, 10), 500, 80, {}),  # heard 20 steps ago: counts
             3: Heard((110, 10), 500, 50, {})}  # heard 50 steps ago, not linked: too old
    g.update(grid, frontier, (10, 10), {k: t.position for k, t in mates.items()})
    obs = build_observation(g, (10, 10), mates, 1000, (), p, robot_id=0, step=100, linked=[1])
    x = obs.node_xy[:, 0].astype(float)
    d = np.minimum(np.abs(x - 10), np.abs(x - 190))
    assert np.allclose(obs.features[:, near], np.exp(-np.maximum(0, d - 40) / 20), atol=1e-6)
    assert obs.features[:, near].min() < 0.2  # mid-corridor nodes: 80 cells from both (robot 3 is not counted)
    alone = build_observation(g, (10, 10), {3: mates[3]}, 1000, (), p, robot_id=0, step=100, linked=[])
    assert (alone.features[:, near] == 1).all()
    assert not build_observation(g, (10, 10), mates, 1000, (), p, robot_id=0, step=100).features[:, near].any()
