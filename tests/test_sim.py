import numpy as np
import pytest

from conftest import bfs_frontier_target
from ir2swarm.config import CommsConfig, SimConfig
from ir2swarm.maps import GroundTruth, generate
from ir2swarm.sim import Simulator


def run(sim, max_steps=400):
    info = None
    for _ in range(max_steps):
        targets = [bfs_frontier_target(r.belief, r.position) for r in sim.robots]
        info = sim.step(targets)
        if info.done or info.truncated:
            break
    return info


def test_simulator_completes_a_small_map_with_a_trivial_planner():
    gt = generate("hybrid", 3, width=200, height=200)
    sim = Simulator(SimConfig(n_robots=3, max_steps=300, sensor_range=40), CommsConfig(model="proximity", range=40))
    info = sim.reset(gt, seed=1)
    assert all(gt.start[0] <= r.position[0] < gt.start[2] and gt.start[1] <= r.position[1] < gt.start[3] for r in sim.robots)
    info = run(sim)
    assert info.done and not info.truncated
    assert all(e >= 0.99 for e in info.explored)
    for r in sim.robots:
        assert r.distance > 0 and r.collisions == 0
        # a belief never claims a cell the ground truth contradicts
        assert not ((r.belief.grid == 1) & ~gt.free).any()
        assert not ((r.belief.grid == 2) & gt.free).any()


def test_motion_is_collision_checked_and_path_length_accumulates(strip):
    sim = Simulator(SimConfig(n_robots=1, sensor_range=10), CommsConfig(model="proximity", range=5))
    sim.reset(strip, seed=0)
    sim.set_position(0, (5, 5))
    sim.step([(9, 5)])
    assert tuple(sim.robots[0].position) == (9, 5) and sim.robots[0].distance == pytest.approx(4.0)
    sim.step([(40, 5)])  # straight through the inner wall at x=30: stops before it
    assert tuple(sim.robots[0].position) == (29, 5)
    assert sim.robots[0].distance == pytest.approx(24.0) and sim.robots[0].collisions == 1
    with pytest.raises(ValueError, match="not a free cell"):
        sim.set_position(0, (30, 5))


def test_connected_robots_share_maps_and_relay_through_a_middle_robot(strip):
    sim = Simulator(SimConfig(n_robots=3, sensor_range=6), CommsConfig(model="proximity", range=12))
    sim.reset(strip, seed=0)
    for i, x in enumerate((5, 15, 25)):
        sim.set_position(i, (x, 10))
    info = sim.step([None, None, None])
    assert info.components == [[0, 1, 2]] and not info.links[0, 2]
    grids = [r.belief.grid for r in sim.robots]
    assert np.array_equal(grids[0], grids[2])  # 0 and 2 are not linked but share through 1
    assert (grids[0][10, 3:28] > 0).all()
    # robot 2 leaves; 0 and 1 keep exploring; 2's map falls behind and then catches up on return
    sim.set_position(2, (50, 10))
    sim.step([None, None, None])
    sim.set_position(0, (7, 4))
    info = sim.step([None, None, None])
    assert [2] in info.components
    assert not np.array_equal(sim.robots[0].belief.grid, sim.robots[2].belief.grid)
    assert sim.robots[2].teammates[0].step == 1  # its last word on robot 0
    sim.set_position(2, (25, 10))
    sim.step([None, None, None])
    assert np.array_equal(sim.robots[0].belief.grid, sim.robots[2].belief.grid)
    assert sim.robots[2].teammates[0].step == sim.step_count


def test_information_hopping_passes_on_the_freshest_record(strip):
    sim = Simulator(SimConfig(n_robots=3, sensor_range=6), CommsConfig(model="proximity", range=8))
    sim.reset(strip, seed=0)
    for i, x in enumerate((5, 12, 50)):
        sim.set_position(i, (x, 10))
    sim.step([None] * 3)  # 0-1 together, 2 alone
    sim.set_position(0, (5, 3))
    sim.set_position(1, (45, 10))  # 1 leaves 0 and meets 2
    sim.step([None] * 3)
    rec = sim.robots[2].teammates[0]
    assert rec.step == 1 and tuple(rec.position) == (5, 10)  # heard of 0 through 1 (second hand)
    # 2 also got 0's map (carried by 1)
    assert sim.robots[2].belief.grid[10, 5] == 1


def test_delta_sync_equals_the_union_of_beliefs():
    gt = generate("hybrid", 5, width=200, height=200)
    sim = Simulator(SimConfig(n_robots=4, sensor_range=30), CommsConfig(model="proximity", range=35))
    sim.reset(gt, seed=2)
    for _ in range(25):
        before = [r.belief.grid.copy() for r in sim.robots]
        info = sim.step([bfs_frontier_target(r.belief, r.position) for r in sim.robots])
        for comp in info.components:
            union = np.maximum.reduce([sim.robots[m].belief.grid for m in comp])
            for m in comp:
                assert np.array_equal(sim.robots[m].belief.grid, union)
                assert (sim.robots[m].belief.grid >= before[m]).all()


@pytest.mark.parametrize("impair", [dict(loss=0.3), dict(latency_ticks=2), dict(bandwidth_bytes_per_tick=300)])
def test_impaired_links_still_converge(strip, impair):
    sim = Simulator(SimConfig(n_robots=2, sensor_range=8), CommsConfig(model="proximity", range=30, **impair))
    sim.reset(strip, seed=4)
    sim.set_position(0, (5, 3))
    sim.set_position(1, (20, 17))
    sent = 0
    for _ in range(12):
        sent += sim.step([None, None]).bytes_sent
    assert sent > 0
    assert np.array_equal(sim.robots[0].belief.grid, sim.robots[1].belief.grid)


def test_external_scan_and_positions_drive_the_same_state(strip):
    sim = Simulator(SimConfig(n_robots=1, sensor_range=5))
    sim.reset(strip, seed=0)
    before = sim.robots[0].belief.free_cells
    assert sim.apply_scan(0, [3, 3], [50, 51], [False, True]) == 2
    assert sim.robots[0].belief.free_cells == before + 1
    with pytest.raises(ValueError):
        sim.step([None, None])


def test_reset_is_deterministic_for_a_seed():
    gt = generate("hybrid", 1)
    a = Simulator().reset(gt, seed=7)
    pa = Simulator()
    pa.reset(gt, seed=7)
    pb = Simulator()
    pb.reset(gt, seed=7)
    assert np.array_equal(pa.positions(), pb.positions())
    assert a.explored == pytest.approx(Simulator().reset(gt, seed=7).explored)


def test_motion_agrees_with_the_line_of_sight_rule_of_graph_edges():
    from ir2swarm.geometry import segments_clear

    rng = np.random.default_rng(3)
    free = rng.random((40, 40)) > 0.25
    free[0, :] = free[:, 0] = True
    gt = GroundTruth(free, (0, 0, 2, 2), "noise")
    sim = Simulator(SimConfig(n_robots=1, sensor_range=5), CommsConfig(model="proximity", range=5))
    sim.reset(gt, seed=0)
    cells = np.argwhere(free)[:, ::-1]
    for _ in range(300):
        a, b = cells[rng.integers(len(cells), size=2)]
        end = sim.segment_end(a, b)
        if segments_clear(free, a[None], b[None])[0]:
            assert tuple(end) == tuple(b)  # a clear edge is driven to the end, whatever its ties
        else:
            assert free[end[1], end[0]] and segments_clear(free, a[None], end[None])[0]
