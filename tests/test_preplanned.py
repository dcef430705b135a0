"""`preplanned`: agreements (proposal, adoption, staleness), the rendezvous choice, timing, waiting."""

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ir2swarm.config import CommsConfig, Config, ConfigError, SimConfig
from ir2swarm.eval.episode import exchange, run_episode, views
from ir2swarm.maps import generate
from ir2swarm.planners import make_planner
from ir2swarm.planners.preplanned import (DEFAULTS, PreplannedPlanner, agreement_key, choose_rendezvous,
                                          hop_depth, newest_agreement, rendezvous_costs)
from ir2swarm.sim import Simulator, TeammateRecord


# the paper preset scaled to 200 px maps is a lattice every 4 cells: slow, and no more telling
GRAPH = {"node_spacing": 8, "local_half": 40}


def tiny_config(n_robots=3, max_steps=150, **planner) -> Config:
    return Config(sim=SimConfig(n_robots=n_robots, max_steps=max_steps, sensor_range=40),
                  comms=CommsConfig(model="proximity", range=60.0), planner=planner, graph=dict(GRAPH))


def tiny_map(seed=3):
    return generate("hybrid", seed, width=200, height=200)


def run(gt, cfg, seed, steps=None, groups=None):
    """run_episode's loop, keeping the planners (and every robot's view) for inspection; `groups`,
    a list, gets robot 0's connected group (itself included) as it decided, per step."""
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=seed)
    n = len(sim.robots)
    planners = [make_planner("preplanned", i, n, gt.shape, cfg.planner, np.random.default_rng(i), graph=cfg.graph)
                for i in range(n)]
    trace = []  # per step, per robot: (position when deciding, agreement and phase after deciding)
    while not (info.done or info.truncated) and (steps is None or info.step < steps):
        exchange(planners, info)
        vs = views(sim, info)
        if groups is not None:
            groups.append(set(vs[0].connected) | {0})
        ds = [p.decide(v) for p, v in zip(planners, vs)]
        trace.append([(tuple(int(c) for c in r.position), p.agreement, p.phase) for r, p in zip(sim.robots, planners)])
        info = sim.step([d.target for d in ds], [d.intent for d in ds])
    return info, planners, trace


def agreement(epoch, proposer=0, members=(0, 1), deadline=50, point=(10, 10)):
    return {"epoch": epoch, "proposer": proposer, "members": list(members), "deadline": deadline,
            "point": list(point), "goals": []}


# -- whole episodes ---------------------------------------------------------------------------------
def test_finishes_a_tiny_map_with_several_rendezvous():
    cfg = tiny_config(max_steps=300, budget=8)  # (8-step rounds with 12-cell hops: many rounds)
    info, planners, _ = run(tiny_map(), cfg, seed=1)
    assert info.done and not info.truncated
    assert all(e >= 0.99 for e in info.explored)
    # it got there through agreements, all robots ending on the same one
    assert planners[0].agreement["epoch"] >= 2
    assert len({agreement_key(p.agreement) for p in planners}) == 1
    # and the registered entry point runs it too
    r = run_episode(tiny_map(), "preplanned", cfg, seed=1)
    assert r["success"] and r["steps"] == info.step


def test_everybody_adopts_the_lowest_id_proposal_at_the_start():
    _, planners, trace = run(tiny_map(), tiny_config(), seed=1, steps=2)
    first = trace[0][0][1]
    assert first["proposer"] == 0 and first["epoch"] == 0 and first["members"] == [0, 1, 2]
    assert [a for _, a, _ in trace[0][1:]] == [None, None]  # the others heard nothing yet at step 0
    assert all(agreement_key(a) == agreement_key(first) for _, a, _ in trace[1])
    assert first["deadline"] == DEFAULTS["budget"]


