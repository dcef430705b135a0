"""`ir2swarm bench runtime`: what the Zenoh runtime costs beyond planning and simulation.

Scenario: `ir2swarm launch` (real processes: router, world, broker, N robots) on a generated paper-size
hybrid map (500x500 cells) for a few dozen lockstep ticks, for N = 4, 8, 16, with a cheap planner (pursuit)
so that planning neither dominates the tick nor crowds the cores as much. Per tick the world reports its
wall time, its simulation time (links, moves, scans) and its thread CPU; each robot the tick of every
decision and its planning time (wall). Then

    overhead(t) = wall(t) - sim(t) - max_k plan_k(t)

Once robots outnumber cores, the processes queue for CPU and that queueing lands in the overhead
(and in plan times, which are wall times). Beside it: a Zenoh round trip measured in the same run
(raw, and through the runtime's `Inbox.poll` with the wire envelope), messages per second through
the broker at the median tick rate, bytes sent as a ratio to full maps (`summary.json` bytes), and
peak RSS / PSS per robot process (psutil `memory_full_info`, VmHWM). Memory with the policy loaded
comes from one more launch of 4 ir2 robots. The first ticks (planner construction, model load) are
left out of the timings. The load average is printed: timings on a shared machine are indicative.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

SIZES = (4, 8, 16)
WARMUP_TICKS = 2  # tick 0 builds the planners (and loads the model); tick 1 warms caches
TARGETS = {"overhead_ms_4": 5.0, "bytes_ratio": 1 / 20, "rss_mb": 350.0}
LAUNCH_TIMEOUT = 900.0  # seconds per launch (16 robots on 2 busy cores start slowly)
MB = 1 << 20


# -- Zenoh round trip -----------------------------------------------------------------------------------

def _echo(endpoint: str, run: str, parent_pid: int) -> None:
    """Spawned child: answer every ping (raw bytes as they came, wire envelopes re-encoded) until 'stop'."""
    from ir2swarm import wire
    from ir2swarm.runtime.session import client_session, publisher

    def watch() -> None:  # never outlive the bench
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
    import zenoh

    outbox = wire.Outbox("broker", 1)
    with client_session(endpoint) as session:
        sub = session.declare_subscriber(f"bench/{run}/ping", zenoh.handlers.FifoChannel(256))
        pub_raw = publisher(session, f"bench/{run}/pong/raw")
        pub_wire = publisher(session, f"bench/{run}/pong/wire")
        while True:
            data = sub.recv().payload.to_bytes()  # blocking: the echo costs no CPU while idle
            if data == b"stop":
                break
            if data.startswith(b"raw"):
                pub_raw.put(data)
            else:
                msg = wire.decode(data)
                pub_wire.put(outbox.encode("tick_end", msg.tick, {"sent": msg.seq}))


def measure_round_trip(count: int = 200) -> dict:
    """Median / p95 round trip (ms) client -> router -> echo process -> router -> client."""
    import zenoh

    from ir2swarm import wire
    from ir2swarm.runtime.session import Inbox, free_loopback_endpoint, open_router, publisher, session_config

    endpoint = free_loopback_endpoint()
    run = f"rtt{os.getpid()}"
    router = open_router(endpoint)
    echo = mp.get_context("spawn").Process(target=_echo, args=(endpoint, run, os.getpid()), daemon=True)
    session = None
    try:
        echo.start()
        session = zenoh.open(session_config("client", connect=endpoint))
        ping = publisher(session, f"bench/{run}/ping")
        raw_sub = session.declare_subscriber(f"bench/{run}/pong/raw", zenoh.handlers.FifoChannel(256))
        inbox = Inbox(session, [f"bench/{run}/pong/wire"])

        def raw_once(i: int, timeout: float) -> float | None:
            t0 = time.perf_counter()
            ping.put(b"raw%d" % i)
            while time.perf_counter() - t0 < timeout:  # spin: a sleep would be the figure measured
                if raw_sub.try_recv() is not None:
                    return (time.perf_counter() - t0) * 1e3
            return None

        deadline = time.monotonic() + 60  # the echo process starts in a few seconds
        while raw_once(0, 0.2) is None:
            if time.monotonic() > deadline or not echo.is_alive():
                raise RuntimeError("round trip: the echo process did not answer")
        raw = [ms for i in range(count) if (ms := raw_once(i + 1, 1.0)) is not None]
        outbox = wire.Outbox("world")
        via_inbox = []
        for i in range(count // 2):
            t0 = time.perf_counter()
            ping.put(outbox.encode("tick_end", i, {"sent": i}))
            if inbox.poll(1.0):
                via_inbox.append((time.perf_counter() - t0) * 1e3)
            time.sleep(0.01)  # as between ticks: Inbox.poll starts from its shortest pause again
        ping.put(b"stop")
        return {"raw_ms_median": _q(raw, 0.5), "raw_ms_p95": _q(raw, 0.95), "raw_lost": count - len(raw),
                "inbox_ms_median": _q(via_inbox, 0.5), "inbox_ms_p95": _q(via_inbox, 0.95)}
    finally:
        echo.join(5)
        if echo.is_alive():
            echo.kill()
            echo.join(2)
        if session is not None:
            session.close()
        router.close()


# -- one launch ------------------------------------------------------------------------------------------

def _q(values, q: float) -> float | None:
    if not values:
        return None
    return float(np.quantile(np.asarray(values, float), q))


class _MemorySampler:
    """Peak RSS / PSS of the robot processes of a run, sampled until stopped."""

    def __init__(self, run_dir: Path):
        self.run_dir = run_dir
        self.peak: dict[int, dict] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> "_MemorySampler":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)

    def _loop(self) -> None:
        import psutil

        pids: dict[int, int] = {}
        while not self._stop.wait(0.5):
            if not pids:
                try:
                    procs = json.loads((self.run_dir / "processes.json").read_text())["processes"]
                    pids = {p["pid"]: p["id"] for p in procs if p["role"] == "robot"}
                except (OSError, ValueError, KeyError):
                    continue
            for pid, k in pids.items():
                try:
                    proc = psutil.Process(pid)
                    mem = proc.memory_full_info()
                    hwm = _vm_hwm(pid)
                    cpu = proc.cpu_times()
                except (psutil.Error, OSError):
                    continue
                cur = self.peak.setdefault(k, {"rss": 0, "pss": 0, "hwm": 0, "cpu_s": 0.0})
                cur["rss"] = max(cur["rss"], mem.rss)
                cur["pss"] = max(cur["pss"], getattr(mem, "pss", 0))
                cur["hwm"] = max(cur["hwm"], hwm or 0)
                cur["cpu_s"] = max(cur["cpu_s"], cpu.user + cpu.system)


def _vm_hwm(pid: int) -> int | None:
    """The kernel's peak resident set of a process (bytes), between samples too."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _launch(n: int, map_path: Path, cfg_path: Path, run_dir: Path, planner: str, steps: int, seed: int,
            env: dict) -> float:
    cmd = [sys.executable, "-m", "ir2swarm.cli", "launch", "--no-progress", "--robots", str(n), "--map",
           str(map_path), "--planner", planner, "--max-steps", str(steps), "--seed", str(seed), "--config",
           str(cfg_path), "--out", str(run_dir)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=LAUNCH_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise RuntimeError(f"launch of {n} robots did not finish in {LAUNCH_TIMEOUT:.0f} s")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # nothing of the run outlives it
        except (ProcessLookupError, PermissionError):
            pass
    summary = run_dir / "summary.json"
    finished = summary.is_file() and json.loads(summary.read_text()).get("reason") == "finished"
    if not finished:  # (a robot slow to exit after the world finished still leaves every figure)
        raise RuntimeError(f"launch of {n} robots failed ({proc.returncode}):\n{out[-2000:]}")
    return time.monotonic() - t0


def tick_figures(world: dict, robots: list[dict]) -> dict:
    """Per-tick overhead from the world's tick trace ([wall, sim, cpu] ms) and the robots' plan traces
    ([tick, plan ms, plan CPU ms, obs -> decision ms, its CPU ms]); pure, so it is tested on its own.

    overhead = wall - sim - slowest plan; it splits into the world's side (wall - sim - the slowest
    robot's obs -> decision span: publishing, delivery, decoding) and the robots' side (that span
    minus planning: belief updates, sharing through the broker)."""
    trace = world.get("tick_trace") or []
    plans: dict[int, list[list[float]]] = {}
    for r in robots:
        for row in r.get("plan_trace") or []:
            plans.setdefault(int(row[0]), []).append([float(v) for v in row[1:]])
    cols: dict[str, list[float]] = {k: [] for k in ("overhead", "world_side", "robot_side", "wall", "sim",
                                                    "plan_max", "span_max", "robot_cpu", "world_cpu",
                                                    "plan_cpu_max", "runtime_cpu")}
    for t, (w, s, c) in enumerate(trace):
        if t < WARMUP_TICKS or t not in plans:
            continue
        rows = plans[t]
        plan_max = max(r[0] for r in rows)
        span_max = max(r[2] for r in rows) if all(len(r) >= 4 for r in rows) else None
        cols["overhead"].append(w - s - plan_max)
        cols["wall"].append(w), cols["sim"].append(s), cols["plan_max"].append(plan_max), cols["world_cpu"].append(c)
        if span_max is not None:
            cols["span_max"].append(span_max)
            cols["world_side"].append(w - s - span_max)
            cols["robot_side"].append(span_max - plan_max)
            # CPU a robot spent on the tick beyond planning (median robot)
            cols["robot_cpu"].append(float(np.median([r[3] - r[1] for r in rows])))
            # thread CPU beside the wall times (robots outnumbering cores queue for CPU): the slowest
            # plan's CPU, and the runtime's own CPU on the tick = the world loop's beyond simulation
            # + the busiest robot's beyond planning (broker and router not included)
            cols["plan_cpu_max"].append(max(r[1] for r in rows))
            cols["runtime_cpu"].append(max(c - s, 0.0) + max(r[3] - r[1] for r in rows))
    out = {"ticks": len(cols["wall"]), "overhead_ms_p95": _q(cols["overhead"], 0.95),
           "all_ticks_s": sum(row[0] for row in trace) / 1e3}
    for key, values in cols.items():
        out[f"{key}_ms_median"] = _q(values, 0.5)
    return out


def run_one(n: int, work: Path, map_path: Path, cfg_path: Path, planner: str, steps: int, seed: int,
            env: dict) -> dict:
    run_dir = work / f"run-{planner}-{n}"
    with _MemorySampler(run_dir) as mem:
        wall_s = _launch(n, map_path, cfg_path, run_dir, planner, steps, seed, env)
    summary = json.loads((run_dir / "summary.json").read_text())
    world = json.loads((run_dir / "world.json").read_text())
    broker = json.loads((run_dir / "broker.json").read_text())
    robots = [json.loads((run_dir / f"robot-{k}.json").read_text()) for k in range(n)]
    fig = tick_figures(world, robots)
    b = summary["bytes"]
    ticks_b = max(1, int(broker.get("ticks", 0)))
    per_s = 1e3 / fig["wall_ms_median"] if fig["wall_ms_median"] else float("nan")  # ticks per second
    peaks = [mem.peak[k] for k in sorted(mem.peak)]
    rss = [max(p["rss"], p["hwm"]) / MB for p in peaks]
    return {
        **fig, "robots": n, "steps": summary["steps"], "launch_wall_s": round(wall_s, 1),
        "shares_per_tick": broker["sent"] / ticks_b,
        "shares_per_s": (broker["sent"] + broker["delivered"]) / ticks_b * per_s,
        # every message the broker takes in or puts out: shares both ways, links, tick_end, delivered
        "broker_msgs_per_s": (broker["sent"] + broker["delivered"] + ticks_b * (2 * n + 1)) / ticks_b * per_s,
        "bytes_ratio": (b["map_delta"] + b["graph_delta"]) / b["full_map_equivalent"] if b["full_map_equivalent"] else None,
        "map_bytes_ratio": b["map_delta"] / b["full_map_equivalent"] if b["full_map_equivalent"] else None,
        "bytes": b, "messages": summary["messages"],
        "rss_mb_max": max(rss) if rss else None, "rss_mb_mean": statistics.mean(rss) if rss else None,
        "pss_mb_mean": statistics.mean(p["pss"] / MB for p in peaks) if peaks else None,
        "robot_cpu_s_mean": statistics.mean(p["cpu_s"] for p in peaks) if peaks else None,
        "memory_sampled": len(peaks),
    }


def _policy_env(planner: str, work: Path, seed: int) -> tuple[dict, str]:
    """The environment for the launches; for ir2, a model file (the shipped one, else random weights)."""
    env = dict(os.environ)
    if planner != "ir2":
        return env, "none"
    from ir2swarm.policy import default_model_path

    if default_model_path().is_file():
        return env, str(default_model_path())
    import torch

    from ir2swarm.policy import PolicyNet, net_config, save_model

    torch.manual_seed(seed)
    path = save_model(work / "ir2-random.pt", PolicyNet(net_config("paper")))
    env["IR2SWARM_MODEL"] = str(path)
    return env, "random-weights paper net (no trained model here)"


def _fmt(v, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def run_runtime_bench(json_path: str | None = None, robots: list[int] | None = None, seed: int = 0,
                      steps: int = 40, planner: str = "pursuit", policy_run: bool = True, echo=print) -> dict:
    from ir2swarm.maps import generate
    from ir2swarm.maps.io import save_png
    from ir2swarm.config import ConfigError
    from ir2swarm.planners import check_robot_planner

    sizes = list(robots or SIZES)
    if any(n < 1 for n in sizes):
        raise ConfigError(f"--robots: need at least one robot, got {sizes}")
    check_robot_planner(planner)
    cores = os.cpu_count() or 1
    results: dict = {"scenario": {"map": "hybrid 500x500 (generated)", "steps": steps, "planner": planner,
                                  "seed": seed, "cores": cores, "load_before": os.getloadavg()}}
    with tempfile.TemporaryDirectory(prefix="ir2-bench-runtime-") as tmp:
        work = Path(tmp)
        map_path = work / "maps" / "small.png"
        map_path.parent.mkdir()
        save_png(generate("hybrid", seed), map_path)
        cfg_path = work / "bench.yaml"  # generous start-up: N interpreters importing torch on few cores
        cfg_path.write_text("runtime:\n  startup_timeout: 400.0\n  tick_timeout: 60.0\n  resend_after: 5.0\n"
                            "  grace: 15.0\n")
        rtt = measure_round_trip()
        results["round_trip"] = rtt
        echo(f"load average {results['scenario']['load_before'][0]:.1f} on {cores} cores (shared: timings are "
             f"indicative); planner {planner}, {steps} ticks per launch")
        echo(f"zenoh round trip: raw {_fmt(rtt['raw_ms_median'], '.3f')} ms (p95 {_fmt(rtt['raw_ms_p95'], '.3f')}), "
             f"via Inbox.poll + wire {_fmt(rtt['inbox_ms_median'], '.3f')} ms (p95 {_fmt(rtt['inbox_ms_p95'], '.3f')})")
        env, _ = _policy_env(planner, work, seed)
        for n in sizes:
            echo(f"launching {n} robots ...")
            results[f"robots_{n}"] = run_one(n, work, map_path, cfg_path, planner, steps, seed, env)
        if policy_run:
            env, policy = _policy_env("ir2", work, seed)
            echo(f"launching 4 ir2 robots for memory with the policy loaded ({policy}) ...")
            results["policy_memory"] = {**run_one(4, work, map_path, cfg_path, "ir2", min(steps, 6), seed, env),
                                        "policy": policy}
    results["scenario"]["load_after"] = os.getloadavg()
    four = results.get("robots_4")
    if four and four["overhead_ms_median"] is not None:
        value = four["overhead_ms_median"]
        results["overhead_4"] = {"value": value, "unit": "ms", "target": TARGETS["overhead_ms_4"],
                                 "meets_target": value <= TARGETS["overhead_ms_4"]}
    ratios = [results[f"robots_{n}"]["bytes_ratio"] for n in sizes if results[f"robots_{n}"]["bytes_ratio"] is not None]
    if ratios:
        results["bytes_ratio"] = {"value": max(ratios), "target": TARGETS["bytes_ratio"],
                                  "meets_target": max(ratios) <= TARGETS["bytes_ratio"]}
    mem = results.get("policy_memory")
    if mem and mem["rss_mb_max"] is not None:
        results["rss_mb"] = {"value": mem["rss_mb_max"], "unit": "MB", "target": TARGETS["rss_mb"],
                             "meets_target": mem["rss_mb_max"] <= TARGETS["rss_mb"]}
    _table(results, sizes, echo)
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(results, fh, indent=2)
    return results


def _table(results: dict, sizes: list[int], echo) -> None:
    rtt = results["round_trip"]["raw_ms_median"]
    echo(f"{'robots':>6} {'ticks':>5} {'wall':>7} {'sim':>6} {'plan max':>8} {'plan cpu':>8} {'overhead':>14} "
         f"{'rt cpu':>6} {'rtt':>6} "
         f"{'ovh/rtt':>7} {'world':>6} {'robots':>6} {'rb cpu':>6} {'wd cpu':>6} {'shares/s':>8} {'brk msg/s':>9} "
         f"{'bytes':>7} {'map':>7} {'RSS max':>7} {'PSS':>5}")
    echo(f"{'':>6} {'':>5} {'ms med':>7} {'ms med':>6} {'ms med':>8} {'ms med':>8} {'ms med / p95':>14} "
         f"{'ms med':>6} {'ms':>6} {'':>7} "
         f"{'side':>6} {'side':>6} {'ms':>6} {'ms':>6} {'':>8} {'':>9} {'/full':>7} {'/full':>7} {'MB':>7} {'MB':>5}")
    rows = [(str(n), results[f"robots_{n}"]) for n in sizes]
    if "policy_memory" in results:
        rows.append(("4 ir2", results["policy_memory"]))
    for label, r in rows:
        ratio = r["overhead_ms_median"] / rtt if rtt and r["overhead_ms_median"] is not None else None
        echo(f"{label:>6} {r['ticks']:>5} {_fmt(r['wall_ms_median'], '7.1f')} {_fmt(r['sim_ms_median'], '6.1f')} "
             f"{_fmt(r['plan_max_ms_median'], '8.1f')} {_fmt(r.get('plan_cpu_max_ms_median'), '8.1f')} "
             f"{_fmt(r['overhead_ms_median'], '6.1f')} / {_fmt(r['overhead_ms_p95'], '5.1f')} "
             f"{_fmt(r.get('runtime_cpu_ms_median'), '6.1f')} {_fmt(rtt, '6.3f')} "
             f"{_fmt(ratio, '7.0f')} {_fmt(r['world_side_ms_median'], '6.1f')} {_fmt(r['robot_side_ms_median'], '6.1f')} "
             f"{_fmt(r['robot_cpu_ms_median'], '6.1f')} {_fmt(r['world_cpu_ms_median'], '6.1f')} {_fmt(r['shares_per_s'], '8.0f')} "
             f"{_fmt(r['broker_msgs_per_s'], '9.0f')} {_fmt(r['bytes_ratio'], '7.4f')} "
             f"{_fmt(r['map_bytes_ratio'], '7.4f')} {_fmt(r['rss_mb_max'], '7.0f')} {_fmt(r['pss_mb_mean'], '5.0f')}")
    echo("overhead = wall - sim - slowest plan = world side (wall - sim - slowest obs->decision span) + robots side "
         "(that span - planning); rb cpu: a robot's CPU per tick beyond planning (median robot); wd cpu: the world "
         "loop's thread CPU per tick; plan cpu: the slowest plan's thread CPU; rt cpu: the world loop's CPU beyond "
         "simulation + the busiest robot's beyond planning; bytes: (map + graph deltas) / full maps (each share "
         "against the sender's whole belief in the same encoding), map: map deltas only")
    for key in ("overhead_4", "bytes_ratio", "rss_mb"):
        if key in results:
            v = results[key]
            echo(f"target {key}: {v['value']:.4g} <= {v['target']:.4g}  {'OK' if v['meets_target'] else 'MISSED'}")
    echo(f"load average after: {results['scenario']['load_after'][0]:.1f}")
