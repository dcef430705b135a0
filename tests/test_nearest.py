import numpy as np
import pytest
import torch

from ir2swarm.belief import Belief
from ir2swarm.planners import make_planner
from ir2swarm.planners.base import RobotView
from ir2swarm.sim import TeammateRecord


def corridor_belief(length=400, known_to=380, close_left=True):
    """A 7-cell-wide corridor known free up to x=known_to; beyond it unknown (a far frontier)."""
    b = Belief((30, length))
    rows, cols = np.mgrid[10:17, 1:known_to]
    b.observe(rows.ravel(), cols.ravel(), np.zeros(rows.size, bool))
    for wall in (9, 17):
        b.observe(np.full(known_to, wall), np.arange(known_to), np.ones(known_to, bool))
    if close_left:
        b.observe(np.arange(9, 18), np.zeros(9, int), np.ones(9, bool))
    return b


def view(belief, pos, step=1, teammates=None):
    return RobotView(0, 2, step, np.array(pos), belief, teammates or {}, [])


def test_a_frontier_far_outside_the_graph_is_reached_through_a_bridge():
    b = corridor_belief()
    p = make_planner("nearest", 0, 1, b.shape)
    d = p.decide(view(b, (10, 13)))
    assert d.target is not None and d.target[0] > 10  # heads down the corridor, not stuck
    assert d.intent["goal"][0] > 300  # toward the frontier at the far end


def test_visited_viewpoints_are_not_goals_and_lower_ids_claims_are_respected():
    b = corridor_belief(length=200, known_to=100, close_left=False)
    # unknown on both ends: frontiers left (x=0 column unknown) and right (x>=100)
    p = make_planner("nearest", 1, 2, b.shape)
    left, right = (5, 13), (95, 13)
    free = TeammateRecord(np.array([50, 13]), 1, 0, {"goal": list(right)})
    d = p.decide(view(b, (50, 13), teammates={0: free}))
    assert d.intent["goal"][0] < 50  # robot 0 claimed the right end: robot 1 takes the left
    d2 = make_planner("nearest", 0, 2, b.shape).decide(
        view(b, (50, 13), teammates={1: TeammateRecord(np.array([50, 13]), 1, 0, {"goal": list(left)})}))
    assert d2.intent["goal"] is not None  # robot 0 ignores claims of higher ids (no swapping)


def test_moves_are_split_at_max_hop():
    """A long corridor drive: every decision moves at most max_hop (a remainder under a quarter hop
    rides along); without the cap one move spans a whole (longer) graph edge."""
    b = corridor_belief()
    pos = np.array([10, 13])
    for spacings in (1.5, 0.0):
        p = make_planner("nearest", 0, 1, b.shape, {"max_hop_spacings": spacings})
        max_hop = p.max_hop
        assert max_hop == spacings * p.graph.params.node_spacing
        bound = max_hop * 1.25 if spacings else np.inf
        d = p.decide(view(b, pos))
        here, moves = pos.copy(), []
        for step in range(2, 60):
            if d.target is None:
                break
            moves.append(float(np.hypot(*(np.asarray(d.target) - here))))
            here = np.asarray(d.target)
            d = p.decide(view(b, here, step=step))
        assert max(moves) <= bound + 1.0
        if max_hop:
            assert max(moves) >= max_hop - 1.0  # long edges were split, not shortened to nothing
        else:
            assert max(moves) > 1.5 * p.graph.params.node_spacing * 1.25 + 1.0  # (the capped run had edges to split)


def test_hop_count_and_weighted_hop_depth():
    from ir2swarm.planners.common import hop_count
    from ir2swarm.planners.preplanned import hop_depth

    assert hop_count(np.array([5.0, 18.75, 19.0, 30.0, 34.0, 49.0]), 15.0).tolist() == [1, 1, 2, 2, 3, 4]
    assert hop_count(np.array([100.0]), 0.0).tolist() == [1]
    # a chain 0 <- 1 <- 2 <- 3 and a branch 1 <- 4, with per-edge step counts
    pred = np.array([-9999, 0, 1, 2, 1, -9999])
    steps = np.array([1, 2, 1, 3, 1, 1])
    assert hop_depth(pred, 0, steps).tolist() == [0, 2, 3, 6, 3, np.inf]


def test_split_route_has_one_point_per_decision():
    from ir2swarm.planners.common import hop_count, split_route

    route = [(0, 0), (10, 0), (10, 50), (80, 50)]
    pts = np.asarray(split_route(route, 15.0), float)
    legs = np.hypot(*np.diff(np.asarray(route, float), axis=0).T)
    assert len(pts) - 1 == int(hop_count(legs, 15.0).sum())  # what preplanned's timing counts
    assert tuple(pts[0]) == route[0] and tuple(pts[-1]) == route[-1]
    assert all(tuple(p) in map(tuple, pts) for p in route)  # the corners stay waypoints
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 15.0 * 1.25 + 1.0
    assert split_route(route, 0.0) == [list(p) for p in route]


def test_with_a_split_radius_moves_far_from_any_frontier_are_not_split():
    b = corridor_belief()  # the only frontier is at the far end (x ~ 380)
    pos = np.array([10, 13])
    near = make_planner("nearest", 0, 1, b.shape, {"split_radius": 40.0})
    always = make_planner("nearest", 0, 1, b.shape)
    first_near = near.decide(view(b, pos)).target
    first_always = always.decide(view(b, pos)).target
    assert np.hypot(*(np.asarray(first_always) - pos)) <= always.max_hop * 1.25 + 1.0
    assert np.hypot(*(np.asarray(first_near) - pos)) > always.max_hop * 1.25 + 1.0  # whole edge


