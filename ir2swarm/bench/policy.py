"""`ir2swarm bench policy`: the cost of an IR2 decision, of a SAC update and of rollouts.

Decisions. Scenario: the paper's complex protocol (a 1000x1000 generated complex map, 5 robots,
384 steps, signal-strength comms) in `SwarmEnv`, each robot an `ir2` planner that keeps its own
graph (and swaps graphs with linked teammates) exactly as when it drives. The slots are chosen by
a greedy explorer over the same observation (best unvisited utility among the action slots, else
the first hop toward the nearest unvisited frontier centre), so the graph grows as in a real
exploration whatever the network's weights. Every decision of robot 0 is timed: graph upkeep (the
teammates' graphs it merges, `IR2Planner.prepare`: refresh, bridge, observation, network input) +
collate + forward + argmax, for each network preset.
The reference, timed on the same decision: a twin of the planner that rebuilds its graph from
scratch, and the forward pass at the authors' 400-node padding (the same network on the same
graph padded to 400 nodes). One core: the process is pinned to one CPU, torch and OpenCV run one
thread. Weights: models/ir2.pt where it holds that preset, else a seeded random network (timing
does not depend on the weights; the output says which).

Training. SAC updates/s at batch 128 (`SACLearner.update`, size-sorted micro-batches) on
transitions of a short SwarmEnv rollout on the same map, next to the same updates on the whole
batch padded to its largest graph; with `ray=True`, rollout decisions/s of 1 and 2 `Rollouts` Ray actors
(`num_cpus=1`, as `ir2swarm.train.trainer.RolloutPool` runs them) against the same rollouts run
in this process.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import statistics
import tempfile
import time

import cv2
import numpy as np
import torch

from ir2swarm.config import CommsConfig, Config, SimConfig
from ir2swarm.graph.combined import walk
from ir2swarm.maps import generate
from ir2swarm.planners.ir2 import IR2Planner
from ir2swarm.policy import ModelError, PolicyNet, collate, default_model_path, load_model, net_config
from ir2swarm.train.env import SwarmEnv

TARGET_FORWARD_MS = 10.0
TARGET_DECISION_MS = 20.0
TARGET_DECISION_P95_MS = 50.0
REFERENCE_PADDING = 400  # the authors pad every graph to this many nodes
PRESETS = ("paper", "small-12")  # the authors' network and the shipped model's (models/README.md)
SAC_BATCH = 128


class _Clock:
    """Robot 0's share of one observe(): graph merges and prepare, wall and thread CPU time."""

    def __init__(self):
        self.wall = self.cpu = 0.0
        self.payloads: list = []

    def add(self, w0: float, c0: float) -> None:
        self.wall += time.perf_counter() - w0
        self.cpu += time.thread_time() - c0


class _TimedPlanner(IR2Planner):
    """IR2Planner whose graph upkeep is timed (robot 0 only; behaviour unchanged)."""

    clock: _Clock

    def receive(self, sender, payload):
        w0, c0 = time.perf_counter(), time.thread_time()
        super().receive(sender, payload)
        self.clock.add(w0, c0)
        self.clock.payloads.append((sender, payload))

    def prepare(self, view, source=None):
        w0, c0 = time.perf_counter(), time.thread_time()
        out = super().prepare(view, source)
        self.clock.add(w0, c0)
        return out


class _TimedEnv(SwarmEnv):
    """SwarmEnv that times robot 0's upkeep and keeps a twin of its planner from before it."""

    copy_next = True  # keep a twin for the next decision (the reference is timed on it)

    def observe(self):
        p = self.students[0]
        p.__class__ = _TimedPlanner
        p.clock = _Clock()
        self.twin = None
        if self.copy_next:
            self.twin = copy.deepcopy(p)
            self.twin.__class__ = IR2Planner
        return super().observe()


