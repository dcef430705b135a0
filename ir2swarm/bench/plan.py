"""`ir2swarm bench plan`: per-decision cost of the graph + observation, incremental vs full rebuild.

Scenario: a 1000x1000 generated complex map, 5 robots with the paper's sensor range, each driven
by a greedy policy over its own observation (best visible utility among its action set, else the
nearest frontier centre), sharing maps (simulator) and global graphs (merge) while linked. After
`warmup` steps, robot 0's decisions are timed: graph update (merges included) + observation. At
each timed step the same decision is also made by a twin graph that rebuilds every cache first.
Timed on one core: the process is pinned to one CPU and OpenCV runs single-threaded.
"""

from __future__ import annotations

import copy
import json
import os
import statistics
import time

import cv2
import numpy as np

from ir2swarm.config import CommsConfig, SimConfig
from ir2swarm.graph import GraphParams, HierarchicalGraph
from ir2swarm.maps import generate
from ir2swarm.observation import Observation, build_observation
from ir2swarm.sim import Simulator

TARGET_MS = 10.0


def _greedy_action(obs: Observation, graph: HierarchicalGraph, rng: np.random.Generator) -> np.ndarray:
    """Best unvisited utility in the action set, else the first hop toward the nearest unvisited
    frontier centre (planning quality is not what this bench measures; progress is)."""
    g = graph.combined
    unvisited = obs.features[:, 3] == 0
    actions = obs.neighbor_indices[obs.neighbor_mask][1:]
    if actions.size:
        utility = g.utility[actions] * unvisited[actions]
        if utility.max() > 0:
            return g.xy[actions[np.argmax(utility + rng.random(len(actions)))]]
    centres = g.centres[unvisited[g.centres]]
    if centres.size:
        dist, pred = g.dijkstra(obs.current_index)
        best = centres[np.argmin(dist[centres])]
        if np.isfinite(dist[best]):
            node = best
            while pred[node] != obs.current_index:
                node = pred[node]
            return g.xy[node]
    return g.xy[rng.choice(actions)] if actions.size else g.xy[obs.current_index]


def run_plan_bench(json_path: str | None = None, seed: int = 0, warmup: int = 100, measure: int = 40,
                   echo=print) -> dict:
    """Run the scenario on one core (process pinned, OpenCV single-threaded) and report."""
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cv_threads = cv2.getNumThreads()
    try:
        if cpus:
            os.sched_setaffinity(0, {min(cpus)})
        cv2.setNumThreads(1)
        return _run(json_path, seed, warmup, measure, echo)
    finally:
        cv2.setNumThreads(cv_threads)
        if cpus:
            os.sched_setaffinity(0, cpus)