def test_ir2_bridges_to_frontier_seen_only_from_a_merged_graph_part_it_cannot_reach():
    """A teammate's global graph, merged in, holds the only nodes that see the frontier, with no
    edge to our part. The ir2 planner must bridge (as the baselines do when no reachable node sees
    frontier); bridging only when no node at all had utility left a robot shuttling between two
    nodes to the end of an episode (session 11, corridor eval map 5)."""
    from ir2swarm.planners.ir2 import IR2Planner

    b = corridor_belief()
    p = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off"})
    assert isinstance(p, IR2Planner)
    here = (10, 13)
    g = p.refresh(view(b, here))
    assert not (g.utility > 0).any()  # (the case the planner always handled: nothing sees frontier)
    p.receive(1, {"nodes": [[300, 13], [340, 13], [370, 13]], "edges": [[0, 1], [1, 2]]})
    g = p.refresh(view(b, here, step=2))
    assert (g.utility > 0).any() and not p.utility_in_reach(g, here)
    prep = p.prepare(view(b, here, step=3))
    assert p.utility_in_reach(prep.graph, here)
    far = prep.graph.xy[prep.obs.neighbor_indices[prep.obs.neighbor_mask]]
    assert far[:, 0].max() > 10  # the bridge gives the robot somewhere to go down the corridor


@pytest.mark.parametrize("backtrack", ["open", "once", "closed"])
def test_ir2_backtrack_knob_closes_the_way_back_only_while_the_map_is_unchanged(backtrack):
    """A memoryless greedy policy that picks B at A and A at B shuttles forever when nothing it
    sees changes. `backtrack`: "closed" shuts the slot back to the last decision's cell at once,
    "once" only on the second round trip, "open" never; new map reopens it."""
    b = corridor_belief()
    p = make_planner("ir2", 0, 1, b.shape, {"checkpoint": "unused", "map_surplus": "off", "backtrack": backtrack})
    near = p.graph.params.node_spacing / 2

    def slot_at(prep, xy):
        slots = np.flatnonzero(prep.obs.neighbor_mask[1:]) + 1
        gap = np.hypot(*(prep.graph.xy[prep.obs.neighbor_indices[slots]] - xy).T)
        return int(slots[np.argmin(gap)]) if gap.min() <= near else -1

    start = (10, 13)
    prep = p.prepare(view(b, start))
    slots = np.flatnonzero(prep.obs.neighbor_mask)
    xs = prep.graph.xy[prep.obs.neighbor_indices[slots], 0]
    ahead = int(slots[np.argmin(np.where(xs > 10, xs, np.inf))])  # the next node down the corridor
    a = p.act(view(b, start), prep, ahead).target
    assert a is not None and a[0] > 10

    prep = p.prepare(view(b, a, step=2))
    back = slot_at(prep, start)
    assert back > 0
    assert (back in p.closed_slots(prep)) == (backtrack == "closed")
    again = p.act(view(b, a, step=2), prep, back).target  # back to the start, as a policy may
    assert np.hypot(*(np.asarray(again) - start)) <= near

    prep = p.prepare(view(b, again, step=3))  # a second round trip would begin
    fwd = slot_at(prep, a)
    assert fwd > 0
    shut = backtrack != "open"
    assert (fwd in p.closed_slots(prep)) == shut
    logits = p.allowed(torch.zeros(len(prep.obs.neighbor_mask)), prep)
    assert torch.isinf(logits[fwd]).item() == shut
    others = prep.obs.neighbor_mask.copy()
    others[[0, fwd]] = False  # (slot 0, the stay, is closed too while utility is left)
    assert torch.isfinite(logits[torch.from_numpy(others)]).all()  # every other open slot stays open
    assert (not p.action_input(prep).slot_mask[fwd]) == shut  # a learner sees the same action set

    b.observe(np.array([13]), np.array([385]), np.zeros(1, bool))  # something new in the map
    assert p.prepare(view(b, again, step=4)).back_slot == -1


def test_ir2_backtrack_knob_rejects_unknown_values():
    from ir2swarm.config import ConfigError

    with pytest.raises(ConfigError, match="backtrack"):
        make_planner("ir2", 0, 1, (30, 400), {"backtrack": "sometimes"})


@pytest.mark.parametrize("stay_when_owed", [True, False])
def test_ir2_stay_is_closed_for_a_finished_robot_only_while_a_teammate_is_owed_map(stay_when_owed):
    from ir2swarm.observation import FEATURES, Observation
    from ir2swarm.planners.ir2 import Prepared

    p = make_planner("ir2", 0, 2, (30, 400), {"checkpoint": "unused", "stay_when_owed": stay_when_owed})
    n, k = 4, 6
    feats = np.zeros((n, len(FEATURES)), np.float32)  # no utility anywhere: the map is done
    nbr = np.array([0, 1, 2, -1, -1, -1])
    obs = Observation(np.arange(n), np.zeros((n, 2), np.int64), feats, np.eye(n, dtype=bool), 0, nbr, nbr >= 0)
    prep = Prepared(None, obs, None)
    assert p.closed_slots(prep) == []  # nobody owed: staying is the robot's call
    feats[[0, 2, 3], FEATURES.index("map_surplus")] = [0.1, 0.15, 0.2]  # a teammate behind, via node 2
    assert p.closed_slots(prep) == ([] if stay_when_owed else [0])
    lone = Observation(np.arange(n), np.zeros((n, 2), np.int64), feats, np.eye(n, dtype=bool), 0,
                       np.array([0, -1, -1, -1, -1, -1]), np.array([True] + [False] * (k - 1)))
    assert p.closed_slots(Prepared(None, lone, None)) == []  # nowhere to go: the stay stays open


