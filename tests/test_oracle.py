"""`pursuit-oracle`, the privileged teacher: it reads the team's merged frontier, discounts what
others have explored, behaves as pursuit without that input, and no robot process may run it."""

import argparse

import numpy as np
import pytest

from ir2swarm.belief import frontier_of
from ir2swarm.config import CommsConfig, Config, ConfigError, SimConfig
from ir2swarm.eval.episode import run_episode, views
from ir2swarm.maps import generate
from ir2swarm.planners import PRIVILEGED, ROBOT_PLANNERS, make_planner
from ir2swarm.sim import Simulator

GRAPH = {"node_spacing": 8, "local_half": 40, "utility_range": 35.0}


def tiny_config(**comms) -> Config:
    return Config(sim=SimConfig(n_robots=3, max_steps=150, sensor_range=40),
                  comms=CommsConfig(model="proximity", range=comms.get("range", 60.0)), graph=dict(GRAPH))


def test_privileged_views_carry_the_frontier_of_the_merged_team_map():
    gt = generate("hybrid", 3, width=200, height=200)
    sim = Simulator(SimConfig(n_robots=3, sensor_range=40), CommsConfig(model="proximity", range=10.0))
    info = sim.reset(gt, seed=4)
    for _ in range(6):  # spread out a little, out of range of each other
        info = sim.step([(int(r.position[0]) + 8 * (i - 1), int(r.position[1]) + 8) for i, r in enumerate(sim.robots)],
                        [{} for _ in sim.robots])
    fair, priv = views(sim, info), views(sim, info, privileged=True)
    assert all(v.team_frontier is None for v in fair)
    merged = np.maximum.reduce([r.belief.grid for r in sim.robots])
    for v in priv:
        assert np.array_equal(v.team_frontier, frontier_of(merged))
    # the merged frontier is no superset of a robot's own: what a teammate saw is not frontier
    assert any((v.belief.frontier & ~v.team_frontier).any() for v in priv)


def test_viewpoints_explored_by_the_team_are_discounted_and_pursuit_without_the_oracle():
    shape = (200, 200)
    p = make_planner("pursuit-oracle", 0, 2, shape, {"oracle_radius": 30.0, "oracle_discount": 0.1})
    vxy = np.array([[20, 20], [150, 150], [100, 40]])
    team = np.zeros(shape, bool)
    team[150, 160] = True  # team frontier 10 cells from the second viewpoint only
    view = argparse.Namespace(team_frontier=team)
    assert p.viewpoint_weights(view, vxy).tolist() == [0.1, 1.0, 0.1]
    assert p.viewpoint_weights(argparse.Namespace(team_frontier=None), vxy).tolist() == [1.0, 1.0, 1.0]
    moved = np.zeros(shape, bool)
    moved[40, 100] = True  # the next step's frontier (a new array): near the third viewpoint only
    assert p.viewpoint_weights(argparse.Namespace(team_frontier=moved), vxy).tolist() == [0.1, 0.1, 1.0]
    with pytest.raises(ConfigError, match="planner.oracle_radiu"):
        make_planner("pursuit-oracle", 0, 2, shape, {"oracle_radiu": 3.0})


def test_the_oracle_is_pursuit_while_the_team_is_in_contact_and_finishes_when_split():
    gt = generate("hybrid", 5, width=200, height=200)
    # always connected: the merged frontier is every robot's own, nothing is discounted
    together = tiny_config(range=1000.0)
    assert run_episode(gt, "pursuit-oracle", together, seed=1)["distance"] == run_episode(gt, "pursuit", together, seed=1)["distance"]
    # split: it still completes every robot's own map (discounted viewpoints stay reachable goals)
    split = tiny_config(range=30.0)
    oracle, plain = run_episode(gt, "pursuit-oracle", split, seed=2), run_episode(gt, "pursuit", split, seed=2)
    assert oracle["success"] and min(oracle["explored"]) >= 99.0
    assert oracle["distance"] != plain["distance"]  # the oracle input made a difference


def test_robot_processes_refuse_privileged_planners():
    assert "pursuit-oracle" in PRIVILEGED and "pursuit-oracle" not in ROBOT_PLANNERS
    from ir2swarm.runtime.launch import launch_command

    from ir2swarm.planners import check_robot_planner

    with pytest.raises(ConfigError, match="--planner: 'pursuit-oracle' reads the whole team's merged map"):
        launch_command(argparse.Namespace(planner="pursuit-oracle"))
    with pytest.raises(ConfigError, match="planner.name: unknown planner 'pursuit-orakel'"):
        check_robot_planner("pursuit-orakel", "planner.name")
    check_robot_planner("pursuit")  # fine