def _run(json_path, seed, warmup, measure, echo) -> dict:
    gt = generate("complex", seed)
    rng = np.random.default_rng(seed)
    sim = Simulator(SimConfig(n_robots=5, max_steps=100_000), CommsConfig())
    info = sim.reset(gt, seed=seed)
    params = GraphParams.for_map(gt.shape)
    graphs = [HierarchicalGraph(gt.shape, params) for _ in sim.robots]
    seen_version = [0] * len(sim.robots)  # belief version each graph last absorbed
    merged = [[0] * len(sim.robots) for _ in sim.robots]  # global-graph version of j that i merged
    visited = [set() for _ in sim.robots]
    fast, naive, update_ms, obs_ms, every, cpu = [], [], [], [], [], []

    for step in range(warmup + measure):
        timed = step >= warmup
        targets = []
        for r, g in zip(sim.robots, graphs):
            b = r.belief
            cells = b.delta_since(seen_version[r.id]).indices
            seen_version[r.id] = b.version
            teammates = {k: rec.position for k, rec in r.teammates.items()}
            twin = copy.deepcopy(g) if timed and r.id == 0 else None
            linked = [j for comp in info.components if r.id in comp for j in comp
                      if j != r.id and graphs[j].version > merged[r.id][j]]
            # what linked teammates' global graphs gained since we last merged them (their send side)
            incoming = [graphs[j].export_global(since=merged[r.id][j]) for j in linked]
            c0, t0 = time.thread_time(), time.perf_counter()
            g.update(b.grid, b.frontier, r.position, teammates, changed_cells=cells, incoming=incoming)
            t1 = time.perf_counter()
            for j in linked:
                merged[r.id][j] = graphs[j].version
            visited[r.id].add(g.node_id(r.position))
            obs = build_observation(g, r.position, r.teammates, b.free_cells, visited[r.id])
            t2, c2 = time.perf_counter(), time.thread_time()
            if r.id == 0:
                every.append((t2 - t0) * 1e3)
            if twin is not None:
                fast.append((t2 - t0) * 1e3)
                cpu.append((c2 - c0) * 1e3)
                update_ms.append((t1 - t0) * 1e3)
                obs_ms.append((t2 - t1) * 1e3)
                t3 = time.perf_counter()
                twin.rebuild(b.grid, b.frontier)
                twin.update(b.grid, b.frontier, r.position, teammates, changed_cells=np.zeros(0, np.int64),
                            incoming=incoming)
                build_observation(twin, r.position, r.teammates, b.free_cells, visited[r.id])
                naive.append((time.perf_counter() - t3) * 1e3)
            targets.append(_greedy_action(obs, g, rng))
        info = sim.step(targets)

    med, ref = statistics.median(fast), statistics.median(naive)
    results = {
        "decision_ms": {"value": med, "naive": ref, "ratio": ref / med, "unit": "ms", "target": TARGET_MS,
                        "meets_target": med <= TARGET_MS},
        "decision_p90_ms": {"value": float(np.percentile(fast, 90)), "naive": float(np.percentile(naive, 90)),
                            "unit": "ms"},
        "decision_cpu_ms": {"value": statistics.median(cpu), "unit": "ms",
                            "note": "thread CPU time: robust to other processes sharing the core"},
        "decision_whole_run_ms": {"value": statistics.median(every), "p90": float(np.percentile(every, 90)),
                                  "max": max(every), "unit": "ms"},
        "update_ms": {"value": statistics.median(update_ms), "unit": "ms"},
        "observation_ms": {"value": statistics.median(obs_ms), "unit": "ms"},
        "scenario": {"map": gt.name, "shape": list(gt.shape), "robots": len(sim.robots), "warmup_steps": warmup,
                     "timed_steps": measure, "nodes": len(graphs[0].combined), "global_nodes": len(graphs[0].globals),
                     "explored": round(sim.robots[0].belief.explored_fraction(gt.free_count), 4)},
    }
    echo(f"decision (update + observation) median {med:7.2f} ms   full rebuild {ref:7.2f} ms   "
         f"ratio {ref / med:5.1f}x   target <= {TARGET_MS} ms  {'OK' if med <= TARGET_MS else 'MISSED'}")
    echo(f"  p90 {results['decision_p90_ms']['value']:.2f} ms (rebuild {results['decision_p90_ms']['naive']:.2f} ms); "
         f"update {results['update_ms']['value']:.2f} ms, observation {results['observation_ms']['value']:.2f} ms")
    echo(f"  CPU time of the same decisions: median {results['decision_cpu_ms']['value']:.2f} ms")
    w = results["decision_whole_run_ms"]
    echo(f"  whole run (steps 1-{warmup + measure}): median {w['value']:.2f} ms, p90 {w['p90']:.2f} ms, max {w['max']:.2f} ms")
    echo(f"  robot 0 after {warmup + measure} steps: {results['scenario']['nodes']} nodes "
         f"({results['scenario']['global_nodes']} global), explored {results['scenario']['explored']:.1%}")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


if __name__ == "__main__":
    run_plan_bench()
