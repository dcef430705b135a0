"""`pursuit`: a whole tiny episode, prediction along a shared plan, the pursue/explore trade-off,
the allocation among connected robots, and the endgame ambush."""

import numpy as np
import pytest

from ir2swarm.config import CommsConfig, Config, ConfigError, SimConfig
from ir2swarm.eval.episode import exchange, run_episode, views
from ir2swarm.maps import GroundTruth, generate
from ir2swarm.planners import make_planner
from ir2swarm.planners.base import RobotView
from ir2swarm.planners.pursuit import (AMBUSH, DEFAULTS, EXPLORE, PURSUE, SEARCH, PursuitPlanner, along,
                                       extended_chain, frontier_clusters, greedy_assign, nearest_chain,
                                       plan_progress, predict_position)
from ir2swarm.sim import Simulator, TeammateRecord

# the paper preset scaled to 200 px maps is a lattice every 4 cells: slow, and no more telling
GRAPH = {"node_spacing": 8, "local_half": 40, "utility_range": 35.0}  # utility range within the sensor range


def tiny_config(n_robots=3, max_steps=150, comms=None, **planner) -> Config:
    return Config(sim=SimConfig(n_robots=n_robots, max_steps=max_steps, sensor_range=40),
                  comms=comms or CommsConfig(model="proximity", range=60.0), planner=planner, graph=dict(GRAPH))


def record(position, step, explored, **intent) -> TeammateRecord:
    return TeammateRecord(np.asarray(position, dtype=np.int32), step, explored, intent or None)


# -- whole episodes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("comms", [CommsConfig(model="proximity", range=60.0), CommsConfig(model="signal")])
def test_finishes_a_tiny_map(comms):
    gt = generate("hybrid", 3, width=200, height=200)
    r = run_episode(gt, "pursuit", tiny_config(comms=comms), seed=1)
    assert r["success"] and r["steps"] < 150
    assert min(r["explored"]) >= 99.0
    assert r["collisions"] == 0


def test_knobs_are_checked():
    gt = generate("hybrid", 3, width=200, height=200)
    with pytest.raises(ConfigError, match="planner.value_giv"):
        make_planner("pursuit", 0, 2, gt.shape, {"value_giv": 1.0})
    with pytest.raises(ConfigError, match="planner.search_steps"):
        make_planner("pursuit", 0, 2, gt.shape, {"search_steps": "8"})
    p = make_planner("pursuit", 0, 2, gt.shape, {"value_give": 1})  # int for a float knob is fine
    assert isinstance(p, PursuitPlanner) and p.knobs["value_give"] == 1.0
    assert set(p.knobs) == set(DEFAULTS)


# -- prediction -------------------------------------------------------------------------------------
def test_prediction_follows_the_shared_route_then_the_tour_and_stops_at_its_end():
    route = [[0, 0], [10, 0], [20, 0], [20, 10]]
    rec = record((0, 0), 6, 100, route=route, planned=5, speed=10.0, tour=[[20, 50]])
    # one waypoint per step since the step it was planned (routes are followed edge by edge)
    assert predict_position(rec, 5, 99.0).tolist() == [0, 0]
    assert predict_position(rec, 7, 99.0).tolist() == [20, 0]
    assert predict_position(rec, 8, 99.0).tolist() == [20, 10]
    # then along the tour at its own shared speed (not ours: 99), clamped at the end
    assert predict_position(rec, 10, 99.0).tolist() == [20, 30]
    assert predict_position(rec, 40, 99.0).tolist() == [20, 50]
    poly, goal_index, at, overdue = plan_progress(rec, 10, 99.0)
    assert goal_index == 3 and at == pytest.approx(50.0) and overdue == pytest.approx(-2.0)
    assert plan_progress(rec, 14, 99.0)[3] == pytest.approx(2.0)  # 2 steps past the plan's end
    # without a tour it stays at the route's end; without a shared speed ours is used
    rec2 = record((0, 0), 6, 100, route=route, planned=5)
    assert predict_position(rec2, 30, 5.0).tolist() == [20, 10]
    rec3 = record((0, 0), 6, 100, route=route, planned=5, tour=[[20, 50]])
    assert predict_position(rec3, 10, 5.0).tolist() == [20, 20]
    # no route at all: where it was last seen
    assert predict_position(record((7, 9), 3, 10), 50, 5.0).tolist() == [7, 9]