def test_ir2_handover_takes_a_finished_robot_to_meet_an_owed_teammate_and_waits_there():
    """`handover`: a robot whose map is complete goes to meet a teammate out of contact whose map is
    behind: the first point of the teammate's predicted way (its cell, its shared goal, then the
    frontier it shared) that it can reach first; there it waits for it, then tries the next point.
    The policy decides whenever the rule does not apply."""
    from ir2swarm.sim import TeammateRecord

    b = corridor_belief(known_to=399)
    b.observe(np.arange(9, 18), np.full(9, 399), np.ones(9, bool))  # closed at both ends: nothing to explore
    assert not b.frontier.any()

    def record(step, explored=0):  # k heard at x=390 (a dead end), it shared frontier at x=200
        return TeammateRecord(np.array([390, 13]), step, explored, {"heading": None, "frontier": [[200, 13]]})

    def prep_at(p, xy, step, rec, connected=()):
        v = RobotView(0, 2, step, np.array(xy), b, {1: rec}, list(connected), distance=10.0 * step)
        return p.prepare(v)

    off = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "handover": False})
    assert prep_at(off, (150, 13), 5, record(5)).handover_slot == -1
    p = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "handover": True})
    assert prep_at(p, (150, 13), 5, record(5), connected=[1]).handover_slot == -1  # linked: maps merged
    assert prep_at(p, (150, 13), 5, record(5, explored=b.free_cells)).handover_slot == -1  # not behind
    # a linked teammate with a lower id goes for k already: this one stays where k may come back to
    third = make_planner("ir2", 2, 3, b.shape, {"checkpoint": "unused", "map_surplus": "off"})
    for chasing, expect_move in ((None, True), (1, False)):
        mate = TeammateRecord(np.array([140, 13]), 5, b.free_cells, {"heading": None, "handover": chasing})
        prep = third.prepare(RobotView(2, 3, 5, np.array([150, 13]), b, {0: mate, 1: record(5)}, [0], distance=50.0))
        assert (prep.handover_slot > 0) == expect_move

    # k walks 390 -> 200 (19 steps at 10 cells a step); we reach x=200 in 5: meet it there, wait till 5 + 19 + 10
    prep = prep_at(p, (150, 13), 5, record(5))
    slot = prep.handover_slot
    assert slot > 0 and prep.graph.xy[prep.obs.neighbor_indices[slot], 0] > 150  # toward x=200
    assert sorted(p.closed_slots(prep) + [slot]) == list(np.flatnonzero(prep.obs.neighbor_mask))
    prep = prep_at(p, (200, 13), 10, record(5))
    assert prep.handover_slot == 0  # there first: wait for k
    assert p._handed[1]["until"] == 5 + 19 + 10  # HANDOVER_WAIT past k's arrival
    prep = prep_at(p, (200, 13), 34, record(5))  # k never came: on toward where it was heard
    assert prep.handover_slot > 0 and prep.graph.xy[prep.obs.neighbor_indices[prep.handover_slot], 0] > 200
    prep = prep_at(p, (200, 13), 35, record(35))  # fresher news of k: plan afresh (x=200 again: wait)
    assert prep.handover_slot == 0

    # stale news (k was due at x=200 at step 24, now is 60): go there, but do not wait past arrival
    # unless told to (`handover_late_wait`; we get there in 5 steps at 10 cells a step)
    for late_wait in (10, 0):
        q = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off",
                                                 "handover_late_wait": late_wait})
        prep_at(q, (150, 13), 60, record(5))
        assert q._handed[1]["point"] == (200, 13) and q._handed[1]["until"] == 60 + 5 + late_wait


def test_search_posts_cut_the_free_space_the_same_way_for_everybody():
    from ir2swarm.planners.common import search_posts

    free = np.zeros((100, 300), bool)
    free[10:40, 10:90] = free[60:90, 200:290] = free[20:80, 120:170] = True  # three rooms
    posts = search_posts(free, 3)
    assert posts.shape == (3, 2) and free[posts[:, 1], posts[:, 0]].all()
    assert [int(np.digitize(x, [100, 190])) for x in posts[:, 0]] == [0, 1, 2]  # one per room, by x
    assert np.array_equal(search_posts(free.copy(), 3), posts)
    assert len(search_posts(free, 1)) == 1
    with pytest.raises(ValueError):
        search_posts(np.zeros((10, 10), bool), 2)


def test_coverage_posts_stand_where_they_overlook_the_most_corridor():
    """`coverage_posts`: walls stop the signal, so the post that sees the most free space in line
    of sight is the junction of a cross, not the centre of the free space; a wall between two
    cells hides one from the other."""
    from ir2swarm.planners.common import coverage_posts, search_posts

    free = np.zeros((200, 300), bool)
    free[95:106, :] = True  # a long east-west corridor
    free[:, 45:56] = True  # crossed by a north-south one near its west end
    (x, y), = coverage_posts(free, 1, 100.0)
    assert free[y, x] and abs(x - 50) <= 10 and abs(y - 100) <= 10
    (cx, _), = search_posts(free, 1)
    assert cx > 100  # the centre of the free space lies far down the long corridor
    posts = coverage_posts(free, 3, 100.0)
    assert posts.shape == (3, 2) and free[posts[:, 1], posts[:, 0]].all() and len({tuple(q) for q in posts}) == 3
    assert np.array_equal(coverage_posts(free.copy(), 3, 100.0), posts)  # the same on every robot
    # overlooking part of the map only (a region a lost teammate must still explore): the post
    # may stand outside it, but sees it
    east = free & (np.arange(300) >= 200)[None, :]
    (x, _), = coverage_posts(free, 1, 100.0, targets=east)
    assert x >= 100 and not np.array_equal(coverage_posts(free, 1, 100.0, targets=east), coverage_posts(free, 1, 100.0))
    # two rooms, the west one larger, with a wall between: one post in each
    rooms = np.zeros((100, 200), bool)
    rooms[10:90, 5:110] = rooms[10:90, 120:195] = True
    posts = coverage_posts(rooms, 2, 300.0)
    assert sorted(int(q[0] >= 115) for q in posts) == [0, 1]
    with pytest.raises(ValueError):
        coverage_posts(np.zeros((10, 10), bool), 2, 50.0)


@pytest.mark.parametrize("planner", ["ir2", "pursuit"])
def test_posts_can_stand_where_they_see_the_most(planner):
    """`handover_post_cover` / `ambush_post_cover` R > 0: a finished robot waits for a lost teammate
    at its own one of the coverage posts (`coverage_posts` within R cells), not at a region centre."""
    from ir2swarm.belief import FREE
    from ir2swarm.config import ConfigError
    from ir2swarm.planners.common import coverage_posts, search_posts
    from ir2swarm.sim import TeammateRecord

    b = corridor_belief(known_to=399)
    b.observe(np.arange(9, 18), np.full(9, 399), np.ones(9, bool))  # nothing left to explore
    knob = {"ir2": "handover_post", "pursuit": "ambush_post"}[planner]
    extra = {"checkpoint": "unused", "map_surplus": "off"} if planner == "ir2" else {}
    intent = {"heading": None, "frontier": [[200, 13]], "goal": None}
    free = b.grid == FREE
    for cover, expect in ((0.0, search_posts(free, 2)), (60.0, coverage_posts(free, 2, 60.0))):
        p = make_planner(planner, 2, 3, b.shape, {**extra, f"{knob}_age": 40, f"{knob}_cover": cover})
        view = RobotView(2, 3, 60, np.array([160, 13]), b, {1: TeammateRecord(np.array([390, 13]), 5, 0, intent)},
                         [], distance=600.0)
        (p.prepare if planner == "ir2" else p.decide)(view)
        point = p._handed[1]["point"] if planner == "ir2" else p.pursuit["point"]
        assert tuple(int(c) for c in point) == tuple(expect[1])  # robot 2: the second of the others (0, 2)
    assert not np.array_equal(search_posts(free, 2), coverage_posts(free, 2, 60.0))
    with pytest.raises(ConfigError):
        make_planner(planner, 0, 3, b.shape, {**extra, f"{knob}_cover": -1.0})


