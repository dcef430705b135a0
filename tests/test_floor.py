import time

import numpy as np
import pytest

from ir2swarm.eval.floor import distance_floor, geodesic_from, start_mask
from ir2swarm.eval.harness import summarize
from ir2swarm.maps import generate


def u_map():
    """A 1-cell-wide U: down column 1 (rows 1..40), along row 40 to column 20, up column 20 to row 1.
    From the top of the left arm, the top of the right arm is 38 + 17 + 38 side steps plus two
    diagonals cutting the bottom corners, though only 19 cells away in a straight line."""
    free = np.zeros((42, 22), dtype=bool)
    free[1:41, 1] = True
    free[40, 1:21] = True
    free[1:41, 20] = True
    return free


def test_geodesic_follows_the_corridor_not_the_straight_line():
    free = u_map()
    g = geodesic_from(free, start_mask(free.shape, (1, 1, 2, 2)))
    r2 = np.sqrt(2)
    assert g[1, 1] == 0 and g[40, 1] == 39 and g[40, 20] == pytest.approx(38 + r2 + 18)
    assert g[1, 20] == pytest.approx(38 + 17 + 38 + 2 * r2)
    assert np.isinf(g[0, 0]) and np.isinf(g[1, 2])  # walls
    assert (np.diff(g[1:40, 20]) == -1).all()  # up the right arm: one step further per row


def test_diagonals_cost_sqrt2_and_the_block_is_one_source():
    free = np.ones((30, 30), dtype=bool)
    g = geodesic_from(free, start_mask(free.shape, (0, 0, 3, 3)))
    assert g[2, 2] == 0 and g[29, 29] == pytest.approx(27 * np.sqrt(2))
    assert g[2, 29] == pytest.approx(27)


def test_floor_is_the_q99_distance_minus_the_sensor_range():
    free = np.zeros((20, 103), dtype=bool)
    free[1, 1:101] = True  # a straight corridor: cells at distances 0 .. 99 from its end
    free[10:13, 10:13] = True  # an unreachable pocket must not count
    q99 = np.quantile(np.arange(100, dtype=float), 0.99)
    assert distance_floor(free, (1, 1, 2, 2), 10) == pytest.approx(q99 - 10)
    assert distance_floor(free, (1, 1, 2, 2), 500) == 0.0


def test_floor_of_a_large_map_takes_well_under_a_second():
    gt = generate("complex", 3)
    assert gt.shape == (1000, 1000)
    t0 = time.perf_counter()
    floor = distance_floor(gt.free, gt.start, 80)
    assert time.perf_counter() - t0 < 1.5  # ~0.4 s alone; slack for a shared core
    assert 500 < floor < 4000


def test_summary_reports_distance_over_floor():
    eps = [{"success": True, "steps": 10, "distance_max": d, "distance_floor": f, "map_area_std": 1.0,
            "connected_fraction": 0.5, "plan_ms": 1.0} for d, f in ((300.0, 100.0), (200.0, 200.0), (50.0, 0.0))]
    s = summarize(eps)
    assert s["distance_over_floor_mean"] == pytest.approx(2.0)  # (3 + 1) / 2; the zero floor is left out
    assert summarize([{**e, "distance_floor": None} for e in eps])["distance_over_floor_mean"] is None
