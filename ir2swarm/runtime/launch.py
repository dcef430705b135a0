"""`ir2swarm launch`: a router, the world server, the comms broker and N robot agents, each its
own OS process (multiprocessing `spawn`: a fresh interpreter that opens its own Zenoh session).

The router is a Python Zenoh session in router mode on a free loopback port, unless `--connect`
names an external one. RUN_DIR gets `processes.json` (as soon as every process is up),
each process's log, report and recording, `summary.json` and the merged `recording.rrd`.
Stops cleanly when the world finishes, on Ctrl-C and when any process dies: every child is
reaped (terminate, then kill after `runtime.grace` seconds).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import re
import signal
import sys
import time
from pathlib import Path

import zenoh

from ir2swarm import wire
from ir2swarm.cliargs import existing_file, non_negative_int, output_dir, positive_float, positive_int
from ir2swarm.config import ConfigError, load_config
from ir2swarm.maps import KINDS
from ir2swarm.runtime.defaults import DEFAULT_PLANNER
from ir2swarm.runtime.session import Inbox, alive, free_loopback_endpoint, open_router, session_config
from ir2swarm.runtime.summary import build_summary

MODULES = {"world": "world_server.server", "broker": "comms_broker.broker", "robot": "robot_agent.agent"}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "launch", help="run a swarm as separate processes over Zenoh (router, world, broker, robots)",
        description="Run one episode as separate processes over Zenoh. Ctrl-C stops every process; "
                    "RUN_DIR/summary.json then says \"interrupted\": true and the exit code is 130.")
    p.add_argument("--robots", type=positive_int, help="team size (default: sim.n_robots, 4)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--map", metavar="FILE", type=existing_file,
                     help="map file (PNG, ROS YAML, .npy) (default: a generated map, see --kind)")
    src.add_argument("--kind", choices=KINDS, help="generate a map of this kind (default: hybrid)")
    p.add_argument("--planner", default=DEFAULT_PLANNER, help=f"planner of every robot (default: {DEFAULT_PLANNER})")
    p.add_argument("--comms", choices=["signal", "proximity"], help="communication model (default: comms.model, signal)")
    p.add_argument("--max-steps", type=positive_int, help="step budget (default: sim.max_steps, 196)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="as eval --seed: the run is eval's episode 0")
    p.add_argument("--config", metavar="YAML", type=existing_file, help="preset for every process (default: built-in values)")
    p.add_argument("--connect", metavar="ENDPOINT",
                   help="use this Zenoh router instead of starting one (default: a router on a free loopback port)")
    p.add_argument("--out", metavar="RUN_DIR", type=output_dir, help="logs, reports, summary.json (default: runs/<timestamp>)")
    p.add_argument("--realtime", type=positive_float, metavar="HZ",
                   help="free-run at HZ ticks/s (default: lockstep, each tick waits for every robot)")
    p.add_argument("--view", action="store_true", help="also stream live to a Rerun viewer")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--secure", action="store_true", help="TLS, per-process logins and a router ACL on loopback "
                   "(throwaway credentials in RUN_DIR/secure/; docs/security.md)")
    p.set_defaults(func=launch_command)


def launch_command(args: argparse.Namespace) -> int:
    from ir2swarm.planners import check_robot_planner

    check_robot_planner(args.planner)
    overrides = {"sim": {k: v for k, v in (("n_robots", args.robots), ("max_steps", args.max_steps)) if v is not None}}
    cfg = load_config(args.config, {k: v for k, v in overrides.items() if v})
    if args.secure and args.connect:
        raise ConfigError("--secure makes its own router and credentials: it does not combine with --connect")
    if args.map:  # a bad map or model fails here with one line, not as a child's exit during startup
        from ir2swarm.maps import load_map

        load_map(args.map)
    if args.planner == "ir2":
        from ir2swarm.config import planner_params
        from ir2swarm.policy import load_model

        load_model(planner_params(cfg, "ir2").get("checkpoint") or None)
    for key, value in (("sim.n_robots", cfg.sim.n_robots), ("sim.max_steps", cfg.sim.max_steps)):
        if value < 1:
            raise ConfigError(f"{key}: must be >= 1, got {value}")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out or f"runs/{stamp}")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create {run_dir} ({exc.strerror or exc})") from None
    run_id = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{run_dir.name}-{stamp}")[:64]
    code = Launch(args, cfg, run_dir, run_id).run()
    # summary.json carries "interrupted" as a flag too, not only as the stop reason's text
    path = run_dir / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return code
    if isinstance(summary, dict) and "interrupted" not in summary:
        summary["interrupted"] = summary.get("reason") == "interrupted"
        path.write_text(json.dumps(summary, indent=1))
    return code


class Launch:
    def __init__(self, args, cfg, run_dir: Path, run_id: str):
        self.args, self.cfg, self.run_dir, self.run_id = args, cfg, run_dir, run_id
        self.n = cfg.sim.n_robots
        self.keys = wire.Keys(run_id)
        self.children: dict[tuple[str, int], mp.Process] = {}
        self._gone: dict[tuple[str, int], float] = {}
        self.lost: dict[tuple[str, int], int] = {}  # robots that died mid-run -> exit code
        self.world_stopped = False  # the world sent its stop: clean exits of the others are expected
        self.broker_restarts = 0
        self.credentials: dict = {}  # process name -> security.Credentials, with --secure

    def argv(self, role: str, ident: int, endpoint: str) -> list[str]:
        a = self.args
        common = ["--connect", endpoint, "--run", self.run_id, "--seed", str(a.seed), "--out", str(self.run_dir)]
        if self.credentials:  # the directory of this process's files (no password on the command line)
            common += ["--secure", str(self.credentials[role if role != "robot" else f"robot-{ident}"].user_dir)]
        if a.config:
            common += ["--config", a.config]
        if role == "world":
            extra = ["--map", a.map] if a.map else ["--kind", a.kind or "hybrid"]
            extra += ["--robots", str(self.n)]
            if a.max_steps is not None:
                extra += ["--max-steps", str(a.max_steps)]
            if a.comms:
                extra += ["--comms", a.comms]
            if a.realtime is not None:
                extra += ["--realtime", str(a.realtime)]
            if a.view:
                extra += ["--live"]
        elif role == "broker":
            extra = ["--realtime"] if a.realtime is not None else []
        else:
            extra = ["--id", str(ident), "--planner", a.planner] + (["--live"] if a.view else [])
            extra += ["--realtime"] if a.realtime is not None else []
        return common + extra

    def run(self) -> int:
        a, rt = self.args, self.cfg.runtime
        # Ctrl-C / SIGTERM: a flag the loops check (the children get the terminal's SIGINT too)
        self.interrupted = False

        def interrupt(*_args) -> None:
            self.interrupted = True

        old_handlers = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
        router = None
        endpoint = a.connect
        if not endpoint:
            endpoint = free_loopback_endpoint()
            security = None
            if getattr(a, "secure", False):
                endpoint, security = self.make_credentials(endpoint)
            router = open_router(endpoint, security, lease=rt.lease)
            session = router  # the router session also serves launch's own subscriptions
        else:
            session = zenoh.open(session_config("client", connect=endpoint))
        code, reason = 1, "failed"
        t_start = time.monotonic()
        try:
            inbox = Inbox(session, [self.keys.progress, self.keys.control])
            self.start_children(endpoint)
            ok = self.wait_up(session, rt.startup_timeout)
            if ok:
                self.write_processes()
                reason = self.follow(inbox)
            else:
                reason = "interrupted" if self.interrupted else "startup failed"
            code = 0 if reason == "finished" else 130 if reason == "interrupted" else 1
        except KeyboardInterrupt:
            reason, code = "interrupted", 130
        finally:
            # ask them all to stop (the world then sends its stop); when the world died, the others
            # notice by themselves (its liveliness token) and exit with their own message and code
            world = self.children.get(("world", 0))
            world_died = world is not None and world.exitcode not in (None, 0)
            for p in self.children.values():
                if p.is_alive() and reason != "finished" and not world_died:
                    p.terminate()
            self.stop_children(rt.grace)
            for sig, handler in old_handlers.items():
                signal.signal(sig, handler)
            wall = time.monotonic() - t_start
            try:
                session.close()
            except Exception:
                pass
        summary = build_summary(self.run_dir, self.run_id, self.children_info(), reason, wall,
                                broker_restarts=self.broker_restarts)
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
        if reason == "interrupted":  # stop now; `ir2swarm view RUN_DIR` merges the per-process files
            print(f"recordings left per process in {self.run_dir} (ir2swarm view merges them)", file=sys.stderr)
        else:
            self.merge_recordings()
        failed = [f"{r}-{i}: exit {p.exitcode}" for (r, i), p in self.children.items()
                  if p.exitcode not in (0, None) and reason != "interrupted" and (r, i) not in self.lost]
        lost = [f"robot-{i}" for (_r, i) in self.lost]
        print(f"{reason}: success={summary['success']} steps={summary['steps']} in {wall:.1f} s; "
              f"{self.run_dir / 'summary.json'}" + (f"; failed: {', '.join(failed)}" if failed else "")
              + (f"; lost: {', '.join(lost)}" if lost else "")
              + (f"; broker restarted {self.broker_restarts}x" if self.broker_restarts else ""),
              file=sys.stderr)
        if code == 0 and failed:
            code = 1
        return code

    def make_credentials(self, tcp_endpoint: str):
        """Throwaway CA and logins under RUN_DIR/secure/, the router's TLS endpoint and settings."""
        from ir2swarm.runtime import security

        names = ["world", "broker"] + [f"robot-{k}" for k in range(self.n)]
        router, self.credentials = security.make_loopback_credentials(self.run_dir / "secure", names)
        acl = security.acl_rules(self.run_id, names)
        return security.tls_endpoint(tcp_endpoint), security.RouterSecurity(router, acl)

    def start_children(self, endpoint: str) -> None:
        self.endpoint = endpoint
        for role, ident in [("broker", 0)] + [("robot", k) for k in range(self.n)] + [("world", 0)]:
            self.spawn(role, ident)

    def spawn(self, role: str, ident: int) -> None:
        from ir2swarm.runtime.process import child_entry
        import os

        name = role if role != "robot" else f"robot-{ident}"
        log_path = str(self.run_dir / f"{name}.log")  # appended to: a restarted broker keeps its history
        p = mp.get_context("spawn").Process(target=child_entry, name=name, daemon=True,
                                            args=(MODULES[role], self.argv(role, ident, self.endpoint), log_path,
                                                  os.getpid()))
        p.start()
        self.children[(role, ident)] = p

    def dead_child(self, running: bool = False) -> str | None:
        """Why the run must stop, or None. At startup any death is fatal. While the world runs
        (`running`), a robot that dies is lost, not fatal (the world carries on without it and it
        may rejoin); a dead broker is restarted up to `runtime.broker_restarts` times; the world's
        death is always fatal, and is named first when several died together (it is the cause).
        The world's stop makes the others exit a moment before the world itself: a clean exit
        gets `runtime.grace` seconds before it counts."""
        now = time.monotonic()
        world = self.children[("world", 0)]
        order = {"world": 0, "broker": 1, "robot": 2}
        for (role, ident), p in sorted(self.children.items(), key=lambda kv: (order[kv[0][0]], kv[0][1])):
            if p.exitcode is None or (role, ident) in self.lost:
                continue
            if self.world_stopped and role != "world" and p.exitcode in (0, 3):
                continue  # told to stop (0), or saw the world go before its stop arrived (3)
            if p.exitcode == 0 and role != "world" and now - self._gone.setdefault((role, ident), now) <= self.cfg.runtime.grace:
                continue
            if running and world.exitcode is None and role == "robot":
                self.lost[(role, ident)] = p.exitcode
                print(f"\nwarning: robot-{ident} exited with {p.exitcode}; the others go on. Bring it back "
                      f"with: python -m robot_agent --rejoin {' '.join(self.argv('robot', ident, self.endpoint))}",
                      file=sys.stderr)
                continue
            if running and world.exitcode is None and role == "broker":
                if self.broker_restarts < self.cfg.runtime.broker_restarts:
                    self.broker_restarts += 1
                    print(f"\nwarning: the comms broker exited with {p.exitcode}; restarting it "
                          f"({self.broker_restarts}/{self.cfg.runtime.broker_restarts})", file=sys.stderr)
                    self._gone.pop((role, ident), None)
                    self.spawn("broker", 0)
                    self.write_processes()
                    continue
                return f"broker-0 exited with {p.exitcode} (restarted {self.broker_restarts} times already)"
            if p.exitcode != 0:
                return f"{role}-{ident} exited with {p.exitcode}"
            if role != "world" and world.exitcode is None:
                return f"{role}-{ident} exited while the world was running"
        return None

    def wait_up(self, session, timeout: float) -> bool:
        wanted = {(r, str(i)) for r, i in self.children}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.interrupted:
                return False
            if (dead := self.dead_child()) is not None:
                print(f"error: {dead} during startup (see its log in {self.run_dir})", file=sys.stderr)
                return False
            if wanted <= alive(session, self.keys, timeout=0.5):
                return True
            time.sleep(0.1)
        print(f"error: processes not up after {timeout:.0f} s", file=sys.stderr)
        return False

    def write_processes(self) -> None:
        procs = [{"role": r, "id": i, "pid": p.pid} for (r, i), p in self.children.items()]
        info = {"run": self.run_id, "connect": self.endpoint, "processes": procs}
        (self.run_dir / "processes.json").write_text(json.dumps(info, indent=1))

    def follow(self, inbox: Inbox) -> str:
        """Progress bar until the world finishes; 'finished' or why the run stopped early."""
        world = self.children[("world", 0)]
        bar = None
        if not self.args.no_progress:
            from tqdm import tqdm

            bar = tqdm(total=self.cfg.sim.max_steps if self.args.max_steps is None else self.args.max_steps,
                       desc="tick", unit="tick", file=sys.stderr, dynamic_ncols=True)
        last = 0
        try:
            while True:
                for _key, msg in inbox.poll(0.1):
                    if msg.kind == "stop" and msg.sender == "world/0":
                        self.world_stopped = True  # the others now exit on their own: not a fault
                    if msg.kind == "progress" and bar is not None:
                        bar.update(max(0, msg.tick - last))
                        last = max(last, msg.tick)
                        b = msg.body
                        bar.set_postfix(explored=f"{b['explored']:.1f}%", links=b["links"], refresh=False)
                if self.interrupted:
                    return "interrupted"
                if (dead := self.dead_child(running=True)) is not None:
                    print(f"\nerror: {dead}; stopping the run", file=sys.stderr)
                    return "process died"
                if world.exitcode == 0:
                    return "finished"
        finally:
            if bar is not None:
                bar.close()

    def stop_children(self, grace: float) -> None:
        """Let children exit on their own (the world's stop), then terminate, then kill; reap all."""
        deadline = time.monotonic() + grace
        for p in self.children.values():
            p.join(max(0.0, deadline - time.monotonic()))
        late = [name for name, p in self.named_children() if p.is_alive()]
        if late:  # say who held the stop up: the user waits on it, and a test shows it
            print(f"\nwarning: {', '.join(late)} still running {grace:.0f} s after the stop; terminating",
                  file=sys.stderr)
        for p in self.children.values():
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + grace
        for p in self.children.values():
            p.join(max(0.0, deadline - time.monotonic()))
        stuck = [name for name, p in self.named_children() if p.is_alive()]
        if stuck:
            print(f"warning: {', '.join(stuck)} ignored SIGTERM for {grace:.0f} s; killing", file=sys.stderr)
        for p in self.children.values():
            if p.is_alive():
                p.kill()
                p.join(2.0)

    def named_children(self):
        return [(f"{r}-{i}" if r == "robot" else r, p) for (r, i), p in self.children.items()]

    def children_info(self) -> dict:
        return {name: {"pid": p.pid, "exitcode": p.exitcode} for name, p in self.named_children()}

    def merge_recordings(self) -> None:
        files = sorted(str(f) for f in self.run_dir.glob("*.rrd") if f.name != "recording.rrd")
        if not files:
            return
        try:
            from ir2swarm.recording import merge_recordings
        except ImportError:
            return
        try:
            merge_recordings(files, str(self.run_dir / "recording.rrd"))
        except Exception as exc:  # the run's results stand without the recording
            print(f"warning: could not merge recordings: {exc}", file=sys.stderr)