def _explore_slot(prep, rng: np.random.Generator) -> int:
    """Greedy exploration over one observation (what drives the scenario, not what is measured)."""
    if prep is None:
        return 0
    obs, g = prep.obs, prep.graph
    slots = np.flatnonzero(obs.neighbor_mask)[1:]  # every real slot but stay
    nodes = obs.neighbor_indices[slots]
    unvisited = obs.features[:, 3] == 0
    if len(slots):
        utility = g.utility[nodes] * unvisited[nodes]
        if utility.max() > 0:
            return int(slots[np.argmax(utility + rng.random(len(slots)))])
    centres = g.centres[unvisited[g.centres]]
    if len(centres):
        dist, pred = g.dijkstra(obs.current_index)
        best = int(centres[np.argmin(dist[centres])])
        path = walk(pred, obs.current_index, best) if np.isfinite(dist[best]) else []
        hit = np.flatnonzero(obs.neighbor_indices == path[1]) if len(path) > 1 else []
        if len(hit):
            return int(hit[0])
    return int(rng.choice(slots)) if len(slots) else 0


def _pad(batch: dict, n: int) -> dict:
    """A collated batch padded to n nodes as `collate` pads (padded nodes see only themselves)."""
    b, m, f = batch["features"].shape
    if m >= n:
        return batch
    features = torch.zeros(b, n, f)
    features[:, :m] = batch["features"]
    adj = torch.eye(n, dtype=torch.bool).repeat(b, 1, 1)
    adj[:, :m, :m] = batch["adj"]
    node_mask = torch.zeros(b, n, dtype=torch.bool)
    node_mask[:, :m] = batch["node_mask"]
    return {**batch, "features": features, "adj": adj, "node_mask": node_mask}


def _network(preset: str, seed: int) -> tuple[PolicyNet, str]:
    """The shipped model where it is this preset, else a seeded random network of the preset."""
    path = default_model_path()
    cfg = net_config(preset)
    if path.is_file():
        try:
            policy, _ = load_model(path)
            if isinstance(policy, PolicyNet) and policy.cfg == cfg:
                return policy, str(path)
        except ModelError:
            pass
    torch.manual_seed(seed)
    return PolicyNet(cfg).eval(), f"random (torch seed {seed})"


def _shipped_ensemble() -> tuple[torch.nn.Module, str] | None:
    """The shipped model when it is an ensemble (timed as its own row: its forward is its members')."""
    from ir2swarm.policy import EnsemblePolicy

    path = default_model_path()
    try:
        policy, _ = load_model(path) if path.is_file() else (None, None)
    except ModelError:
        return None
    if not isinstance(policy, EnsemblePolicy):
        return None
    return policy, f"{path} ({len(policy.members)} members)"


def _stats(xs: list[float]) -> dict:
    return {"median": statistics.median(xs), "p95": float(np.percentile(xs, 95)), "max": max(xs)}


def paper_complex_config(steps: int = 384, robots: int = 5) -> Config:
    return Config(sim=SimConfig(n_robots=robots, max_steps=steps, sensor_range=80, done_fraction=0.99),
                  comms=CommsConfig(model="signal"))


def run_policy_bench(json_path: str | None = None, seed: int = 0, steps: int = 384, robots: int = 5,
                     presets=PRESETS, sac_updates: int = 3, use_ray: bool = False, reference_every: int = 4,
                     rollout_steps: int = 30, echo=print) -> dict:
    """Decision timing on one core (pinned, one thread), then SAC updates, then (optionally) Ray.
    reference_every: time the full-rebuild reference on every this many decisions (it costs ~5x a
    decision; the fast path is timed on all of them). rollout_steps: length of the rollout whose
    transitions the SAC updates train on."""
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cv_threads, torch_threads = cv2.getNumThreads(), torch.get_num_threads()
    results: dict = {}
    try:
        if cpus:
            os.sched_setaffinity(0, {min(cpus)})
        cv2.setNumThreads(1)
        torch.set_num_threads(1)
        results.update(_decisions(seed, steps, robots, presets, reference_every, echo))
        results.update(_sac(seed, presets, sac_updates, robots, rollout_steps, echo))
    finally:
        cv2.setNumThreads(cv_threads)
        if cpus:
            os.sched_setaffinity(0, cpus)  # the Ray workers inherit the driver's CPUs: give them all back
    if use_ray:
        results.update(_ray_rollouts(seed, echo))
    torch.set_num_threads(torch_threads)
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


