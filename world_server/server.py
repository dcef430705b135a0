"""`python -m world_server`: owns the ground truth and the clock.

Per tick it sends each robot only its own pose, distance and scan (`obs`), the broker the links the
comms model gives on the ground truth (`links`), waits for every live robot's decision (lockstep;
bounded by `runtime.tick_timeout`) or for the next period (`--realtime HZ`), then moves each robot
toward its waypoint with the simulator's collision check and senses. The motion, sensing and link
calls are `ir2swarm.sim.Simulator`'s own, on a simulator reset with the episode seed, so start
cells, shadowing draws and every move match the in-process evaluation exactly.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import zenoh

from ir2swarm import wire
from ir2swarm.comms import components
from ir2swarm.maps import KINDS, generate, load_map
from ir2swarm.runtime import process, validate
from ir2swarm.runtime.session import Inbox, client_session, publisher, wait_for_tokens
from ir2swarm.runtime.seeds import episode_seed_for_run
from ir2swarm.sim import Simulator

ROLE = "world"


def build_parser() -> argparse.ArgumentParser:
    from ir2swarm.cliargs import ArgumentParser, existing_file, positive_float, positive_int

    p = ArgumentParser(prog="python -m world_server", description=__doc__.splitlines()[0])
    process.add_common_args(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--map", metavar="FILE", type=existing_file,
                     help="map file (PNG, ROS YAML, .npy); this or --kind is required")
    src.add_argument("--kind", choices=KINDS, help="generate a map of this kind (seeded by --seed); this or --map is required")
    p.add_argument("--robots", type=positive_int, help="team size (default: sim.n_robots)")
    p.add_argument("--max-steps", type=positive_int, help="step budget (default: sim.max_steps)")
    p.add_argument("--comms", choices=["signal", "proximity"], help="communication model (default: comms.model)")
    p.add_argument("--realtime", type=positive_float, metavar="HZ",
                   help="free-run at HZ ticks/s (default: lockstep, each tick waits for every robot)")
    p.add_argument("--live", action="store_true", help="also stream the recording to a Rerun viewer")
    return p


def overrides(args: argparse.Namespace) -> dict:
    out: dict = {}
    if args.robots is not None:
        out.setdefault("sim", {})["n_robots"] = args.robots
    if args.max_steps is not None:
        out.setdefault("sim", {})["max_steps"] = args.max_steps
    if args.comms is not None:
        out.setdefault("comms", {})["model"] = args.comms
    if getattr(args, "realtime", None) is not None:
        out.setdefault("runtime", {}).update(lockstep=False, realtime_hz=args.realtime)
    return out


def main(argv: list[str] | None = None, parent_pid: int | None = None) -> int:
    return process.run_cli(serve, build_parser(), argv, parent_pid)


class World:
    def __init__(self, args: argparse.Namespace):
        self.cfg = cfg = process.load_run_config(args, overrides(args))
        if cfg.sim.n_robots < 1:
            raise process.ConfigError(f"sim.n_robots: need at least one robot, got {cfg.sim.n_robots}")
        if not cfg.runtime.lockstep and cfg.runtime.realtime_hz <= 0:
            raise process.ConfigError(f"runtime.realtime_hz: must be > 0, got {cfg.runtime.realtime_hz}")
        self.seed = episode_seed_for_run(args.seed)
        self.gt = load_map(args.map) if args.map else generate(args.kind, self.seed)
        self.sim = Simulator(cfg.sim, cfg.comms)
        self.sim.reset(self.gt, seed=self.seed)
        self.n = len(self.sim.robots)
        self.keys = wire.Keys(args.run)
        self.out = args.out
        self.outbox = wire.Outbox(ROLE)
        self.scans = [self.sim.lidar.scan(r.position) for r in self.sim.robots]  # what reset sensed
        self.free_cells = [0] * self.n
        self.status = ["running"] * self.n
        self.alive = set(range(self.n))
        self.late = [0] * self.n  # ticks a robot did not answer in time
        self.tick_ms: list[float] = []
        # per tick [wall, simulation (links, moves, scans), this thread's CPU] ms: `ir2swarm bench runtime`
        self.tick_trace: list[list[float]] = []
        self.links_ms = 0.0
        self.recorder = process.make_recorder(args.run, ROLE, args.out, live=args.live)

    def log(self, msg: str) -> None:
        process.log(ROLE, msg)

    def run(self, session: zenoh.Session) -> dict:
        keys, rt = self.keys, self.cfg.runtime
        self.inbox = inbox = Inbox(session, [keys.decision("*")], log=self.log,
                                   context=validate.Context(keys, self.n, self.gt.shape),
                                   caps=wire.message_caps(rt.max_message_bytes))
        lv = session.liveliness().declare_subscriber(keys.tokens, zenoh.handlers.FifoChannel(1024), history=True)
        self.pub_obs = [publisher(session, keys.obs(k)) for k in range(self.n)]
        self.pub_links = publisher(session, keys.links)
        self.pub_progress = publisher(session, keys.progress)
        pub_control = publisher(session, keys.control)
        token = session.liveliness().declare_token(keys.token(ROLE, 0))
        process.log_up(ROLE)
        wanted = {("broker", "0")} | {("robot", str(k)) for k in range(self.n)}
        missing = wait_for_tokens(session, keys, wanted, rt.startup_timeout, process.stop_requested)
        if missing:
            raise RuntimeError(f"not up after {rt.startup_timeout:.0f} s: {sorted(missing)}")
        self.log(f"map {self.gt.name} {self.gt.shape}, {self.n} robots, seed {self.seed}, "
                 f"{'lockstep' if rt.lockstep else f'realtime {rt.realtime_hz} Hz'}")
        self.recorder.ground_truth(self.gt)
        try:
            from ir2swarm.recording import Recorder, send_default_blueprint

            if isinstance(self.recorder, Recorder):
                send_default_blueprint(self.recorder, self.n)
        except ImportError:
            pass
        t, reason = 0, "stopped"
        try:
            while not process.stop_requested():
                t0, cpu0 = time.perf_counter(), time.thread_time()
                links = self.publish_tick(t)
                targets = self.collect(t, inbox, lv)
                explored = [c / self.gt.free_count for c in self.free_cells]
                done = all(e >= self.cfg.sim.done_fraction for e in explored)
                truncated = not done and t >= self.cfg.sim.max_steps
                self.progress(t, explored, links, done)
                if done or truncated:
                    reason = "done" if done else "max_steps"
                    break
                if not self.alive:
                    reason = "no robots left"
                    break
                s0 = time.perf_counter()
                self.advance(targets)
                sim_ms = self.links_ms + (time.perf_counter() - s0) * 1e3
                t += 1
                self.tick_ms.append((time.perf_counter() - t0) * 1e3)
                self.tick_trace.append([round(self.tick_ms[-1], 3), round(sim_ms, 3),
                                        round((time.thread_time() - cpu0) * 1e3, 3)])
        finally:
            success = reason == "done"
            for _ in range(3):  # DROP congestion control: say it more than once
                pub_control.put(self.outbox.encode("stop", t, {"reason": reason, "success": success}))
            token.undeclare()
        self.recorder.close()
        return self.report(t, reason, explored)

    def publish_tick(self, t: int) -> np.ndarray:
        positions = self.sim.positions()
        s0 = time.perf_counter()
        links = self.sim.model.links(self.gt.free, positions.astype(np.float64))
        comps = components(links)
        self.links_ms = (time.perf_counter() - s0) * 1e3
        comp_of = {m: c for c in comps for m in c}
        self.pub_links.put(self.outbox.encode("links", t, {"links": links, "positions": positions,
                                                          "robots": sorted(self.alive)}))
        start = None
        if t == 0:
            start = {"n_robots": self.n, "shape": list(self.gt.shape), "starts": positions.astype(np.int32)}
        self._obs = []
        for k, r in enumerate(self.sim.robots):
            rows, cols, occ = self.scans[k]
            body = {"pose": r.position.astype(np.int32), "distance": float(r.distance), "rows": rows, "cols": cols,
                    "occupied": np.asarray(occ, bool), "connected": [m for m in comp_of[k] if m != k], "start": start}
            self._obs.append(self.outbox.encode("obs", t, body))
            self.pub_obs[k].put(self._obs[k])
        self.recorder.set_tick(t)
        self.recorder.links(positions, links)
        for k, r in enumerate(self.sim.robots):
            self.recorder.trajectory(k, r.position)
        return links

    def collect(self, t: int, inbox: Inbox, lv) -> list:
        """Decisions for tick t: every live robot (lockstep, bounded) or what came in one period."""
        rt = self.cfg.runtime
        targets: list = [None] * self.n
        answered: set[int] = set()
        start = time.monotonic()
        period_end = start + (1.0 / rt.realtime_hz if not rt.lockstep else rt.tick_timeout)
        last_send = start
        while not process.stop_requested():
            self.watch_liveliness(lv)
            if rt.lockstep and self.alive <= answered:
                break
            now = time.monotonic()
            if now >= period_end:
                break
            if rt.lockstep and now - last_send >= rt.resend_after:  # same seq: a duplicate to those that have it
                for k in self.alive - answered:
                    self.pub_obs[k].put(self._obs[k])
                last_send = now
            for _key, msg in inbox.poll(min(0.05, period_end - now)):
                k = msg.sender_id
                if msg.kind != "decision" or not 0 <= k < self.n or msg.sender != f"robot/{k}":
                    continue
                if msg.tick == t or (not rt.lockstep and msg.tick <= t):
                    targets[k] = msg.body["target"]
                    self.free_cells[k] = int(msg.body["free_cells"])
                    answered.add(k)
        for k in self.alive - answered:
            self.late[k] += 1
        if rt.lockstep and self.alive - answered:
            self.log(f"tick {t}: no answer from robots {sorted(self.alive - answered)} in {rt.tick_timeout} s")
        return targets

    def watch_liveliness(self, lv) -> None:
        while (sample := lv.try_recv()) is not None:
            parsed = wire.parse_token(str(sample.key_expr))
            if parsed and parsed[0] == "robot" and sample.kind == zenoh.SampleKind.DELETE:
                k = int(parsed[1])
                if k in self.alive:
                    self.alive.discard(k)
                    self.status[k] = "lost"
                    self.log(f"robot {k} is gone (liveliness token dropped)")

    def advance(self, targets: list) -> None:
        for k, target in enumerate(targets):
            if target is not None and k in self.alive:
                self.sim.move(k, target)
        for k, r in enumerate(self.sim.robots):
            rows, cols, occ = self.scans[k] = self.sim.lidar.scan(r.position)
            self.sim.apply_scan(k, rows, cols, occ)
        self.sim.step_count += 1

    def progress(self, t: int, explored: list[float], links: np.ndarray, done: bool) -> None:
        n_links = int(np.triu(links, 1).sum())
        body = {"explored": float(min(explored)) * 100.0, "links": n_links, "components": len(components(links)),
                "n_robots": self.n, "done": bool(done)}
        self.pub_progress.put(self.outbox.encode("progress", t, body))
        self.recorder.scalars(-1, explored_min=body["explored"], links=n_links)
        self.recorder.rejections(self.inbox.rejected_by_reason)

    def report(self, t: int, reason: str, explored: list[float]) -> dict:
        robots = []
        for k, r in enumerate(self.sim.robots):
            status = self.status[k] if self.status[k] != "running" else ("done" if reason == "done" else reason)
            robots.append({"id": k, "distance": round(r.distance, 2), "explored": round(100.0 * explored[k], 3),
                           "explored_self": round(100.0 * r.sensed_free / self.gt.free_count, 3),
                           "collisions": r.collisions, "late_ticks": self.late[k], "status": status})
        ms = sorted(self.tick_ms)
        return {"map": self.gt.name, "seed": self.seed, "success": reason == "done", "steps": t, "reason": reason,
                "robots": robots, "tick_ms_median": ms[len(ms) // 2] if ms else None,
                "rejected": self.inbox.rejected, "rejected_by_reason": dict(self.inbox.rejected_by_reason),
                "duplicates": self.inbox.duplicates,
                "tick_ms_mean": sum(ms) / len(ms) if ms else None, "tick_trace": self.tick_trace}


def serve(args: argparse.Namespace) -> int:
    world = World(args)
    with client_session(args.connect, process.credentials(args)) as session:
        try:
            report = world.run(session)
        except RuntimeError as exc:
            process.log(ROLE, f"error: {exc}")
            process.write_report(args.out, ROLE, {"error": str(exc)})
            return 1
    process.write_report(args.out, ROLE, report)
    process.log(ROLE, f"finished: {report['reason']} after {report['steps']} steps")
    return 0 if report["reason"] in ("done", "max_steps", "stopped") else 1