def test_robots_leave_exploration_in_time_to_be_at_the_point_by_the_deadline():
    margin = DEFAULTS["travel_margin"]
    cfg = tiny_config(budget=10)
    cfg.comms.range = 15.0  # meeting needs the robots at the point: nobody talks across rooms
    arrivals = departures = 0
    for seed in (1, 2):
        _, planners, trace = run(tiny_map(5), cfg, seed)
        for robot, p in enumerate(planners):
            for step, _, (why, hops, deadline) in [e for e in p.log if e[1] == "depart"]:
                # in time, with `margin` steps to spare; a robot that runs out of goals it could
                # explore and still be back leaves early ("no goal"), else as late as it can. One
                # step of slack: a move (max_hop) can end mid-edge, and the allocated goal's time
                # was counted on the proposer's graph, where the route may split into one hop less
                assert step + hops + margin <= deadline + 1 or step == 0, (seed, robot, step, why, hops, deadline)
                if why == "deadline":
                    assert deadline <= step + hops + margin <= deadline + 1, (seed, robot, step, hops, deadline)
                departures += 1
            # every agreement it held: at the point by the deadline, unless the meeting came earlier
            tol = 1.5 * p.graph.params.node_spacing
            held: dict = {}
            for step, row in enumerate(trace):
                pos, a, _ = row[robot]
                if a is None:
                    continue
                h = held.setdefault(agreement_key(a), {"a": a, "last": step, "arrived": None})
                h["last"] = step
                if h["arrived"] is None and np.hypot(pos[0] - a["point"][0], pos[1] - a["point"][1]) <= tol:
                    h["arrived"] = step
            for h in held.values():
                a = h["a"]
                if h["last"] == len(trace) - 1:
                    continue  # the episode ended first
                # superseded before the deadline (everybody was back early), or there by then
                on_time = h["arrived"] is not None and h["arrived"] <= a["deadline"]
                assert on_time or h["last"] < a["deadline"], (seed, robot, a, h)
                arrivals += on_time
    assert departures >= 6 and arrivals >= 6


def test_replan_on_contact_agrees_anew_only_after_the_team_parted_and_met_again():
    # a team that stays together has nothing to meet about: re-agreeing every step (as before
    # session 27) held the proposer still every other step
    cfg = tiny_config(max_steps=300, budget=40, replan_on_contact=True)
    groups: list[set] = []
    info, planners, _ = run(tiny_map(), cfg, seed=1, groups=groups)
    assert info.done
    proposals = [(step, deadline) for step, what, (_, members, _, deadline) in
                 [e for e in planners[0].log if e[1] == "propose"] if members == (0, 1, 2)]
    assert len(proposals) >= 2 and proposals[0][0] == 0
    assert proposals[1][0] > 1  # not right after the first, with the whole team still together
    for (s0, deadline), (s1, _) in zip(proposals, proposals[1:]):
        if s1 < deadline:  # early, on contact: somebody was away in between
            assert any(g != {0, 1, 2} for g in groups[s0 + 1:s1]), (s0, s1)


def test_bounded_wait_ends_and_the_present_robots_agree_without_the_missing_one():
    max_wait = 3
    cfg = tiny_config(n_robots=3, max_wait=max_wait, budget=6)
    gt = tiny_map()
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=1)
    planners = [PreplannedPlanner(i, 3, gt.shape, cfg.planner, graph=cfg.graph) for i in range(3)]
    frozen = None
    for _ in range(60):
        exchange(planners, info)
        vs = views(sim, info)
        if sim.step_count > 0:
            # robot 2 stays behind, out of contact: it never answers, never moves
            frozen = frozen or TeammateRecord(sim.robots[2].position.copy(), 0, 0, {})
            for v in vs[:2]:
                v.connected = [t for t in v.connected if t != 2]
                v.teammates = {**v.teammates, 2: frozen}
        ds = [p.decide(v) for p, v in zip(planners[:2], vs[:2])]
        info = sim.step([d.target for d in ds] + [None], [d.intent for d in ds] + [{}])
        if planners[1].agreement is not None and planners[1].agreement["epoch"] >= 1:
            break
    log = planners[0].log
    proposals = [e for e in log if e[1] == "propose"]
    (step0, _, (key0, members0, _, deadline0)), (step1, _, (key1, members1, _, deadline1)) = proposals[:2]
    assert step0 == 0 and members0 == (0, 1, 2) and deadline0 >= cfg.planner["budget"]
    # robot 0 was back and waiting at the deadline, for max_wait steps, then gave up on robot 2
    assert any(e[1] == "depart" and e[0] < deadline0 for e in log)
    timeouts = [e for e in log if e[1] == "timeout"]
    assert timeouts[0] == (deadline0 + max_wait, "timeout", (2,))
    # nothing agreed while waiting; then the robots present agree among themselves
    assert step1 == deadline0 + max_wait and key1[0] == key0[0] + 1 and members1 == (0, 1)
    assert deadline1 >= step1 + cfg.planner["budget"]
    assert planners[1].agreement["epoch"] == 1 and planners[1].agreement["members"] == [0, 1]


