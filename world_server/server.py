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
from ir2swarm.runtime.presence import Presence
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
        self.outbox = wire.Outbox(ROLE, 0, wire.incarnation_seq())
        self.scans = [self.sim.lidar.scan(r.position) for r in self.sim.robots]  # what reset sensed
        self.free_cells = [0] * self.n
        self.status = ["running"] * self.n
        self.alive = set(range(self.n))
        self.starts = self.sim.positions().astype(np.int32)  # what every robot knows of the team at start
        self.lost_tick: dict[int, int] = {}  # robot -> tick its liveliness token dropped (last time)
        self.lost_at: dict[int, float] = {}  # robot -> unix time the world noticed (detection latency)
        self.rejoined_tick: dict[int, int] = {}
        self.needs_start: set[int] = set()  # rejoined robots: their next observation carries the start
        self.broker_up = True
        self.broker_outages: list[list[int | None]] = []  # [tick down, tick back (None: still down)]
        self.tick = 0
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
        self.presence = Presence(session, keys.tokens, rt.liveliness_grace)
        self.session = session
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
                self.tick = t
                if not self.wait_router():
                    reason = "router gone"
                    break
                self.watch_liveliness()
                links = self.publish_tick(t)
                targets = self.collect(t, inbox)
                if rt.lockstep and rt.min_tick > 0:  # paced for watching; the same ticks either way
                    time.sleep(max(0.0, rt.min_tick - (time.perf_counter() - t0)))
                explored = [c / self.gt.free_count for c in self.free_cells]
                # the task is the live team's: a lost robot's map stops growing with it
                done = bool(self.alive) and all(explored[k] >= self.cfg.sim.done_fraction for k in self.alive)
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
            inbox.drain()  # judge (count) what is still queued; nothing is applied any more
        self.recorder.close()
        return self.report(t, reason, explored)

    def publish_tick(self, t: int) -> np.ndarray:
        positions = self.sim.positions()
        s0 = time.perf_counter()
        links = self.sim.model.links(self.gt.free, positions.astype(np.float64))
        gone = [k for k in range(self.n) if k not in self.alive]
        if gone:  # a lost robot's radio relays nothing (it may lie where it died, its process is not there)
            links = links.copy()
            links[gone, :] = False
            links[:, gone] = False
            links[gone, gone] = True
        comps = components(links)
        self.links_ms = (time.perf_counter() - s0) * 1e3
        comp_of = {m: c for c in comps for m in c}
        self._links = self.outbox.encode("links", t, {"links": links, "positions": positions,
                                                      "robots": sorted(self.alive)})
        self.pub_links.put(self._links)
        self._comp_of = comp_of
        self._obs_start = {k for k in range(self.n) if t == 0 or k in self.needs_start}
        self._obs = [self.encode_obs(t, k, with_start=k in self._obs_start) for k in range(self.n)]
        self.needs_start.clear()
        for k in range(self.n):
            self.pub_obs[k].put(self._obs[k])
        self.recorder.set_tick(t)
        self.recorder.links(positions, links)
        for k, r in enumerate(self.sim.robots):
            self.recorder.trajectory(k, r.position)
        return links

    def wait_router(self) -> bool:
        """Hold the clock while cut off from the router (nobody hears a tick); False after
        `runtime.router_timeout` without it."""
        if self.presence.check_link():
            return True
        self.log(f"tick {self.tick}: no Zenoh router; holding the clock")
        deadline = time.monotonic() + self.cfg.runtime.router_timeout
        while time.monotonic() < deadline and not process.stop_requested():
            time.sleep(0.1)
            if self.presence.check_link():
                return True  # watch_liveliness logs how long it was away
        return False

    def encode_obs(self, t: int, k: int, with_start: bool) -> bytes:
        r = self.sim.robots[k]
        rows, cols, occ = self.scans[k]
        start = {"n_robots": self.n, "shape": list(self.gt.shape), "starts": self.starts} if with_start else None
        body = {"pose": r.position.astype(np.int32), "distance": float(r.distance), "rows": rows, "cols": cols,
                "occupied": np.asarray(occ, bool), "connected": [m for m in self._comp_of[k] if m != k],
                "start": start}
        return self.outbox.encode("obs", t, body)

    def collect(self, t: int, inbox: Inbox) -> list:
        """Decisions for tick t: every live robot (lockstep, bounded) or what came in one period."""
        rt = self.cfg.runtime
        targets: list = [None] * self.n
        answered: set[int] = set()
        start = time.monotonic()
        period_end = start + (1.0 / rt.realtime_hz if not rt.lockstep else rt.tick_timeout)
        last_send = start
        while not process.stop_requested():
            self.watch_liveliness(mid_tick=True)
            if rt.lockstep and self.alive <= answered:
                break
            now = time.monotonic()
            if rt.lockstep and now >= period_end and not self.presence.check_link():
                # cut off from the router: the robots cannot answer; hold the tick (bounded)
                if not self.wait_router():
                    break
                period_end = time.monotonic() + rt.tick_timeout
                continue
            if now >= period_end:
                break
            if rt.lockstep and now - last_send >= rt.resend_after:
                # a fresh copy (new seq): a robot whose answer was lost answers again
                for k in self.alive - answered:
                    self.pub_obs[k].put(self.encode_obs(t, k, with_start=k in self._obs_start))
                self.pub_links.put(self._links)  # a broker (re)started mid-tick missed it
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

    def watch_liveliness(self, mid_tick: bool = False) -> None:
        """Robots lost (token gone: 0.25 s after a link closes, else after the lease) and back
        (`robot_agent --rejoin`); broker outages; router outages (`ir2swarm.runtime.presence`)."""
        came, went = self.presence.poll()
        for note in self.presence.drain_notes():
            self.log(f"tick {self.tick}: {note}")
        # went before came: a member in both is one process gone and the next come
        for (role, ident), gone in [(m, True) for m in went] + [(m, False) for m in came]:
            if not ident.isdigit():
                continue
            k = int(ident)
            if role == "broker" and k == 0:
                if gone and self.broker_up:
                    self.broker_up = False
                    self.broker_outages.append([self.tick, None])
                    self.log(f"tick {self.tick}: the comms broker is gone; robots run without radio")
                elif not gone and not self.broker_up:
                    self.broker_up = True
                    self.broker_outages[-1][1] = self.tick
                    self.log(f"tick {self.tick}: the comms broker is back")
            if role != "robot" or not 0 <= k < self.n:
                continue
            if gone and k in self.alive:
                self.alive.discard(k)
                self.status[k] = "lost"
                self.lost_tick[k], self.lost_at[k] = self.tick, time.time()
                self.log(f"tick {self.tick}: robot {k} is lost (liveliness token gone)")
            elif not gone and k not in self.alive and self.status[k] == "lost":
                self.alive.add(k)
                self.status[k] = "rejoined"
                self.rejoined_tick[k] = self.tick
                self.needs_start.add(k)
                self.log(f"tick {self.tick}: robot {k} rejoined")
                if mid_tick:  # it gets this tick's observation now, with the start
                    self._obs_start.add(k)
                    self.pub_obs[k].put(self.encode_obs(self.tick, k, with_start=True))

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
                           "collisions": r.collisions, "late_ticks": self.late[k], "status": status,
                           "lost_tick": self.lost_tick.get(k), "lost_at": self.lost_at.get(k),
                           "rejoined_tick": self.rejoined_tick.get(k)})
        ms = sorted(self.tick_ms)
        return {"map": self.gt.name, "seed": self.seed, "success": reason == "done", "steps": t, "reason": reason,
                "robots": robots, "tick_ms_median": ms[len(ms) // 2] if ms else None,
                "rejected": self.inbox.rejected, "rejected_by_reason": dict(self.inbox.rejected_by_reason),
                "duplicates": self.inbox.duplicates,
                "tick_ms_mean": sum(ms) / len(ms) if ms else None, "tick_trace": self.tick_trace,
                "broker_outages": self.broker_outages, "router_outages": self.presence.outages}


def serve(args: argparse.Namespace) -> int:
    world = World(args)
    with client_session(args.connect, process.credentials(args), lease=world.cfg.runtime.lease) as session:
        try:
            report = world.run(session)
        except RuntimeError as exc:
            process.log(ROLE, f"error: {exc}")
            process.write_report(args.out, ROLE, {"error": str(exc)})
            return 1
    process.write_report(args.out, ROLE, report)
    process.log(ROLE, f"finished: {report['reason']} after {report['steps']} steps")
    return 0 if report["reason"] in ("done", "max_steps", "stopped") else 1