def test_along_and_the_extended_chain_go_through_the_shared_frontier_nearest_first():
    poly = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    assert along(poly, 15.0).tolist() == [10.0, 5.0]
    assert along(poly, -3.0).tolist() == [0.0, 0.0] and along(poly, 99.0).tolist() == [10.0, 10.0]
    rec = record((0, 0), 1, 10, route=[[0, 0], [10, 0]], planned=0, speed=10.0, tour=[],
                 frontier=[[100, 0], [30, 0], [60, 0]])
    chain, goal_index, cum, progress, speed = extended_chain(rec, 4, 1.0, 0.5)
    assert chain.tolist() == [[0, 0], [10, 0], [30, 0], [60, 0], [100, 0]]
    assert goal_index == 1 and cum[-1] == pytest.approx(100.0)
    # at the route's end after 1 step, then 3 steps overdue at half its speed
    assert speed == pytest.approx(5.0) and progress == pytest.approx(10.0 + 3 * 5.0)
    assert nearest_chain(np.zeros(2), np.array([[5.0, 0.0], [1.0, 0.0], [3.0, 0.0]]), 2) == [1, 2]


# -- pursue or explore ------------------------------------------------------------------------------
def corridor(width=160, height=21) -> GroundTruth:
    free = np.zeros((height, width), dtype=bool)
    free[1:-1, 1:-1] = True
    return GroundTruth(free, (2, 2, 12, 18), "corridor")


def corridor_view(teammate: TeammateRecord, me=(40, 10), sensor_range=40, step=30):
    """Robot 0 in a long corridor, having seen its west end; robot 1 out of contact."""
    gt = corridor()
    sim = Simulator(SimConfig(n_robots=2, sensor_range=sensor_range), CommsConfig(model="proximity", range=1.0))
    sim.reset(gt, seed=0)
    for x in range(2, me[0] + 1, 10):  # it came from the start, sensing on the way
        sim.set_position(0, (x, me[1]))
        sim.sense(0)
    sim.set_position(0, me)
    sim.sense(0)
    r = sim.robots[0]
    return RobotView(0, 2, step, r.position.copy(), r.belief, {1: teammate}, [], distance=400.0)


def decide_in_corridor(teammate, **knobs):
    params = {"value_get": 0.0, "value_waste": 0.0, "seen_discount": 1.0, "seen_radius": 5.0, **knobs}
    p = PursuitPlanner(0, 2, (21, 160), params, graph=dict(GRAPH))
    view = corridor_view(teammate)
    p.decide(view)
    return p, view


def test_pursuit_is_chosen_exactly_when_the_exchange_is_worth_the_detour():
    # the teammate waits (its route stays put) behind us, at the west end: our goal lies east, so
    # meeting it costs the way there and back; its map is empty, ours is the corridor's west half
    behind = record((8, 10), 20, 0, route=[[8, 10]] * 20, planned=20, mode=EXPLORE, speed=10.0)
    p, view = decide_in_corridor(behind, value_give=0.0)
    assert p.mode == EXPLORE and p.goal[0] > 40
    cand = p.last_plan["cands"][0]
    surplus, detour = cand["surplus"], cand["detour"]
    assert surplus == view.belief.free_cells
    assert detour == pytest.approx(2 * (40 - 8), abs=12)  # there and back along the corridor
    # value = value_give * surplus: just above the detour it pursues, just below it explores
    above, below = 1.1 * detour / surplus, 0.9 * detour / surplus
    p, _ = decide_in_corridor(behind, value_give=above)
    assert p.mode == PURSUE and p.pursuit["k"] == 1 and p.goal[0] < 20
    assert p.last_plan["cands"][0]["value"] == pytest.approx(1.1 * detour)
    p, _ = decide_in_corridor(behind, value_give=below)
    assert p.mode == EXPLORE and p.pursuit is None
    # the same value for a teammate ahead, on the way to our goal (little detour): pursued
    ahead = record((70, 10), 20, 0, route=[[70, 10]] * 20, planned=20, mode=EXPLORE, speed=10.0)
    p, _ = decide_in_corridor(ahead, value_give=below)
    # (the goal is near x=52, so going on to the teammate's own cell at x=70 and back is 36 cells)
    assert p.last_plan["cands"][0]["detour"] < 0.6 * detour and p.mode == PURSUE and p.goal[0] > 40
    # heard of too recently (min_age): no pursuit whatever the value
    fresh = record((8, 10), 29, 0, route=[[8, 10]] * 20, planned=29, mode=EXPLORE, speed=10.0)
    p, _ = decide_in_corridor(fresh, value_give=1.0)
    assert p.mode == EXPLORE