def _decisions(seed, steps, robots, presets, reference_every, echo) -> dict:
    gt = generate("complex", seed)
    cfg = paper_complex_config(steps, robots)
    nets = {p: _network(p, seed) for p in presets}
    shipped = _shipped_ensemble()
    if shipped is not None:
        nets["ensemble"] = shipped
    env = _TimedEnv(cfg)
    rng = np.random.default_rng(seed)
    preps = env.reset(gt, robots, seed)
    n = env.n_robots
    upkeep, upkeep_cpu, rebuild, nodes, same = [], [], [], [], []
    t = {p: {k: [] for k in ("forward", "decision", "decision_cpu", "ref_forward", "ref_decision")} for p in nets}
    t_start = time.perf_counter()
    with torch.inference_mode():
        while True:
            prep, clock, twin, view = preps[0], env.students[0].clock, env.twin, env.views[0]
            if prep is not None:
                upkeep.append(clock.wall * 1e3)
                upkeep_cpu.append(clock.cpu * 1e3)
                nodes.append(prep.inputs.n_nodes)
                for p, (net, _) in nets.items():
                    w0, c0 = time.perf_counter(), time.thread_time()
                    batch = collate([prep.inputs])
                    w1 = time.perf_counter()
                    logits = net(batch)
                    w2 = time.perf_counter()
                    int(torch.argmax(logits[0]))
                    w3, c3 = time.perf_counter(), time.thread_time()
                    t[p]["forward"].append((w2 - w1) * 1e3)
                    t[p]["decision"].append(clock.wall * 1e3 + (w3 - w0) * 1e3)
                    t[p]["decision_cpu"].append(clock.cpu * 1e3 + (c3 - c0) * 1e3)
                if twin is not None:  # the reference: the same decision with a graph rebuilt from scratch
                    b = view.belief
                    w0 = time.perf_counter()
                    for sender, payload in clock.payloads:
                        twin.receive(sender, payload)
                    twin.graph.rebuild(b.grid, b.frontier)
                    twin._belief_version = b.version  # nothing left to fold in incrementally
                    ref = twin.prepare(view)
                    rebuild.append((time.perf_counter() - w0) * 1e3)
                    same.append(ref is not None and ref.inputs.n_nodes == prep.inputs.n_nodes)
                    for p, (net, _) in nets.items():
                        w0 = time.perf_counter()
                        batch = _pad(collate([ref.inputs]), REFERENCE_PADDING)
                        w1 = time.perf_counter()
                        logits = net(batch)
                        w2 = time.perf_counter()
                        int(torch.argmax(logits[0]))
                        t[p]["ref_forward"].append((w2 - w1) * 1e3)
                        t[p]["ref_decision"].append(rebuild[-1] + (time.perf_counter() - w0) * 1e3)
            res = env.step([_explore_slot(p, rng) for p in preps])
            if res.done or res.truncated:
                break
            env.copy_next = len(nodes) % reference_every == 0
            preps = env.observe()
    wall = time.perf_counter() - t_start
    info = env.metrics()
    scenario = {"map": gt.name, "shape": list(gt.shape), "robots": n, "max_steps": steps, "steps": info["steps"],
                "success": info["success"], "driver": "greedy explorer over the ir2 observation",
                "explored": [round(e, 2) for e in info["explored"]], "decisions_timed": len(nodes),
                "nodes": {"median": statistics.median(nodes), "max": max(nodes), "min": min(nodes), "last": nodes[-1]},
                "reference": f"graph rebuilt from scratch + forward padded to {REFERENCE_PADDING} nodes",
                "reference_every": reference_every, "references_timed": len(rebuild),
                "reference_same_nodes": sum(same) / len(same), "threads": torch.get_num_threads(), "wall_s": round(wall, 1)}
    out: dict = {"scenario": scenario,
                 "upkeep_ms": {**_stats(upkeep), "cpu_median": statistics.median(upkeep_cpu), "unit": "ms",
                               "reference": _stats(rebuild), "ratio": statistics.median(rebuild) / statistics.median(upkeep)}}
    echo(f"paper-complex episode: {gt.name}, {n} robots, {info['steps']} steps (greedy explorer; "
         f"robot 0 explored {info['explored'][0]:.0f}%), "
         f"{len(nodes)} decisions of robot 0; graph nodes median {scenario['nodes']['median']:.0f}, "
         f"max {scenario['nodes']['max']}; one core, {torch.get_num_threads()} torch thread")
    echo(f"{'figure (ms)':<34}{'median':>9}{'p95':>9}{'cpu med':>9}{'reference':>11}{'ratio':>8}{'target':>10}")
    u = out["upkeep_ms"]
    echo(f"{'graph + observation':<34}{u['median']:9.2f}{u['p95']:9.2f}{u['cpu_median']:9.2f}{u['reference']['median']:11.2f}"
         f"{u['ratio']:7.1f}x{'':>10}")
    for p, (net, source) in nets.items():
        fw, dec, rf, rd = (_stats(t[p][k]) for k in ("forward", "decision", "ref_forward", "ref_decision"))
        out[f"{p}_forward_ms"] = {"value": fw["median"], "p95": fw["p95"], "max": fw["max"], "unit": "ms",
                                  "reference": rf["median"], "reference_p95": rf["p95"], "ratio": rf["median"] / fw["median"],
                                  "target": TARGET_FORWARD_MS, "meets_target": fw["median"] <= TARGET_FORWARD_MS,
                                  "weights": source, "parameters": sum(x.numel() for x in net.parameters())}
        meets = dec["median"] <= TARGET_DECISION_MS and dec["p95"] <= TARGET_DECISION_P95_MS
        out[f"{p}_decision_ms"] = {"value": dec["median"], "p95": dec["p95"], "max": dec["max"], "unit": "ms",
                                   "cpu_median": statistics.median(t[p]["decision_cpu"]),
                                   "reference": rd["median"], "reference_p95": rd["p95"], "ratio": rd["median"] / dec["median"],
                                   "target": TARGET_DECISION_MS, "target_p95": TARGET_DECISION_P95_MS, "meets_target": meets}
        f, d = out[f"{p}_forward_ms"], out[f"{p}_decision_ms"]
        echo(f"{p + ' forward':<34}{fw['median']:9.2f}{fw['p95']:9.2f}{'':>9}{rf['median']:11.2f}{f['ratio']:7.1f}x"
             f"{'<= %g' % TARGET_FORWARD_MS:>10}  {'OK' if f['meets_target'] else 'MISSED'}")
        echo(f"{p + ' decision (graph+obs+forward)':<34}{dec['median']:9.2f}{dec['p95']:9.2f}{d['cpu_median']:9.2f}{rd['median']:11.2f}"
             f"{d['ratio']:7.1f}x{'<= %g/%g' % (TARGET_DECISION_MS, TARGET_DECISION_P95_MS):>10}  "
             f"{'OK' if meets else 'MISSED'}")
    for p, (net, source) in nets.items():
        echo(f"  {p}: {out[p + '_forward_ms']['parameters']:,} parameters, weights {source}")
    echo(f"  reference = {scenario['reference']}; it saw the same node count on "
         f"{scenario['reference_same_nodes']:.0%} of the decisions")
    return out