@pytest.mark.parametrize("post_age", [0, 40])
def test_ir2_handover_waits_at_its_own_post_for_a_teammate_with_stale_news(post_age):
    """`handover_post_age`: finished robots out of contact with each other plan on the same stale
    record of k, so they would all walk to the same points of its predicted way; with posts each
    robot but k waits at the centre of its own region of the map, by id, until news of k."""
    from ir2swarm.sim import TeammateRecord

    b = corridor_belief(known_to=399)
    b.observe(np.arange(9, 18), np.full(9, 399), np.ones(9, bool))  # nothing left to explore
    # k (robot 1) heard at step 5 at x=390, it shared frontier at x=200
    intent = {"heading": None, "frontier": [[200, 13]]}
    points = {}
    for me in (0, 2):
        p = make_planner("ir2", me, 3, b.shape, {"checkpoint": "unused", "map_surplus": "off",
                                                  "handover_post_age": post_age})
        prep = p.prepare(RobotView(me, 3, 60, np.array([160, 13]), b, {1: TeammateRecord(np.array([390, 13]), 5, 0, intent)},
                                   [], distance=600.0))
        points[me] = p._handed[1]["point"]
        assert prep.handover_slot > 0  # on its way
    if post_age:  # the corridor cut in two: robot 0 takes the west half, robot 2 the east half
        assert points[0][0] < 200 < points[2][0]
        # there, it waits handover_post_wait steps, then walks k's way after all (k may be stuck)
        post, until = p._handed[1]["point"], p._handed[1]["until"]
        for step, waits in ((until - 1, True), (until, False)):
            prep = p.prepare(RobotView(2, 3, step, np.array(post), b, {1: TeammateRecord(np.array([390, 13]), 5, 0, intent)},
                                       [], distance=10.0 * step))
            assert (prep.handover_slot == 0) == waits
        assert p._handed[1]["point"] in ((390, 13), (200, 13))  # a point of k's way
    else:
        assert points[0] == points[2] == (200, 13)  # both the nearest point of k's way
    # linked to robot 0, which goes for k: robot 2 stays where k may come back, unless k's news is
    # stale (then it takes its own post)
    p = make_planner("ir2", 2, 3, b.shape, {"checkpoint": "unused", "map_surplus": "off", "handover_post_age": post_age})
    chaser = TeammateRecord(np.array([150, 13]), 60, b.free_cells, {"heading": None, "handover": 1})
    prep = p.prepare(RobotView(2, 3, 60, np.array([160, 13]), b,
                               {0: chaser, 1: TeammateRecord(np.array([390, 13]), 5, 0, intent)}, [0], distance=600.0))
    assert (prep.handover_slot > 0) == bool(post_age)
    # only a robot whose map is complete waits at a post for good: one with frontier left (that its
    # graph cannot reach) keeps walking k's way, or two waiting robots could never meet
    open_end = corridor_belief(known_to=380)
    assert open_end.frontier.any()
    for belief, expect in ((b, bool(post_age)), (open_end, False)):
        v = RobotView(2, 3, 60, np.array([160, 13]), belief, {1: TeammateRecord(np.array([390, 13]), 5, 0, intent)}, [])
        p.believed = dict(v.teammates)
        assert p.stale(v, 1) == expect
    # fresh news (heard within post_age steps): k's predicted way as before
    p = make_planner("ir2", 2, 3, b.shape, {"checkpoint": "unused", "map_surplus": "off", "handover_post_age": 40})
    p.prepare(RobotView(2, 3, 30, np.array([160, 13]), b, {1: TeammateRecord(np.array([390, 13]), 5, 0, intent)},
                        [], distance=300.0))
    assert p._handed[1]["point"] == (200, 13)


@pytest.mark.parametrize("planner", ["ir2", "pursuit"])
def test_posts_for_a_lost_teammate_can_cut_only_what_it_had_not_seen(planner):
    """`handover_post_region` / `ambush_post_region` "unseen": the posts cut the free cells the lost
    teammate had not seen at its last link with us (it must still explore them), not the whole map;
    all of the map for a teammate never linked to us."""
    from ir2swarm.belief import FREE
    from ir2swarm.config import ConfigError
    from ir2swarm.planners.common import search_post

    def complete(b):  # what we see after the link: the rest of the corridor, closed at x=399
        rows, cols = np.mgrid[10:17, 200:399]
        b.observe(rows.ravel(), cols.ravel(), np.zeros(rows.size, bool))
        for wall in (9, 17):
            b.observe(np.full(200, wall), np.arange(199, 399), np.ones(200, bool))
        b.observe(np.arange(9, 18), np.full(9, 399), np.ones(9, bool))
        return b

    then = corridor_belief(known_to=200)  # our shared map when k (robot 1) was last linked, step 5
    now = complete(corridor_belief(known_to=200))
    assert not now.frontier.any()
    knob = {"ir2": "handover_post", "pursuit": "ambush_post"}[planner]
    extra = {"checkpoint": "unused", "map_surplus": "off"} if planner == "ir2" else {}
    intent = {"heading": None, "frontier": [[200, 13]], "goal": None}
    posts = {}
    for region in ("map", "unseen"):
        for met in (True, False):
            p = make_planner(planner, 0, 3, now.shape, {**extra, f"{knob}_age": 40, f"{knob}_region": region})
            k_rec = TeammateRecord(np.array([150, 13]), 5, then.free_cells, intent)
            step = p.prepare if planner == "ir2" else p.decide  # (no model file: the rules only)
            b = corridor_belief(known_to=200)
            if met:
                step(RobotView(0, 3, 5, np.array([150, 13]), b, {1: k_rec}, [1], distance=50.0))
            v = RobotView(0, 3, 60, np.array([160, 13]), complete(b), {1: k_rec}, [], distance=600.0)
            step(v)
            posts[region, met] = p.post_free(v, 1, region)
            if planner == "ir2" and met:  # where it waits: its post in the region (robot 0: the west half)
                assert (p._handed[1]["point"][0] > 200) == (region == "unseen")
    free = now.grid == FREE
    assert np.array_equal(posts["map", True], free) and np.array_equal(posts["unseen", False], free)
    unseen = posts["unseen", True]
    assert unseen.any() and not (unseen & (then.grid == FREE)).any() and (free[:, 250:] == unseen[:, 250:]).all()
    # robot 0's post: the west half of the whole corridor, or the west half of the part k had not seen
    assert search_post(posts["map", True], 3, 0, 1)[0] < 200 < search_post(unseen, 3, 0, 1)[0]
    with pytest.raises(ConfigError):
        make_planner(planner, 0, 3, now.shape, {**extra, f"{knob}_region": "everywhere"})