def test_at_the_predicted_spot_it_searches_along_the_route_then_gives_up():
    # predicted right where we stand, its route going on east: search that way, then give up
    here = record((40, 10), 20, 0, route=[[40, 10]] * 10 + [[70, 10], [100, 10]], planned=25,
                  mode=EXPLORE, speed=10.0)
    p = PursuitPlanner(0, 2, (21, 160), {"value_give": 1.0, "search_steps": 2}, graph=dict(GRAPH))
    view = corridor_view(here)
    p.decide(view)
    assert p.mode == SEARCH and p.goal[0] > 40
    for _ in range(3):
        view.step += 1
        p.decide(view)
    assert p.pursuit is None and p.mode != SEARCH
    assert p.gave_up[1][0] == here.step  # until fresher news of it arrives (or retry_after passes)


# -- allocation -------------------------------------------------------------------------------------
def test_greedy_assignment_gives_distinct_clusters_lowest_id_first():
    pts = np.array([[0, 0], [100, 0], [200, 0]])
    same = np.array([[3.0, 2.0, 1.0]] * 3)
    assert greedy_assign(same, pts, radius=10, discount=0.0).tolist() == [0, 1, 2]
    # the best pair is fixed first, whatever the row order
    scores = np.array([[1.0, 0.5, 0.1], [5.0, 0.4, 0.2], [0.1, 0.1, 0.3]])
    assert greedy_assign(scores, pts, radius=10, discount=0.0).tolist() == [1, 0, 2]
    # clusters near an assigned one are discounted for the rest: the third robot goes far
    pts = np.array([[0, 0], [20, 0], [300, 0]])
    assert greedy_assign(same, pts, radius=50, discount=0.1).tolist() == [0, 2, 1]
    # more robots than clusters: the extra robots get none
    assert greedy_assign(np.ones((3, 1)), pts[:1], radius=10, discount=0.0).tolist() == [0, -1, -1]


def test_frontier_clusters_pool_frontier_cells_per_block():
    f = np.zeros((100, 100), dtype=bool)
    f[10, 5:15] = True  # 10 cells in block (0, 0)
    f[60:62, 70] = True  # 2 cells in block (1, 1): below min_cells
    reps, counts = frontier_clusters(f, 50, 3)
    assert reps.tolist() == [[9, 10]] and counts.tolist() == [10]


def test_connected_robots_explore_distinct_goals_and_agree_on_who_goes_where():
    gt = generate("hybrid", 3, width=200, height=200)
    cfg = tiny_config(n_robots=3, comms=CommsConfig(model="proximity", range=500.0))
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=2)
    planners = [make_planner("pursuit", i, 3, gt.shape, cfg.planner, graph=cfg.graph) for i in range(3)]
    for _ in range(4):
        exchange(planners, info)
        vs = views(sim, info)
        assert all(len(v.connected) == 2 for v in vs)
        ds = [p.decide(v) for p, v in zip(planners, vs)]
        goals = [p.goal for p in planners]
        assert all(p.mode == EXPLORE for p in planners) and len(set(goals)) == 3
        # every robot ran the same assignment: what robot 0 computed for each is that robot's goal
        plan = planners[0].last_plan
        vp_xy = {i: tuple(int(v) for v in plan["viewpoints"][a]) for i, a in zip(plan["team"], plan["assign"]) if a >= 0}
        assert all(vp_xy[i] == goals[i] for i in range(3))
        info = sim.step([d.target for d in ds], [d.intent for d in ds])