def _transitions(seed: int, robots: int, steps: int) -> list:
    """SAC transitions of a short rollout on the bench's complex map (small network, sampled actions)."""
    from ir2swarm.train.rollout import Rollouts

    spec = {"mode": "sac", "seed": seed, "n_robots": robots, "kind": "complex", "map_seed": seed, "max_steps": steps}
    return Rollouts(_train_config("small"), 0).run(spec)["transitions"]


def _train_config(preset: str) -> dict:
    from ir2swarm.train.config import TrainConfig

    cfg = TrainConfig(network=preset, workers=0)
    cfg.bc.teacher = ""  # sampled policy actions only: what SAC rollouts cost
    return dataclasses.asdict(cfg)


def _sac(seed: int, presets, n_updates: int, robots: int, steps: int, echo) -> dict:
    from ir2swarm.train.config import SACConfig
    from ir2swarm.train.sac import SACLearner

    out = {}
    items = _transitions(seed, robots, steps)  # the graphs do not depend on the network
    nodes = statistics.mean(t["obs"].n_nodes for t in items)
    for p in presets:
        timed = {}
        # the learner as configured (size-sorted micro-batches), then the whole batch padded to its
        # largest graph as the reference, on the same batches
        for name, micro in (("micro", SACConfig.micro_batch), ("whole", 0)):
            torch.manual_seed(seed)
            learner = SACLearner(PolicyNet(net_config(p)), SACConfig(batch=SAC_BATCH, micro_batch=micro),
                                 n_slots=len(items[0]["obs"].slots))
            batch_rng = np.random.default_rng(seed)
            learner.update([items[i] for i in batch_rng.integers(0, len(items), SAC_BATCH)])  # warm-up (allocator, first calls)
            times, cpu = [], []
            for _ in range(n_updates):
                batch = [items[i] for i in batch_rng.integers(0, len(items), SAC_BATCH)]
                t0, c0 = time.perf_counter(), time.thread_time()
                learner.update(batch)
                times.append(time.perf_counter() - t0)
                cpu.append(time.thread_time() - c0)
            timed[name] = (statistics.median(times), statistics.median(cpu))
        (med, med_cpu), (ref, ref_cpu) = timed["micro"], timed["whole"]
        out[f"{p}_sac_updates_per_s"] = {"value": 1.0 / med, "update_ms": med * 1e3, "update_cpu_ms": med_cpu * 1e3,
                                         "unit": "updates/s", "micro_batch": SACConfig.micro_batch,
                                         "reference_update_cpu_ms": ref_cpu * 1e3, "speedup_cpu": ref_cpu / med_cpu,
                                         "batch": SAC_BATCH, "updates_timed": n_updates, "transitions": len(items),
                                         "mean_nodes": round(nodes, 1)}
        echo(f"{p} SAC update, batch {SAC_BATCH} (mean {nodes:.0f} nodes): {1.0 / med:6.2f} updates/s "
             f"({med * 1e3:.0f} ms each, CPU {med_cpu * 1e3:.0f} ms; {n_updates} timed, one thread); "
             f"micro-batches of {SACConfig.micro_batch} vs the whole batch padded to its largest graph: "
             f"CPU {ref_cpu * 1e3:.0f} ms, x{ref_cpu / med_cpu:.2f}")
    return out


