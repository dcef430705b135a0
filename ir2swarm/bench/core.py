"""`ir2swarm bench core`: the core's hot paths against naive references timed in the same run.

Scenario: a 1000x1000 generated complex map, 5 robots, paper sensor range (80 cells). The naive
references do what a straightforward implementation does: per-cell Python line of sight, full-map
numpy passes for belief updates and frontiers, a Python loop over line samples for path loss, and
whole-grid copies for map sharing.
"""

from __future__ import annotations

import json
import statistics
import time
from typing import Callable

import cv2
import msgpack
import numpy as np

from ir2swarm.belief import FREE, OCCUPIED, UNKNOWN, Belief
from ir2swarm.comms import make_model
from ir2swarm.config import CommsConfig, SimConfig
from ir2swarm.maps import generate
from ir2swarm.sensing import reference_visible
from ir2swarm.sim import Simulator

TARGETS_MS = {"scan_update": 1.0, "merge_full": 1.0, "links_8": 1.0, "sim_step_5": 10.0}
TARGET_DELTA_BYTES = 2048


def _time(fn: Callable[[], object], repeat: int, warmup: int = 1) -> float:
    """Median wall time of `fn` in milliseconds."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples)


def _frontier_full(grid: np.ndarray) -> np.ndarray:
    unknown = cv2.dilate((grid == UNKNOWN).astype(np.uint8), np.ones((3, 3), np.uint8))
    return (grid == FREE) & unknown.astype(bool)


def _greedy_targets(sim: Simulator, rng: np.random.Generator, hop: int = 12) -> list:
    """Cheap exploration driver for the scenario (planning is not what this bench measures)."""
    targets = []
    for r in sim.robots:
        fr = r.belief.frontier_cells()
        if len(fr) == 0:
            targets.append(None)
            continue
        d = np.hypot(*(fr - r.position).T)
        goal = fr[int(np.argmin(d + rng.random(len(d)) * 30))]
        step = goal - r.position
        n = max(1.0, float(np.hypot(*step)))
        targets.append(np.rint(r.position + step * min(1.0, hop / n)).astype(int))
    return targets


class _NaiveSimulator(Simulator):
    """Same simulator, but map sharing copies whole grids and recomputes frontiers on the full map."""

    def _sync_component(self, members):
        union = np.maximum.reduce([self.robots[m].belief.grid for m in members])
        for m in members:
            b = self.robots[m].belief
            b.grid = union.copy()
            b.frontier = _frontier_full(b.grid)
            b.free_cells = int((b.grid == FREE).sum())
        return int(union.size) * len(members)


def run_core_bench(json_path: str | None = None, seed: int = 0, steps: int = 60, echo=print) -> dict:
    gt = generate("complex", seed)
    rng = np.random.default_rng(seed)
    results: dict[str, dict] = {}

    def report(key: str, fast: float, naive: float, unit: str = "ms", target: float | None = None):
        ok = None if target is None else fast <= target
        results[key] = {"value": fast, "naive": naive, "ratio": naive / fast if fast else float("inf"),
                        "unit": unit, "target": target, "meets_target": ok}
        flag = "" if target is None else ("  OK" if ok else "  MISSED")
        echo(f"{key:<14} {fast:10.3f} {unit:<5} naive {naive:10.3f} {unit:<5} ratio {naive / fast:8.1f}x"
             f"   target <= {target} {unit}{flag}")

    # -- a 5-robot run to get realistic beliefs, deltas and step timings ----------------------
    sim = Simulator(SimConfig(n_robots=5, max_steps=10_000), CommsConfig())
    sim.reset(gt, seed=seed)
    step_ms, delta_bytes, naive_delta_bytes = [], [], []
    for _ in range(steps):
        targets = _greedy_targets(sim, rng)
        v0 = sim.robots[0].belief.version
        t0 = time.perf_counter()
        sim.step(targets)
        step_ms.append((time.perf_counter() - t0) * 1e3)
        delta = sim.robots[0].belief.delta_since(v0)
        if len(delta):
            delta_bytes.append(len(delta.to_bytes()))
            naive_delta_bytes.append(len(msgpack.packb({"i": delta.indices.tolist(), "v": delta.values.tolist()})))

    naive_sim = _NaiveSimulator(SimConfig(n_robots=5, max_steps=10_000), CommsConfig())
    naive_sim.reset(gt, seed=seed)
    naive_step_ms = []
    rng_naive = np.random.default_rng(seed)
    for _ in range(min(steps, 15)):
        targets = _greedy_targets(naive_sim, rng_naive)
        t0 = time.perf_counter()
        naive_sim.step(targets)
        naive_step_ms.append((time.perf_counter() - t0) * 1e3)

    # -- one scan + belief update ----------------------------------------------------------------
    robot = sim.robots[0]
    pos = robot.position.copy()
    belief = Belief(gt.shape)

    def fast_scan():
        rows, cols, occ = sim.lidar.scan(pos)
        belief.observe(rows, cols, occ)

    naive_grid = np.zeros(gt.shape, np.uint8)

    def naive_scan():
        seen = reference_visible(gt.free, pos, sim.cfg.sensor_range)
        naive_grid[seen & gt.free] = np.maximum(naive_grid[seen & gt.free], FREE)
        naive_grid[seen & ~gt.free] = OCCUPIED
        _frontier_full(naive_grid)

    report("scan_update", _time(fast_scan, 200), _time(naive_scan, 1, warmup=0), target=TARGETS_MS["scan_update"])

    # -- merging two full beliefs ------------------------------------------------------------------
    # robot 0's belief against one made elsewhere on the map: most known cells differ
    a_src, b_src = sim.robots[0].belief, Belief(gt.shape)
    free_xy = np.argwhere(gt.free)[:, ::-1]
    for xy in free_xy[rng.choice(len(free_xy), 40, replace=False)]:
        b_src.observe(*sim.lidar.scan(xy))
    pair = {}

    def setup_pair():
        pair["a"], pair["b"] = a_src.copy(), b_src.copy()

    def fast_merge():
        pair["a"].merge(pair["b"])

    def naive_merge():
        a, b = pair["a"], pair["b"]
        grid = np.where((a.grid == OCCUPIED) | (b.grid == OCCUPIED), OCCUPIED,
                        np.where((a.grid == FREE) | (b.grid == FREE), FREE, UNKNOWN)).astype(np.uint8)
        a.grid, a.frontier, a.free_cells = grid, _frontier_full(grid), int((grid == FREE).sum())

    fast_samples, naive_samples = [], []
    for _ in range(30):
        setup_pair()
        t0 = time.perf_counter()
        fast_merge()
        fast_samples.append((time.perf_counter() - t0) * 1e3)
        setup_pair()
        t0 = time.perf_counter()
        naive_merge()
        naive_samples.append((time.perf_counter() - t0) * 1e3)
    report("merge_full", statistics.median(fast_samples), statistics.median(naive_samples), target=TARGETS_MS["merge_full"])

    # -- signal-strength connectivity for 8 robots ------------------------------------------------
    model = make_model("signal")
    model.resample(rng)
    free_cells = np.argwhere(gt.free)[:, ::-1]
    positions = free_cells[rng.choice(len(free_cells), 8, replace=False)].astype(float)
    report("links_8", _time(lambda: model.links(gt.free, positions), 200),
           _time(lambda: model.naive_links(gt.free, positions), 3), target=TARGETS_MS["links_8"])

    # -- delta size and whole step ----------------------------------------------------------------
    report("delta_bytes", float(statistics.median(delta_bytes)), float(statistics.median(naive_delta_bytes)),
           unit="B", target=TARGET_DELTA_BYTES)
    report("sim_step_5", statistics.median(step_ms), statistics.median(naive_step_ms), target=TARGETS_MS["sim_step_5"])
    results["scenario"] = {"map": gt.name, "shape": list(gt.shape), "robots": 5, "steps": steps,
                           "explored_after": [round(r.belief.explored_fraction(gt.free_count), 4) for r in sim.robots]}
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results