@pytest.mark.parametrize("planner", ["ir2", "pursuit"])
def test_posts_ahead_cut_what_a_lost_teammate_has_most_likely_not_swept_yet(planner):
    """Region "ahead": of the cells k had not seen at its last link, drop the ones nearest
    (geodesic) to where k was last heard of, as many as a lone robot adds over the news' age at our
    own lone pace (measured by `note_links` while we were linked to nobody); keep at least the
    farthest 1 % of the map."""
    from ir2swarm.belief import FREE

    extra = {"checkpoint": "unused", "map_surplus": "off"} if planner == "ir2" else {}
    knob = {"ir2": "handover_post", "pursuit": "ambush_post"}[planner]
    b = corridor_belief(length=400, known_to=380)
    free = b.grid == FREE
    p = make_planner(planner, 0, 2, b.shape, {**extra, f"{knob}_age": 40, f"{knob}_region": "ahead"})
    grow = corridor_belief(length=400, known_to=100)  # alone, our map grows by 7 x 20 cells a step
    for step, known_to in enumerate(range(100, 161, 20), start=1):
        rows, cols = np.mgrid[10:17, 1:known_to]
        grow.observe(rows.ravel(), cols.ravel(), np.zeros(rows.size, bool))
        p.note_links(RobotView(0, 2, step, np.array([50, 13]), grow, {}, []))
    assert p.solo_pace(RobotView(0, 2, 4, np.array([50, 13]), grow, {}, [])) == pytest.approx(140.0)
    k_rec = TeammateRecord(np.array([20, 13]), 5, 0, {})  # never linked to us: all of the map is unseen

    def ahead(step):
        return p.post_free(RobotView(0, 2, step, np.array([300, 13]), b, {1: k_rec}, []), 1, "ahead")

    assert np.array_equal(ahead(5), free)  # news of now: it has swept nothing since
    region = ahead(10)  # 5 steps: the 700 cells nearest to x=20 are swept (ties at the cut stay)
    assert 0 <= region.sum() - (free.sum() - 700) < 7 and not (region & ~free).any()
    xs = np.nonzero(region)[1]
    assert xs.min() > np.nonzero(free & ~region)[1].max() - 2  # the far (east) end of the corridor
    assert 0 <= ahead(200).sum() - int(np.ceil(0.01 * free.size)) < 7  # long gone: the farthest 1 %
    assert np.nonzero(ahead(200))[1].min() > 360


def test_ir2_commits_to_the_nearest_utility_when_its_map_stops_growing():
    """`commit_after`: a robot whose map grew by less than commit_gain of the area over its last
    commit_after decisions, with utility left in its graph, drives to the nearest node with
    utility (the slot toward it is the only one open) until its map grows again."""
    b = corridor_belief(known_to=380)  # frontier at the east end only
    v = RobotView(0, 2, 10, np.array([100, 13]), b, {}, [])
    off = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off"})
    p = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "commit_after": 3})
    for _ in range(3):
        assert off.prepare(v).commit_slot == -1
        assert p.prepare(v).commit_slot == -1  # not stuck for 3 decisions yet
    prep = p.prepare(v)
    assert prep.commit_slot > 0 and prep.graph.xy[prep.obs.neighbor_indices[prep.commit_slot], 0] > 100  # east
    assert sorted(p.closed_slots(prep) + [prep.commit_slot]) == list(np.flatnonzero(prep.obs.neighbor_mask))
    rows, cols = np.mgrid[10:17, 380:395]
    b.observe(rows.ravel(), cols.ravel(), np.zeros(rows.size, bool))  # the map grows: the policy decides
    assert p.prepare(v).commit_slot == -1


def test_ir2_commits_only_when_alone_and_never_to_a_node_it_stood_on():
    """`commit_alone`: a linked robot is never committed, an unlinked one only after that many
    decisions alone; and the commitment goes to a node with utility the robot has not stood on
    (frontier seen through a gap it cannot pass stays frontier however often it comes back)."""
    b = corridor_belief(known_to=380)
    p = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "commit_after": 3,
                                           "commit_alone": 5})
    linked = RobotView(0, 2, 10, np.array([100, 13]), b, {}, [1])
    alone = RobotView(0, 2, 10, np.array([100, 13]), b, {}, [])
    for _ in range(6):
        assert p.prepare(linked).commit_slot == -1  # stuck, but linked
    for _ in range(4):
        assert p.prepare(alone).commit_slot == -1  # alone for fewer than 5 decisions
    prep = p.prepare(alone)
    assert prep.commit_slot > 0
    assert p.prepare(linked).commit_slot == -1  # a link resets the count
    for node in np.flatnonzero(prep.graph.utility > 0):
        p.visits[int(prep.graph.ids[node])] += 1  # it has stood on every node that sees the frontier
    for _ in range(6):
        prep = p.prepare(alone)
    assert prep.commit_slot == -1 and (prep.graph.utility > 0).any()


