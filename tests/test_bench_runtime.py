"""`ir2swarm bench runtime` pieces: the per-tick overhead arithmetic, the round trip and the memory
probes (fast; no timing is asserted)."""

import os

import pytest

from ir2swarm.bench import runtime as bench


def test_overhead_is_wall_minus_sim_minus_the_slowest_plan_after_warmup():
    world = {"tick_trace": [[900.0, 5.0, 1.0], [500.0, 5.0, 1.0],  # warm-up ticks: left out
                            [40.0, 4.0, 2.0], [60.0, 6.0, 3.0], [50.0, 5.0, 2.5]]}
    robots = [  # [tick, plan ms, plan cpu ms, obs -> decision ms, its cpu ms]
        {"plan_trace": [[0, 800.0, 1, 850.0, 1], [1, 400.0, 1, 450, 1], [2, 20.0, 18.0, 30.0, 22.0],
                        [3, 10.0, 9.0, 40.0, 12.0], [4, 12.0, 10.0, 30.0, 13.0]]},
        {"plan_trace": [[2, 25.0, 20.0, 33.0, 23.0], [3, 30.0, 25.0, 45.0, 28.0]]},  # robot 1 missed tick 4
    ]
    fig = bench.tick_figures(world, robots)
    assert fig["ticks"] == 3
    # overheads per tick: 40-4-25 = 11, 60-6-30 = 24, 50-5-12 = 33
    assert fig["overhead_ms_median"] == pytest.approx(24.0)
    assert fig["plan_max_ms_median"] == pytest.approx(25.0)
    # world side: wall - sim - slowest span: 40-4-33 = 3, 60-6-45 = 9, 50-5-30 = 15
    assert fig["world_side_ms_median"] == pytest.approx(9.0)
    # robot side: slowest span - slowest plan: 8, 15, 18
    assert fig["robot_side_ms_median"] == pytest.approx(15.0)
    # robot CPU beyond planning, median robot: (4+3)/2, (3+3)/2, 3
    assert fig["robot_cpu_ms_median"] == pytest.approx(3.0)
    assert fig["all_ticks_s"] == pytest.approx(1.55)


def test_older_plan_traces_still_give_the_overhead():
    world = {"tick_trace": [[1.0, 0.0, 0.0]] * 2 + [[30.0, 3.0, 1.0]]}
    fig = bench.tick_figures(world, [{"plan_trace": [[2, 7.0]]}])
    assert fig["overhead_ms_median"] == pytest.approx(20.0) and fig["world_side_ms_median"] is None


def test_round_trip_through_a_router_and_an_echo_process():
    rtt = bench.measure_round_trip(count=20)
    assert rtt["raw_lost"] == 0 and 0 < rtt["raw_ms_median"] <= rtt["raw_ms_p95"]
    assert 0 < rtt["inbox_ms_median"] <= rtt["inbox_ms_p95"]


def test_peak_resident_set_of_this_process():
    import psutil

    hwm = bench._vm_hwm(os.getpid())
    assert hwm is not None and hwm >= psutil.Process().memory_info().rss * 0.5
    assert bench._vm_hwm(2**31 - 1) is None  # no such process


def test_bad_arguments_are_refused_before_anything_starts():
    with pytest.raises(ValueError, match="--robots"):
        bench.run_runtime_bench(robots=[0])
    with pytest.raises(ValueError, match="--planner"):
        bench.run_runtime_bench(robots=[4], planner="nope")