def test_stale_agreements_are_ignored_and_newer_ones_adopted():
    own = agreement(3)
    recs = {1: TeammateRecord(np.array([0, 0]), 5, 0, {"agreement": agreement(2, members=(0, 1, 2))}),
            2: TeammateRecord(np.array([0, 0]), 9, 0, {"agreement": agreement(3, proposer=0, members=(0,))})}
    assert newest_agreement(own, recs) is own  # older epoch, or same epoch with fewer members
    newer = agreement(4, proposer=1)
    recs[1] = TeammateRecord(np.array([0, 0]), 1, 0, {"agreement": newer})  # heard long ago: epoch still wins
    assert newest_agreement(own, recs) is newer
    assert agreement_key(agreement(4, proposer=1)) > agreement_key(agreement(4, proposer=2))

    # the same through decide(): robot 1 holds epoch 3 and hears epoch 2, then epoch 4
    cfg = tiny_config(n_robots=2)
    gt = tiny_map()
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=1)
    p = PreplannedPlanner(1, 2, gt.shape, {}, graph=cfg.graph)
    start = tuple(int(c) for c in sim.robots[1].position)
    p.agreement = agreement(3, members=(0, 1), deadline=100, point=start)
    view = views(sim, info)[1]
    stale = agreement(2, deadline=5, point=(1, 1))
    view.teammates = {0: TeammateRecord(sim.robots[0].position, 0, 0, {"agreement": stale})}
    d = p.decide(view)
    assert p.agreement["epoch"] == 3 and d.intent["agreement"]["epoch"] == 3
    view.teammates = {0: TeammateRecord(sim.robots[0].position, 0, 0, {"agreement": agreement(4, point=start)})}
    d = p.decide(view)
    assert p.agreement["epoch"] == 4 and d.intent["agreement"]["epoch"] == 4


@pytest.mark.parametrize("heard_by", [(), (1,), (1, 2)])
def test_a_proposal_nobody_heard_is_taken_back(heard_by):
    # robot 0 proposes at a contact with robots 1 and 2 that may end with that step's moves: the
    # robots linked to it after them heard it. Nobody did: robot 0 keeps epoch 3 (and meets them
    # at its point). Somebody did: it stands, and the other member adopts it when it hears of it
    cfg = tiny_config(n_robots=3)
    gt = tiny_map()
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=1)
    p = PreplannedPlanner(0, 3, gt.shape, {}, graph=cfg.graph)
    old = agreement(3, members=(0, 1, 2), deadline=0, point=tuple(int(c) for c in sim.robots[1].position))
    p.agreement, p.phase = dict(old), "meet"
    waiting = {t: TeammateRecord(sim.robots[t].position, 0, 0, {"agreement": old, "phase": "meet"}) for t in (1, 2)}

    def decide(connected):
        view = views(sim, info)[0]
        view.connected, view.teammates = list(connected), dict(waiting)
        return p.decide(view)

    d = decide([1, 2])
    key = agreement_key(p.agreement)
    assert key == (4, 3, 0) and d.target is None  # proposed, holding still to be heard
    d = decide(heard_by)
    if heard_by:
        assert agreement_key(p.agreement) == key and not [e for e in p.log if e[1] == "unheard"]
    else:
        assert p.agreement == old and p.phase == "meet" and d.intent["agreement"]["epoch"] == 3
        assert [e[2] for e in p.log if e[1] == "unheard"] == [key]


# -- the rendezvous choice ------------------------------------------------------------------------
def graph(n, edges):
    r, c, w = zip(*edges)
    return csr_matrix((list(w) + list(w), (list(r) + list(c), list(c) + list(r))), shape=(n, n))