def test_ir2_comes_back_to_where_it_was_last_linked_after_long_alone():
    """`return_after`, `return_to: contact`: a robot alone for that many decisions, with utility
    left (frontier at the east end), drives back west to where it stood at its last link, waits
    there `return_wait` decisions, then the policy decides again; a link resets the count, and a
    trip longer than `return_reach` is not taken."""
    b = corridor_belief(known_to=380)
    knobs = {"checkpoint": "unused", "map_surplus": "off", "return_after": 3, "return_wait": 2, "return_to": "contact"}
    p = make_planner("ir2", 0, 2, b.shape, knobs)
    assert p.prepare(RobotView(0, 2, 1, np.array([100, 13]), b, {}, [1])).return_slot == -1  # linked here
    far = RobotView(0, 2, 2, np.array([300, 13]), b, {}, [])
    for _ in range(2):
        assert p.prepare(far).return_slot == -1  # alone for fewer than 3 decisions
    prep = p.prepare(far)
    assert prep.return_slot > 0 and prep.graph.xy[prep.obs.neighbor_indices[prep.return_slot], 0] < 300  # west
    assert sorted(p.closed_slots(prep) + [prep.return_slot]) == list(np.flatnonzero(prep.obs.neighbor_mask))
    back = RobotView(0, 2, 5, np.array([100, 13]), b, {}, [])
    assert [p.prepare(back).return_slot for _ in range(3)] == [0, 0, -1]  # waits 2, then explores on
    assert p.prepare(far).return_slot == -1  # not again before 3 more decisions alone
    short = make_planner("ir2", 0, 2, b.shape, {**knobs, "return_reach": 100.0})
    short.prepare(RobotView(0, 2, 1, np.array([100, 13]), b, {}, [1]))
    assert [short.prepare(far).return_slot for _ in range(4)] == [-1] * 4  # 200 cells back: too far


def test_ir2_comes_back_only_when_what_is_left_is_what_the_team_knew():
    """`return_old_radius`: the trip waits until every node with utility lies near a frontier point
    a teammate shared when last heard: with the corridor's east end (x=380) the only frontier and
    teammate 1 having shared a point there, the robot comes back; with its shared point far from
    it (the frontier the robot found alone), it explores on."""
    b = corridor_belief(known_to=380)
    knobs = {"checkpoint": "unused", "map_surplus": "off", "return_after": 1, "return_old_radius": 40.0}
    taken = {}
    for shared in ([380, 13], [150, 13]):
        p = make_planner("ir2", 0, 2, b.shape, knobs)
        rec = TeammateRecord(np.array([100, 13]), 1, b.free_cells, {"heading": None, "frontier": [shared]})
        p.prepare(RobotView(0, 2, 1, np.array([100, 13]), b, {1: rec}, [1]))
        taken[shared[0]] = p.prepare(RobotView(0, 2, 2, np.array([200, 13]), b, {1: rec}, [])).return_slot
    assert taken[380] >= 0 and taken[150] == -1


def test_ir2_comes_back_to_the_nearest_search_post():
    """`return_to: posts`: the trip goes to the nearest of the posts its own map gives
    (`search_posts` over its free cells, one per teammate), where finished teammates wait for it."""
    from ir2swarm.belief import FREE
    from ir2swarm.config import ConfigError
    from ir2swarm.planners.common import search_posts

    b = corridor_belief(known_to=380)
    posts = search_posts(b.grid == FREE, 2)  # 3 robots: two posts, west and east halves
    p = make_planner("ir2", 0, 3, b.shape, {"checkpoint": "unused", "map_surplus": "off", "return_after": 1})
    p.prepare(RobotView(0, 3, 1, np.array([20, 13]), b, {}, [1]))
    prep = p.prepare(RobotView(0, 3, 2, np.array([20, 13]), b, {}, []))
    assert p._return["post"] == tuple(posts[0]) and prep.return_slot > 0  # the west post, east of x=20
    assert prep.graph.xy[prep.obs.neighbor_indices[prep.return_slot], 0] > 20
    with pytest.raises(ConfigError):
        make_planner("ir2", 0, 3, b.shape, {"checkpoint": "unused", "return_to": "home"})


@pytest.mark.parametrize("bridge", [True, False])
def test_ir2_handover_grows_a_way_to_a_meeting_point_its_graph_does_not_reach(bridge):
    """`handover_bridge`: the meeting point (the frontier k shared, x=390) lies beyond our graph (it
    ends at x=180, the merged map has no nodes there): a bridge is grown to it, so at the next
    decision a node within reach of the point exists and the robot heads for it, not for the end
    of its graph where it would "wait" 200 cells away."""
    from ir2swarm.belief import FREE
    from ir2swarm.planners.ir2 import disk_mask
    from ir2swarm.sim import TeammateRecord

    b = corridor_belief(known_to=399)
    b.observe(np.arange(9, 18), np.full(9, 399), np.ones(9, bool))
    p = make_planner("ir2", 0, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "handover_bridge": bridge})
    rec = TeammateRecord(np.array([110, 13]), 5, 0, {"heading": None, "frontier": [[390, 13]]})
    first = p.prepare(RobotView(0, 2, 5, np.array([100, 13]), b, {1: rec}, [], distance=50.0))
    assert first.graph.xy[:, 0].max() < 200 and p._handed[1]["point"] == (390, 13)
    nxt = p.prepare(RobotView(0, 2, 6, np.array([100, 13]), b, {1: rec}, [], distance=60.0))
    gap = np.hypot(*(nxt.graph.xy - np.array([390, 13])).T).min()
    assert (gap <= 0.5 * p.graph.params.node_spacing * 4) == bridge
    goal = nxt.graph.xy[nxt.obs.neighbor_indices[nxt.handover_slot]]
    assert goal[0] > 100  # on its way either way
    # the bridge target: free cells of the disk only
    free = b.grid == FREE
    m = disk_mask(free, (390, 13), 3.0)
    assert m.any() and not (m & ~free).any() and np.hypot(*(np.argwhere(m)[:, ::-1] - [390, 13]).T).max() <= 3.0