# -- the endgame ------------------------------------------------------------------------------------
def sensed_corridor(at):
    """The corridor with robot 0 (of 2) having sensed all of it on a walk east, now standing at `at`."""
    gt = corridor()
    sim = Simulator(SimConfig(n_robots=2, sensor_range=200), CommsConfig(model="proximity", range=1.0))
    sim.reset(gt, seed=0)
    for x in [*range(5, 160, 20), at[0]]:
        sim.set_position(0, (x, at[1]))
        sim.sense(0)
    assert not sim.robots[0].belief.frontier.any()
    return gt, sim


def test_with_a_complete_map_it_waits_for_a_teammate_where_it_will_come():
    # our map is the whole corridor; the teammate (behind) heads east along the corridor: we can be
    # at a point of its chain before it, and wait there
    gt, sim = sensed_corridor((150, 10))
    r = sim.robots[0]
    k = record((10, 10), 10, 500, route=[[10, 10], [20, 10]], planned=10, speed=10.0, mode=EXPLORE,
               tour=[[60, 10]], frontier=[[100, 10]])
    p = PursuitPlanner(0, 2, gt.shape, {}, graph=dict(GRAPH))
    view = RobotView(0, 2, 12, r.position.copy(), r.belief, {1: k}, [], distance=300.0)
    d = p.decide(view)
    assert p.mode == AMBUSH and p.pursuit["k"] == 1
    point = p.pursuit["point"]
    assert 60 <= point[0] <= 100  # ahead of it on its chain, where we get first
    assert d.target is not None and d.target[0] < 150  # heading there
    # once there it waits (no move) until it is due
    sim.set_position(0, tuple(int(v) for v in point))
    view = RobotView(0, 2, 14, sim.robots[0].position.copy(), r.belief, {1: k}, [], distance=400.0)
    d = p.decide(view)
    assert p.mode == AMBUSH and d.target is None


@pytest.mark.parametrize("post_age", [0, 40])
def test_with_a_complete_map_and_stale_news_it_waits_at_its_own_search_post(post_age):
    """`ambush_post_age` (off in the baseline): finished robots all plan on the same stale record,
    so they ambush at the same point of its plan; with posts each robot but k waits at the centre
    of its own region of the map, by id."""
    gt, sim = sensed_corridor((80, 10))
    b = sim.robots[0].belief
    k = record((10, 10), 10, 500, route=[[10, 10], [20, 10]], planned=10, speed=10.0, mode=EXPLORE,
               tour=[[60, 10]], frontier=[[100, 10]])
    points = {}
    for me in (0, 2):
        p = PursuitPlanner(me, 3, gt.shape, {"ambush_post_age": post_age}, graph=dict(GRAPH))
        p.decide(RobotView(me, 3, 100, np.array([80, 10]), b, {1: k}, [], distance=900.0))
        assert p.mode == AMBUSH and p.pursuit["k"] == 1
        points[me] = p.pursuit["point"]
    if post_age:
        assert points[0][0] < gt.shape[1] / 2 < points[2][0]  # west half, east half
    else:
        assert np.array_equal(points[0], points[2])


def test_cohesion_scores_down_viewpoints_far_from_every_teammate_and_is_off_by_default():
    """`cohesion_radius`: a viewpoint farther than the radius from every teammate (a linked one where
    it is, an absent one where it is predicted, only while its news is fresh) scores
    exp(-(d - radius) / length); off (the MTARE baseline), every weight is 1."""
    view = corridor_view(record((120, 10), 28, 500))  # absent, heard 2 steps ago, no route: predicted where heard
    vxy = np.array([[110, 10], [60, 10], [20, 10]])
    off = PursuitPlanner(0, 2, (21, 160), {}, graph=dict(GRAPH))
    assert np.array_equal(off.viewpoint_weights(view, vxy), np.ones(3))
    on = PursuitPlanner(0, 2, (21, 160), {"cohesion_radius": 30.0, "cohesion_length": 20.0}, graph=dict(GRAPH))
    w = on.viewpoint_weights(view, vxy)
    assert w[0] == 1.0 and np.allclose(w[1:], np.exp(-np.array([30.0, 70.0]) / 20.0))
    stale = corridor_view(record((120, 10), 28 - DEFAULTS["claim_max_age"] - 1, 500))
    assert np.array_equal(on.viewpoint_weights(stale, vxy), np.ones(3))  # nobody known where: no pull