def _ray_rollouts(seed: int, echo, episodes_per_worker: int = 1) -> dict:
    """Rollout decisions/s: in this process (reference), then 1 and 2 Ray actors side by side."""
    import ray

    from ir2swarm.train.rollout import Rollouts

    cfg = _train_config("small")
    spec = lambda i: {"mode": "sac", "seed": seed + i, "n_robots": 4, "kind": "hybrid",  # noqa: E731
                      "map_seed": seed + i, "max_steps": 60}
    torch.set_num_threads(1)
    local = Rollouts(cfg, 0)
    t0 = time.perf_counter()
    decisions = sum(local.run(spec(i))["metrics"]["decisions"] for i in range(episodes_per_worker))
    in_process = decisions / (time.perf_counter() - t0)
    out = {"rollout_in_process_decisions_per_s": {"value": in_process, "unit": "decisions/s", "episodes": episodes_per_worker}}
    echo(f"rollouts (small, 4 robots, hybrid, 60 steps): in process {in_process:6.1f} decisions/s")
    tmp = tempfile.mkdtemp(prefix="ir2ray-")  # its own session dir: never touches a training cluster's
    # address="local": a new cluster of our own, even where a training run holds one on this machine
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             object_store_memory=200 * 1024**2, _temp_dir=tmp)
    try:
        actor = ray.remote(num_cpus=1)(Rollouts)
        actors = [actor.remote(cfg, i) for i in range(2)]
        ray.get([a.set_weights.remote(local.policy.state_dict()) for a in actors])  # started before timing
        for workers in (1, 2):
            t0 = time.perf_counter()
            refs = [a.run.remote(spec(k * workers + i)) for k in range(episodes_per_worker)
                    for i, a in enumerate(actors[:workers])]
            decisions = sum(r["metrics"]["decisions"] for r in ray.get(refs))
            rate = decisions / (time.perf_counter() - t0)
            out[f"rollout_ray_{workers}_decisions_per_s"] = {"value": rate, "unit": "decisions/s", "workers": workers,
                                                             "reference": in_process, "ratio": rate / in_process}
            echo(f"  {workers} Ray worker{'s' if workers > 1 else ' '}: {rate:6.1f} decisions/s "
                 f"({rate / in_process:.2f}x in process; {os.cpu_count()} CPUs on this machine, shared)")
    finally:
        ray.shutdown()
    return out


if __name__ == "__main__":
    run_policy_bench()