def test_ir2_spread_pushes_a_robot_off_the_linked_lower_id_teammate_it_stands_next_to():
    """Linked robots see one merged graph, and the network followed the robot ahead (session 17).
    `spread` lowers the logits of slots near a linked lower-id teammate within spread_near; only
    the higher id gives way, an unlinked or distant teammate changes nothing, 0 turns it off."""
    b = corridor_belief(length=200, known_to=100, close_left=False)  # frontier at both ends
    here, mate = np.array([50, 13]), np.array([44, 13])

    def prep_of(robot_id, spread=1.0, connected=(0, 1), mate_xy=mate):
        p = make_planner("ir2", robot_id, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "spread": spread})
        other = 1 - robot_id
        rec = {other: TeammateRecord(np.array(mate_xy), 1, 0, {})}
        v = RobotView(robot_id, 2, 1, here.copy(), b, rec, [m for m in connected if m != robot_id])
        return p, p.prepare(v)

    p, prep = prep_of(1)
    pen = prep.spread_penalty
    nodes = prep.obs.neighbor_indices
    open_ = np.flatnonzero(prep.obs.neighbor_mask)
    d = np.hypot(*(prep.graph.xy[nodes[open_]] - mate).T)
    assert pen is not None and pen[open_].max() > 0
    assert np.all(np.diff(pen[open_][np.argsort(d)]) <= 1e-9)  # nearer the teammate, larger
    assert np.allclose(pen[open_], np.clip(1 - d / 30.0, 0, None))
    assert np.all(pen[~prep.obs.neighbor_mask] == 0)
    logits = p.allowed(torch.zeros(len(nodes)), prep)
    assert prep.graph.xy[nodes[int(torch.argmax(logits))], 0] > here[0]  # away from the teammate
    assert prep_of(0)[1].spread_penalty is None  # the lower id keeps its way
    assert prep_of(1, connected=(1,))[1].spread_penalty is None  # not linked: its pose is old news
    assert prep_of(1, mate_xy=(20, 13))[1].spread_penalty is None  # not next to us
    assert prep_of(1, spread=0.0)[1].spread_penalty is None


def test_ir2_spread_by_heading_pushes_a_robot_off_the_way_its_linked_lower_id_teammate_heads():
    """`spread_mode: heading` scores each slot by how far its move points the way the teammate
    heads (its shared heading, else its position): spread * max(0, cos). Here the teammate stands
    west of us and heads east, so the east slots are pushed (the "near" mode would push the west
    ones, nearer the teammate), west ones not at all; an unknown mode is a ConfigError."""
    from ir2swarm.config import ConfigError

    b = corridor_belief(length=200, known_to=100, close_left=False)  # frontier at both ends
    here, mate = np.array([50, 13]), np.array([44, 13])

    def prep_of(heading):
        p = make_planner("ir2", 1, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "spread": 2.0,
                                               "spread_near": 30.0, "spread_mode": "heading"})
        rec = {0: TeammateRecord(mate.copy(), 1, 0, {"heading": heading})}
        return p, p.prepare(RobotView(1, 2, 1, here.copy(), b, rec, [0]))

    p, prep = prep_of([95, 13])
    nodes, open_ = prep.obs.neighbor_indices, np.flatnonzero(prep.obs.neighbor_mask)
    dx = prep.graph.xy[nodes[open_], 0] - here[0]
    pen = prep.spread_penalty[open_]
    assert (dx > 0).any() and (dx < 0).any()
    assert np.all(pen[dx < 0] == 0) and np.all(pen[dx > 0] > 1.5)  # along the corridor: cos ~ 1
    logits = p.allowed(torch.zeros(len(nodes)), prep)[open_]
    assert logits[dx > 0].max() < logits[dx < 0].min()  # the other way wins
    _, prep = prep_of(None)  # no heading shared: its position, west of us, is the way it heads
    pen = prep.spread_penalty[open_]
    assert np.all(pen[dx > 0] == 0) and np.all(pen[dx < 0] > 1.5)
    with pytest.raises(ConfigError):
        make_planner("ir2", 1, 2, b.shape, {"checkpoint": "unused", "spread_mode": "far"})


def test_ir2_unpack_sends_a_robot_next_to_a_linked_lower_id_teammate_to_its_own_viewpoint():
    """Linked robots on one node see one merged graph and a greedy policy sends them the same way
    (corridor map 73 of eval seed 2: four robots on one cell for 60 steps). `unpack` drives the
    higher id to the viewpoint the team's allocation gives it, and on there for up to N decisions
    after it has left the teammate (with `unpack_after` N, once it has stood there N decisions in a
    row); the lower id, an unlinked or distant teammate and 0 change nothing."""
    b = corridor_belief(length=300, known_to=200, close_left=False)  # frontier at both ends only

    def planner(robot_id, unpack=30, after=1):
        return make_planner("ir2", robot_id, 2, b.shape, {"checkpoint": "unused", "map_surplus": "off", "unpack": unpack,
                                                          "unpack_after": after})

    def prep_of(p, here, mate_xy, step=1, connected=(0, 1)):
        rec = {1 - p.robot_id: TeammateRecord(np.array(mate_xy), step, 0, {})}
        return p.prepare(RobotView(p.robot_id, 2, step, np.array(here), b, rec, [m for m in connected if m != p.robot_id]))

    def heading_x(prep):  # the unpack slot's node's x, or None
        slot = prep.unpack_slot
        return None if slot < 0 else prep.graph.xy[prep.obs.neighbor_indices[slot], 0]

    p = planner(1)
    prep = prep_of(p, (100, 13), (106, 13))
    assert heading_x(prep) < 100  # the teammate, east of us, is given the east end: we take the west
    assert p.closed_slots(prep) == [s for s in np.flatnonzero(prep.obs.neighbor_mask) if s != prep.unpack_slot]
    assert heading_x(prep_of(planner(1), (106, 13), (100, 13))) > 106  # and the other way round
    assert heading_x(prep_of(p, (85, 13), (106, 13), step=2)) < 85  # 21 cells off it: still on the way
    assert prep_of(p, (85, 13), (106, 13), step=40).unpack_slot == -1  # held for 30 decisions at most
    assert prep_of(planner(0), (106, 13), (100, 13)).unpack_slot == -1  # the lower id keeps its way
    assert prep_of(planner(1), (100, 13), (106, 13), connected=(1,)).unpack_slot == -1  # not linked
    assert prep_of(planner(1), (100, 13), (130, 13)).unpack_slot == -1  # not next to us
    assert prep_of(planner(1, unpack=0), (100, 13), (106, 13)).unpack_slot == -1
    late = planner(1, after=3)  # only after three decisions in a row next to it
    assert [prep_of(late, (100, 13), (106, 13), step=t).unpack_slot >= 0 for t in (1, 2, 3)] == [False, False, True]


