"""`ir2swarm bench plan`: per-decision cost of the graph + observation, incremental vs full rebuild.

Scenario: a 1000x1000 generated complex map, 5 robots with the paper's sensor range, each driven
by a greedy policy over its own observation (best visible utility among its action set, else the
nearest frontier centre), sharing maps (simulator) and global graphs (merge) while linked, for a
whole paper-complex episode (384 steps, or until the map is explored). Every decision of robot 0
is timed: graph update (merges included) + observation, from its first step, when the graph is
young and grows fastest, to the last. Each is also made by a twin graph that rebuilds every cache
first (the reference). Timed on one core: the process is pinned to one CPU and OpenCV runs
single-threaded.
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


def run_plan_bench(json_path: str | None = None, seed: int = 0, steps: int = 384, echo=print) -> dict:
    """Run the scenario on one core (process pinned, OpenCV single-threaded) and report."""
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cv_threads = cv2.getNumThreads()
    try:
        if cpus:
            os.sched_setaffinity(0, {min(cpus)})
        cv2.setNumThreads(1)
        return _run(json_path, seed, steps, echo)
    finally:
        cv2.setNumThreads(cv_threads)
        if cpus:
            os.sched_setaffinity(0, cpus)


def _run(json_path, seed, steps, echo) -> dict:
    gt = generate("complex", seed)
    rng = np.random.default_rng(seed)
    sim = Simulator(SimConfig(n_robots=5, max_steps=steps), CommsConfig())
    info = sim.reset(gt, seed=seed)
    params = GraphParams.for_map(gt.shape)
    graphs = [HierarchicalGraph(gt.shape, params) for _ in sim.robots]
    seen_version = [0] * len(sim.robots)  # belief version each graph last absorbed
    merged = [[0] * len(sim.robots) for _ in sim.robots]  # global-graph version of j that i merged
    visited = [set() for _ in sim.robots]
    fast, naive, update_ms, obs_ms, cpu, nodes = [], [], [], [], [], []

    while not (info.done or info.truncated):
        targets = []
        for r, g in zip(sim.robots, graphs):
            b = r.belief
            cells = b.delta_since(seen_version[r.id]).indices
            seen_version[r.id] = b.version
            teammates = {k: rec.position for k, rec in r.teammates.items()}
            twin = copy.deepcopy(g) if r.id == 0 else None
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
            if twin is not None:
                nodes.append(len(obs.node_ids))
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
        "decision_p95_ms": {"value": float(np.percentile(fast, 95)), "naive": float(np.percentile(naive, 95)),
                            "max": max(fast), "naive_max": max(naive), "unit": "ms"},
        "decision_cpu_ms": {"value": statistics.median(cpu), "unit": "ms",
                            "note": "thread CPU time: robust to other processes sharing the core"},
        "update_ms": {"value": statistics.median(update_ms), "unit": "ms"},
        "observation_ms": {"value": statistics.median(obs_ms), "unit": "ms"},
        "scenario": {"map": gt.name, "shape": list(gt.shape), "robots": len(sim.robots), "max_steps": steps,
                     "steps": info.step, "done": bool(info.done), "decisions_timed": len(fast),
                     "nodes": {"median": statistics.median(nodes), "max": max(nodes), "last": nodes[-1]},
                     "global_nodes": len(graphs[0].globals),
                     "explored": round(sim.robots[0].belief.explored_fraction(gt.free_count), 4)},
    }
    echo(f"decision (update + observation) median {med:7.2f} ms   full rebuild {ref:7.2f} ms   "
         f"ratio {ref / med:5.1f}x   target <= {TARGET_MS} ms  {'OK' if med <= TARGET_MS else 'MISSED'}")
    p95 = results["decision_p95_ms"]
    echo(f"  p95 {p95['value']:.2f} ms (rebuild {p95['naive']:.2f} ms), max {p95['max']:.2f} ms; "
         f"update {results['update_ms']['value']:.2f} ms, observation {results['observation_ms']['value']:.2f} ms")
    echo(f"  CPU time of the same decisions: median {results['decision_cpu_ms']['value']:.2f} ms")
    sc = results["scenario"]
    echo(f"  every decision of robot 0 over the episode ({sc['decisions_timed']} of {sc['steps']} steps, "
         f"{'map explored' if sc['done'] else 'step budget spent'}): graph nodes median {sc['nodes']['median']:.0f}, "
         f"max {sc['nodes']['max']}; at the end {sc['nodes']['last']} ({sc['global_nodes']} global), "
         f"explored {sc['explored']:.1%}")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


if __name__ == "__main__":
    run_plan_bench()
