"""The `allocated` input: pursuit's greedy allocation run from one robot's observation inputs."""

from dataclasses import dataclass, field

import numpy as np

from ir2swarm.allocation import allocated_path
from ir2swarm.graph.combined import CombinedGraph
from ir2swarm.observation import FEATURES, ObservationParams, build_observation

P = ObservationParams()
W = 200


@dataclass
class Mate:
    position: tuple | None
    step: int = 10
    explored_cells: int = 0
    intent: dict = field(default_factory=dict)


def chain(utility_at=(0, 9)) -> CombinedGraph:
    """Ten nodes on a line, x = 10, 30, ..., 190 (y = 10); frontier seen from the given nodes."""
    xs = np.arange(10, 200, 20)
    ids = 10 * W + xs
    utility = np.zeros(len(xs), np.int32)
    utility[list(utility_at)] = 5
    edges = np.stack([ids[:-1], ids[1:]], axis=1)
    flags = np.ones(len(xs), bool)
    return CombinedGraph.build((21, W), ids, utility, flags, flags, edges, k=5, centre_radius=1.0,
                               min_centre_utility=10**6)


def marked(g, robot_id, teammates, linked, current, own_goal=None, visited=(), step=10):
    out = allocated_path(g, current, teammates, linked, robot_id, own_goal, step, np.asarray(visited, np.int64), P)
    return g.xy[out > 0, 0].tolist()


def test_linked_robots_split_the_two_ends_and_each_marks_its_own_way():
    g = chain()
    # robot 0 on x=90, robot 1 on x=110, in contact: each is 80 cells from its nearer end
    mates_of_0 = {1: Mate((110, 10))}
    mates_of_1 = {0: Mate((90, 10))}
    assert marked(g, 0, mates_of_0, [1], current=4) == [10, 30, 50, 70]
    assert marked(g, 1, mates_of_1, [0], current=5) == [130, 150, 170, 190]
    # alone, robot 1 would take the nearer end as well; linked to nobody it still does
    assert marked(g, 1, mates_of_1, [], current=5) == [130, 150, 170, 190]


def test_a_fresh_claim_of_an_absent_teammate_sends_the_robot_the_other_way():
    g = chain()
    here = 3  # x=70: the west end is 60 cells away, the east end 120
    assert marked(g, 0, {}, [], current=here) == [10, 30, 50]
    claim = {1: Mate((500, 500), step=10, intent={"heading": [10, 10]})}
    assert marked(g, 0, claim, [], current=here, step=20) == [90, 110, 130, 150, 170, 190]
    # heard too long ago to count (alloc_claim_max_age)
    assert marked(g, 0, claim, [], current=here, step=10 + P.alloc_claim_max_age + 1) == [10, 30, 50]


def test_a_viewpoint_the_robot_decided_on_before_is_not_worth_going_back_to():
    g = chain()
    assert marked(g, 0, {}, [], current=3, visited=[g.ids[0]]) == [90, 110, 130, 150, 170, 190]


def test_nothing_marked_without_utility_and_the_current_node_when_it_is_the_viewpoint():
    assert marked(chain(utility_at=()), 0, {}, [], current=4) == []
    assert marked(chain(utility_at=(4,)), 0, {}, [], current=4) == [90]


def test_build_observation_fills_the_column_only_when_told_who_is_linked():
    from ir2swarm.graph import GraphParams, HierarchicalGraph
    from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN

    h, w = 21, 201
    grid = np.full((h, w), OCCUPIED, np.uint8)
    grid[8:13, 1:200] = FREE
    grid[8:13, 171:] = UNKNOWN
    frontier = np.zeros((h, w), bool)
    frontier[8:13, 170] = True
    g = HierarchicalGraph((h, w), GraphParams(node_spacing=20, k_neighbors=5, local_half=200, frontier_pool=1,
                                              utility_range=45, prune_every=0, merge_every=0))
    g.update(grid, frontier, (10, 10), {})
    col = FEATURES.index("allocated")
    without = build_observation(g, (10, 10), {}, 1000, (), robot_id=0, step=3)
    assert not without.features[:, col].any()
    # alone: left 0 unless alloc_alone
    alone = build_observation(g, (10, 10), {}, 1000, (), robot_id=0, step=3, linked=[])
    assert not alone.features[:, col].any()
    obs = build_observation(g, (10, 10), {}, 1000, (), ObservationParams(alloc_alone=True), robot_id=0, step=3,
                            linked=[])
    on = obs.node_xy[obs.features[:, col] > 0, 0]
    # the way east to the nodes that see the frontier, not the node the robot stands on
    assert len(on) and on.min() > 10 and (np.diff(np.sort(on)) == 20).all()
    assert obs.features[obs.neighbor_indices[1], col] == 1.0
    # in contact with a teammate standing behind it: the robot still takes the way east
    mate = {1: Mate((30, 10))}
    g.update(grid, frontier, (10, 10), {1: (30, 10)})
    linked = build_observation(g, (10, 10), mate, 1000, (), robot_id=0, step=3, linked=[1])
    assert linked.features[linked.neighbor_indices[1], col] == 1.0


def test_the_ir2_planner_works_the_allocation_out_only_for_a_model_that_reads_it(monkeypatch):
    import dataclasses

    import torch

    from ir2swarm.config import load_config
    from ir2swarm.maps import GroundTruth
    from ir2swarm.policy import PolicyNet, net_config, network
    from ir2swarm.train.env import SwarmEnv

    free = np.zeros((60, 80), bool)
    free[5:55, 5:75] = True
    gt = GroundTruth(free, (8, 8, 14, 14), name="box")
    cfg = load_config(None, {"sim": {"max_steps": 10, "sensor_range": 20}})
    col = FEATURES.index("allocated")
    monkeypatch.setitem(network.PRESETS, "tiny-13", dataclasses.replace(net_config("tiny"), n_features=13))
    marked = {}
    for preset in ("tiny", "tiny-13"):
        torch.manual_seed(0)
        env = SwarmEnv(cfg, policy=PolicyNet(net_config(preset)))
        preps = env.reset(gt, 2, seed=3)  # the two robots start linked, with frontier all around
        marked[preset] = [bool(p.obs.features[:, col].any()) for p in preps if p is not None]
    assert marked["tiny"] == [False, False]
    assert marked["tiny-13"] == [True, True]