def test_ir2_late_stretch_drives_short_moves_on_to_max_hop_only_from_its_step():
    """`late_stretch`: from that step on, a move shorter than max_hop (and at least half a spacing)
    ends max_hop cells out along the same line where that segment is known free; before that step,
    and with it off, the move is the policy's own."""
    b = corridor_belief(known_to=200)

    def planner(late):
        p = make_planner("ir2", 0, 2, b.shape, {"map_surplus": "off", "late_stretch": late})
        p.prepare(RobotView(0, 2, 1, np.array([100, 13]), b, {}, []))
        return p

    p = planner(50)
    hop = p.max_hop
    assert 0.5 * p.graph.params.node_spacing <= 8 < hop
    assert p.stretched((100, 13), (108, 13)) == (100 + round(hop), 13)  # on along the corridor
    assert p.stretched((100, 13), (92, 13)) == (100 - round(hop), 13)
    assert p.stretched((100, 13), (102, 13)) == (102, 13)  # too short to read a direction from
    assert p.stretched((195, 13), (199, 13)) == (199, 13)  # past x=199 is unknown
    assert p.stretched((100, 13), (105, 16)) == (105, 16)  # the line leaves the corridor
    # whole decisions: the same robot, map and a short move's slot at step 49 and 50, and off
    def act(late, step):
        q = make_planner("ir2", 0, 2, b.shape, {"map_surplus": "off", "late_stretch": late})
        v = view(b, (100, 13), step=step)
        prep = q.prepare(v)
        xy = prep.obs.node_xy[np.maximum(prep.obs.neighbor_indices, 0)]
        length = np.hypot(xy[:, 0] - 100, xy[:, 1] - 13)
        short = (prep.obs.neighbor_indices >= 0) & (length >= 0.5 * q.graph.params.node_spacing) & (length < hop - 1)
        short &= np.abs(xy[:, 1] - 13) <= 1  # along the corridor
        assert short.any()
        return q.act(v, prep, int(np.flatnonzero(short)[0])).target

    assert act(0, 60) == act(50, 49)
    assert np.hypot(act(0, 60)[0] - 100, act(0, 60)[1] - 13) < hop - 1
    assert act(50, 50) == p.stretched((100, 13), act(0, 60)) != act(0, 60)
    with pytest.raises(Exception, match="late_stretch"):
        make_planner("ir2", 0, 2, b.shape, {"late_stretch": -1})


def test_ir2_opening_drives_every_robot_to_its_allocated_viewpoint_for_the_first_steps():
    """`opening`: before that step every robot, the lower id too and with nobody next to it, takes
    the slot toward the viewpoint the team's allocation gives it; from that step on, and with it
    off, the policy decides."""
    b = corridor_belief(length=300, known_to=200, close_left=False)  # frontier at both ends only

    def prep_of(robot_id, here, mate_xy, step=1, opening=10):
        p = make_planner("ir2", robot_id, 2, b.shape, {"map_surplus": "off", "opening": opening})
        rec = {1 - robot_id: TeammateRecord(np.array(mate_xy), step, 0, {})}
        return p.prepare(RobotView(robot_id, 2, step, np.array(here), b, rec, [1 - robot_id]))

    def heading_x(prep):
        slot = prep.unpack_slot
        return None if slot < 0 else prep.graph.xy[prep.obs.neighbor_indices[slot], 0]

    assert heading_x(prep_of(1, (100, 13), (140, 13))) < 100  # the teammate east of us has the east end
    assert heading_x(prep_of(0, (140, 13), (100, 13))) > 140  # the lower id is sent too
    assert heading_x(prep_of(0, (100, 13), (140, 13), step=9)) < 100
    assert prep_of(0, (100, 13), (140, 13), step=10).unpack_slot == -1  # the opening is over
    assert prep_of(1, (100, 13), (140, 13), opening=0).unpack_slot == -1
    with pytest.raises(Exception, match="opening"):
        make_planner("ir2", 0, 2, b.shape, {"opening": -1})


def test_ir2_tether_closes_the_moves_that_would_leave_every_linked_teammates_sight_only_early():
    """`tether`: before that step a robot that sees a linked teammate (within tether_radius, line
    of sight through known free cells) may not take a slot whose node sees none; a robot already
    out of sight, a later step and the knob off change nothing."""
    b = corridor_belief(length=300, known_to=200, close_left=False)

    def prep_of(mate_xy, step=1, tether=10, here=(100, 13)):
        p = make_planner("ir2", 1, 2, b.shape, {"map_surplus": "off", "tether": tether, "tether_radius": 40.0,
                                                "spread": 0.0})
        rec = {0: TeammateRecord(np.array(mate_xy), step, 0, {})}
        return p, p.prepare(RobotView(1, 2, step, np.array(here), b, rec, [0]))

    p, prep = prep_of((65, 13))
    xy = {int(s): prep.obs.node_xy[prep.obs.neighbor_indices[s]] for s in np.flatnonzero(prep.obs.neighbor_mask)}
    far = {s for s, q in xy.items() if s > 0 and np.hypot(*(q - (65, 13))) > 40}
    assert any(xy[s][0] > 100 for s in far) and any(xy[s][0] < 100 for s in far)  # east, and beyond it west
    assert set(prep.tether_closed) == far and len(far) < len(xy) - 1
    assert far <= set(p.closed_slots(prep))
    assert prep_of((65, 13), step=10)[1].tether_closed == ()  # the tether is over
    assert prep_of((65, 13), tether=0)[1].tether_closed == ()
    assert prep_of((65, 5))[1].tether_closed == ()  # behind the wall: out of sight already
    assert prep_of((30, 13))[1].tether_closed == ()  # too far already
    with pytest.raises(Exception, match="tether"):
        make_planner("ir2", 0, 2, b.shape, {"tether": -1})