def test_rendezvous_minimises_weighted_travel_on_a_hand_built_graph():
    # a U-shaped corridor 0-1-2-3-4 (lengths 10) plus a spur 2-5 (length 1): the goals sit at
    # both tips and at 5; in the plane node 5 might be anywhere, only path lengths count
    adj = graph(6, [(0, 1, 10.0), (1, 2, 10.0), (2, 3, 10.0), (3, 4, 10.0), (2, 5, 1.0)])
    everything = np.arange(6)
    point, cost = choose_rendezvous(adj, [0, 4, 5], everything, np.array([], int), np.array([]), 0.0)
    assert point == 2  # the path median: 20 + 20 + 1
    assert cost[2] == pytest.approx(41 / 3) and cost.argmin() == 2
    # restricted to candidates, the best candidate wins
    point, _ = choose_rendezvous(adj, [0, 4, 5], np.array([0, 3, 4]), np.array([], int), np.array([]), 0.0)
    assert point == 3  # 30 + 10 + 11 beats 0 + 40 + 21
    # the frontier mass pulls the point: all weight on a heavy centre at 4 and a light one at 0
    point, cost = choose_rendezvous(adj, [0, 4, 5], everything, np.array([4, 0]), np.array([3.0, 1.0]), 1.0)
    assert point == 4
    # half and half: cost = 0.5 * mean goal distance + 0.5 * weighted centre distance, brute force
    full = dijkstra(adj, directed=False)
    want = 0.5 * full[[0, 4, 5]].mean(0) + 0.5 * (0.75 * full[4] + 0.25 * full[0])
    point, cost = choose_rendezvous(adj, [0, 4, 5], everything, np.array([4, 0]), np.array([3.0, 1.0]), 0.5)
    assert np.allclose(cost, want) and point == int(np.argmin(want))
    # unreachable nodes never win
    adj2 = graph(7, [(0, 1, 10.0), (1, 2, 10.0), (2, 3, 10.0), (3, 4, 10.0), (2, 5, 1.0), (6, 6, 0.0)])
    assert not np.isfinite(rendezvous_costs(dijkstra(adj2, indices=[0, 4]), np.zeros((0, 7)), np.array([]), 0.0)[6])


def test_the_proposed_point_is_the_least_cost_global_node_of_the_proposers_graph():
    cfg = tiny_config(frontier_weight=0.5)
    gt = tiny_map()
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=4)
    planners = [PreplannedPlanner(i, 3, gt.shape, cfg.planner, graph=cfg.graph) for i in range(3)]
    exchange(planners, info)
    p = planners[0]
    p.decide(views(sim, info)[0])
    a = p.agreement
    g = p.graph.combined
    goals = [int(g.index_of(p.graph.node_id(xy[1:]))) for xy in a["goals"]]
    assert len(goals) == 3 and min(goals) >= 0
    starts = [g.nearest(r.position) for r in sim.robots]
    reach = np.isfinite(dijkstra(g.adjacency, directed=False, indices=starts)).all(0)
    cand = np.flatnonzero(g.is_global & reach)
    centres = np.asarray(g.centres)
    d_goals = dijkstra(g.adjacency, directed=False, indices=goals)
    cost = rendezvous_costs(d_goals, dijkstra(g.adjacency, directed=False, indices=centres),
                            g.utility[centres].astype(float), 0.5)
    best = cand[np.argmin(cost[cand])]
    assert a["point"] == [int(g.xy[best, 0]), int(g.xy[best, 1])]


# -- helpers and knobs ------------------------------------------------------------------------------
def test_hop_depth_counts_edges_along_the_predecessor_tree():
    adj = graph(6, [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (1, 4, 5.0)])
    _, pred = dijkstra(adj, directed=False, indices=0, return_predecessors=True)
    assert hop_depth(pred, 0).tolist() == [0, 1, 2, 3, 2, np.inf]


def test_knobs_are_checked():
    with pytest.raises(ConfigError, match="planner.budjet"):
        PreplannedPlanner(0, 2, (50, 50), {"budjet": 5})
    with pytest.raises(ConfigError, match="planner.budget"):
        PreplannedPlanner(0, 2, (50, 50), {"budget": 2.5})
    assert PreplannedPlanner(0, 2, (50, 50), {"claim_radius": 30}).knobs["claim_radius"] == 30.0
