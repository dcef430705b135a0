"""`python -m robot_agent --id K`: one robot, never seeing the ground truth.

It keeps the same objects as the in-process evaluation (`Belief`, teammate records, the planner
from `ir2swarm.planners` via `team_planner`, so any registered planner runs here) and per tick:
takes its own scan and pose from the world, sends each teammate its radio says it is connected to
one `share` (belief delta since what that teammate holds, its fresh record, its teammate table for
information hopping, the planner's `share(peer)` payload) on its own transmit key, waits until the
broker reports the tick's deliveries done (lockstep), applies what arrived in sender order (beliefs,
records via `ir2swarm.sim.hop_records`, planner payloads), decides and answers the world.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import zenoh

from ir2swarm import wire
from ir2swarm.belief import Belief
from ir2swarm.eval.episode import team_planner
from ir2swarm.planners import ROBOT_PLANNERS, check_robot_planner
from ir2swarm.planners.base import RobotView
from ir2swarm.runtime import process, validate
from ir2swarm.runtime.defaults import DEFAULT_PLANNER
from ir2swarm.runtime.seeds import episode_seed_for_run
from ir2swarm.runtime.presence import REJOIN_PAUSE, WORLD_STOP_WAIT, Presence
from ir2swarm.runtime.session import Inbox, client_session, publisher
from ir2swarm.sim import TeammateRecord, hop_records
from robot_agent.resync import ResyncClient
from robot_agent.sharing import BeliefSharing, whole_belief_size

ROLE = "robot"


def build_parser() -> argparse.ArgumentParser:
    from ir2swarm.cliargs import ArgumentParser, non_negative_int

    p = ArgumentParser(prog="python -m robot_agent", description=__doc__.splitlines()[0])
    process.add_common_args(p)
    p.add_argument("--id", type=non_negative_int, required=True, help="robot id (0 .. n-1); required")
    p.add_argument("--planner", default=DEFAULT_PLANNER, help=f"one of {', '.join(sorted(ROBOT_PLANNERS))}")
    p.add_argument("--live", action="store_true", help="also stream the recording to a Rerun viewer")
    p.add_argument("--realtime", action="store_true", help="decide on each observation (the world free-runs)")
    p.add_argument("--rejoin", action="store_true",
                   help="come back into a running swarm after this robot was lost: pose from the world server, "
                        "belief restored from each teammate (resync) as it comes into radio range")
    p.add_argument("--hardware", action="store_true",
                   help="run one real robot instead (no world, no broker): --connect, --config robot.yaml; "
                        "see python -m robot_agent --hardware --help")
    return p


def main(argv: list[str] | None = None, parent_pid: int | None = None) -> int:
    import sys

    if "--hardware" in (sys.argv[1:] if argv is None else argv):  # a real robot: robot_agent.hardware
        from robot_agent import hardware

        return hardware.main(argv, parent_pid)
    return process.run_cli(serve, build_parser(), argv, parent_pid)


class Agent:
    def __init__(self, args: argparse.Namespace):
        self.cfg = process.load_run_config(args, {"runtime": {"lockstep": False}} if args.realtime else None)
        check_robot_planner(args.planner)
        if args.id < 0:
            raise process.ConfigError(f"--id: must be >= 0, got {args.id}")
        self.id = args.id
        self.name = f"{ROLE}-{self.id}"
        self.planner_name = args.planner
        self.seed = episode_seed_for_run(args.seed)
        self.keys = wire.Keys(args.run)
        self.outbox = wire.Outbox(ROLE, self.id, wire.incarnation_seq())
        c = self.cfg.comms
        # without impairments every member of a component ends a tick holding the same union, so a
        # teammate's cell count is ours (the simulator's records count after the merge, too)
        self.exact_sync = c.loss == 0 and c.latency_ticks == 0 and c.bandwidth_bytes_per_tick is None
        self.lockstep = self.cfg.runtime.lockstep
        # a rejoining robot records beside what its first process wrote (file sinks overwrite)
        self.recorder = process.make_recorder(args.run, self.name, args.out, live=args.live,
                                              file_name=f"{self.name}-rejoined" if args.rejoin else None)
        self.belief: Belief | None = None
        self.planner = None
        self.intent: dict = {}
        self.teammates: dict[int, TeammateRecord] = {}
        self.obs_tick = -1  # tick of the observation being worked on
        self.decided_tick = -1
        self.shares: dict[int, list[wire.Message]] = {}
        self.resyncs: ResyncClient | None = None  # our resync queries to teammates (after start)
        self.stats = {"shares_sent": 0, "shares_received": 0, "map_delta": 0, "graph_delta": 0,
                      "full_map_equivalent": 0, "resync_requests": 0, "resyncs": 0, "resync_refused": 0}
        self.plan_ms: list[float] = []
        # per decision [tick, plan ms, plan CPU ms, obs -> decision ms, its CPU ms] (`ir2swarm bench runtime`)
        self.plan_trace: list[list[float]] = []
        self.sent_belief: tuple | None = None  # (grid, version, shares) of this tick's shares
        self.obs_clock = (0.0, 0.0)  # (perf_counter, thread_time) when this tick's observation arrived
        self.stop_reason = None
        self.last_decision: bytes | None = None
        self.rejoin = bool(getattr(args, "rejoin", False))
        self.restored_from: set[int] = set()  # --rejoin: teammates asked for their whole belief
        self.broker_up = True  # lockstep waits for the broker's `delivered` only while it is up
        self.radio_from_tick = 0  # ... and from the tick after it came back
        self.gone_peers: set[int] = set()  # teammates whose liveliness token dropped
        self.stats.update(ticks_without_broker=0, peers_forgotten=0, shares_lost_with_broker=0)

    def log(self, msg: str) -> None:
        process.log(self.name, msg)

    # -- main loop -------------------------------------------------------------------------------
    def run(self, session: zenoh.Session) -> None:
        keys = self.keys
        self.session = session
        # the team and the map are known from the start message on (`start` sets them)
        inbox = Inbox(session, [keys.obs(self.id), keys.rx(self.id), keys.control], log=self.log,
                      context=validate.Context(keys), caps=wire.message_caps(self.cfg.runtime.max_message_bytes))
        self.inbox = inbox
        resync_q = session.declare_queryable(keys.resync(self.id), zenoh.handlers.FifoChannel(64))
        self.pub_tx = publisher(session, keys.tx(self.id))
        self.pub_decision = publisher(session, keys.decision(self.id))
        if self.rejoin:
            self.wait_for_predecessor(session)
        token = session.liveliness().declare_token(keys.token(ROLE, self.id))  # after the subscribers
        process.log_up(self.name)
        self.presence = Presence(session, keys.tokens, self.cfg.runtime.liveliness_grace)
        if self.rejoin:  # coming back mid-run: is the radio there at all?
            self.broker_up = any(r.ok is not None for r in session.liveliness().get(keys.token("broker", 0), timeout=1.0))
        joined = time.monotonic()
        try:
            while not process.stop_requested() and self.stop_reason is None:
                for key, msg in inbox.poll(0.05):
                    self.handle(key, msg)
                while (query := resync_q.try_recv()) is not None:
                    self.answer_resync(query)
                if self.resyncs is not None:
                    self.resyncs.poll()
                self.watch_liveliness()
                if self.rejoin and self.belief is None and time.monotonic() - joined > self.cfg.runtime.startup_timeout:
                    raise RuntimeError(f"no observation with the team's start from the world in "
                                       f"{self.cfg.runtime.startup_timeout:.0f} s (is the run still going?)")
        finally:
            token.undeclare()
            inbox.drain()  # judge (count) what is still queued; nothing is applied any more
        self.recorder.close()

    def wait_for_predecessor(self, session) -> None:
        """--rejoin: while this robot's previous process still holds its token (not yet noticed dead:
        up to `runtime.lease` away from loopback), wait, so the world sees it go and come back."""
        deadline = time.monotonic() + self.cfg.runtime.lease + self.cfg.runtime.startup_timeout
        key = self.keys.token(ROLE, self.id)
        said = False
        while not process.stop_requested():
            if not any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0)):
                time.sleep(REJOIN_PAUSE)  # so the world sees it gone, then us
                return
            if not said:
                self.log(f"robot {self.id}'s previous process is still up; waiting for it to go")
                said = True
            if time.monotonic() > deadline:
                raise RuntimeError(f"robot {self.id} is still running (its liveliness token is up); not rejoining")
            time.sleep(0.1)

    def watch_liveliness(self) -> None:
        """The world gone: stop (its clean end sends `stop` first). The broker gone: decide without
        the radio, and as messages in flight died with it, resend everything once it is back. A
        teammate back after it was gone: a new process, holding nothing of ours. Losses count only
        while we are linked to the router (`ir2swarm.runtime.presence`)."""
        came, went = self.presence.poll()
        for note in self.presence.drain_notes():
            self.log(f"tick {self.obs_tick}: {note}")
        for role, ident in went:
            if role == "broker" and self.broker_up:
                self.broker_up = False
                self.log(f"tick {self.obs_tick}: the comms broker is gone; deciding without radio")
                self.forget_peers(range(getattr(self, "n", 0)), incoming=False)
                if self.belief is not None and self.lockstep and self.obs_tick > self.decided_tick:
                    # this tick's shares died with it (or never left): no `delivered` is coming
                    self.stats["shares_lost_with_broker"] += len(self.connected)
                    self.finish_tick()
            elif role == "robot" and ident.isdigit() and int(ident) != self.id:
                self.gone_peers.add(int(ident))
        for role, ident in came:
            if role == "broker" and not self.broker_up:
                self.broker_up = True
                self.radio_from_tick = self.obs_tick + 1
                self.log(f"tick {self.obs_tick}: the comms broker is back")
            elif role == "robot" and ident.isdigit() and int(ident) in self.gone_peers:
                k = int(ident)
                self.gone_peers.discard(k)
                self.log(f"robot {k} is back; its next share from us is our whole belief and graph")
                self.forget_peers([k], incoming=True)
        if self.presence.gone_for("world") > WORLD_STOP_WAIT:  # no clean end's `stop` came after it
            self.stop_reason = "world gone"
        if self.presence.cut_off_for() > self.cfg.runtime.router_timeout:
            self.stop_reason = "router gone"

    def forget_peers(self, peers, incoming: bool) -> None:
        if self.belief is None:
            return
        for k in peers:
            if k != self.id:
                self.sharing.forget(k, incoming=incoming)
                self.planner.forget(k)
                self.stats["peers_forgotten"] += 1

    def handle(self, key: str, msg: wire.Message) -> None:
        if msg.kind == "stop" and msg.sender == "world/0":
            self.stop_reason = msg.body["reason"]
        elif msg.kind == "obs" and msg.sender == "world/0" and key == self.keys.obs(self.id):
            if msg.tick > self.obs_tick:
                self.on_obs(msg)
            elif msg.tick == self.decided_tick and self.last_decision is not None:
                self.pub_decision.put(self.last_decision)  # the world asks again: our answer was lost
        elif msg.kind == "share" and key == self.keys.rx(self.id) and msg.body["dst"] == self.id:
            if msg.sender_id != self.id:
                self.shares.setdefault(msg.tick, []).append(msg)
                if not self.lockstep:
                    self.finish_tick()
        elif msg.kind == "delivered" and msg.sender == "broker/0" and msg.tick == self.obs_tick:
            self.finish_tick()

    # -- one tick --------------------------------------------------------------------------------
    def on_obs(self, msg: wire.Message) -> None:
        self.obs_clock = (time.perf_counter(), time.thread_time())
        b = msg.body
        if self.belief is None:
            if b["start"] is None:
                return  # joined late: without the start message there is no team to plan with
            self.start(b["start"], msg.tick)
        t = self.obs_tick = msg.tick
        self.position = np.asarray(b["pose"], dtype=np.int32)
        self.distance = float(b["distance"])
        self.connected = sorted(int(m) for m in b["connected"] if 0 <= m < self.n and m != self.id)
        self.belief.observe(b["rows"], b["cols"], b["occupied"])
        if self.rejoin:
            for j in self.connected:
                if j not in self.restored_from:
                    self.restored_from.add(j)
                    self.resyncs.request(j)  # everything j knows (we hold nothing of it)
        radio = self.broker_up and t >= self.radio_from_tick
        if radio:
            self.share(t)
        else:  # shares wait (deltas resume from what each teammate holds); the tick_end lets a
            # broker that is back before we noticed close this tick instead of timing out on it
            self.stats["ticks_without_broker"] += 1
            self.pub_tx.put(self.outbox.encode("tick_end", t, {"sent": 0}))
        if not self.lockstep or not radio:
            self.finish_tick()

    def start(self, start: dict, tick: int) -> None:
        self.n = int(start["n_robots"])
        if self.id >= self.n:
            raise process.ConfigError(f"--id {self.id}: the world runs {self.n} robots")
        shape = tuple(start["shape"])
        self.belief = Belief(shape)
        self.inbox.context = validate.Context(self.keys, self.n, shape)
        self.sharing = BeliefSharing(self.belief)
        self.resyncs = ResyncClient(lambda: self.session, self.keys, self.id, self.sharing, self.stats, self.cfg.runtime.tick_timeout,
                                    on_bad=self.bad_resync,
                                    on_refused=self.refused_resync)
        self.planner = team_planner(self.planner_name, self.id, self.n, shape, self.cfg, self.seed)
        starts = np.asarray(start["starts"], dtype=np.int32)
        # the relative start positions are known to everybody (as in the simulator's reset)
        self.teammates = {k: TeammateRecord(starts[k].copy(), 0, 0, {}) for k in range(self.n) if k != self.id}
        self.log(f"{self.planner_name} planner, {self.n} robots, map {shape}"
                 + (f"; rejoining at tick {tick}" if self.rejoin else ""))
        if self.rejoin:
            # this tick's links went to the broker while we were lost, without us: it would never
            # send us its `delivered`, and we would hold the world's tick for its whole timeout
            self.radio_from_tick = tick + 1

    def refused_resync(self, j: int, err: str) -> None:
        self.log(f"robot {j} refused a resync: {err}")
        self.restored_from.discard(j)  # --rejoin: ask again next time we are connected

    def own_record(self, t: int) -> TeammateRecord:
        return TeammateRecord(self.position.copy(), t, self.belief.free_cells, dict(self.intent))

    def share(self, t: int) -> None:
        record = wire.record_to_wire(self.own_record(t))
        table = {k: wire.record_to_wire(r) for k, r in self.teammates.items()}
        for k in self.connected:
            belief = self.sharing.outgoing(k)
            graph, graph_bytes = self.planner.share(k), 0
            if graph is not None:  # same integers in narrower dtypes (the merge reads them as int64)
                graph, graph_bytes = wire.prepack({"nodes": wire.narrow_ints(graph["nodes"]),
                                                   "edges": wire.narrow_ints(graph["edges"])})
            body = {"dst": k, "belief": belief, "record": record, "teammates": table, "graph": graph}
            self.pub_tx.put(self.outbox.encode("share", t, body))
            self.stats["shares_sent"] += 1
            self.stats["map_delta"] += len(belief)
            self.stats["graph_delta"] += graph_bytes
        self.pub_tx.put(self.outbox.encode("tick_end", t, {"sent": len(self.connected)}))
        # whole maps instead: sized after the decision is out (off the tick's critical path), from
        # the belief as it was sent
        self.sent_belief = (self.belief.grid.copy(), self.belief.version, len(self.connected)) \
            if self.connected else None

    def finish_tick(self) -> None:
        t = self.obs_tick
        if t <= self.decided_tick or self.belief is None:
            return
        # this tick's shares, and older ones a delayed radio handed over only now; in sender order
        arrived = [m for k in sorted(self.shares) if k <= t for m in self.shares.pop(k)]
        arrived.sort(key=lambda m: (m.sender_id, m.seq))
        senders, gaps = [], False
        for m in arrived:
            j = m.sender_id
            try:
                delta = wire.belief_delta(m.body, self.belief.shape)
                if not self.sharing.incoming(j, delta):
                    gaps = True
                    self.resyncs.request(j)
            except (wire.WireError, ValueError) as exc:
                self.inbox.reject(getattr(exc, "reason", "malformed"), f"a share from robot {j}: {exc}")
                continue
            self.stats["shares_received"] += 1
            senders.append(m)
        self.hop(t, senders)
        if self.exact_sync and self.lockstep and not gaps and {m.sender_id for m in senders} == set(self.connected):
            self.sharing.settle(self.connected)  # each of them now holds what we hold
        for m in senders:  # the planners' bulky state, in sender order (as eval's exchange)
            if m.body["graph"] is not None:
                self.planner.receive(m.sender_id, m.body["graph"])
        self.decide(t)

    def hop(self, t: int, senders: list[wire.Message]) -> None:
        """Information hopping over this tick's component, by the simulator's own rule."""
        by_id = {}
        for m in senders:
            by_id.setdefault(m.sender_id, m)  # one per sender (free-running may bring several)
        fresh = {self.id: self.own_record(t)}
        tables = {self.id: self.teammates}
        for j, m in by_id.items():
            rec = wire.record_from_wire(m.body["record"])
            if self.exact_sync:
                rec = replace(rec, explored_cells=self.belief.free_cells)
            fresh[j] = rec
            tables[j] = {int(k): wire.record_from_wire(r) for k, r in m.body["teammates"].items()}
        hop_records(sorted(fresh), fresh, tables, self.n)

    def decide(self, t: int) -> None:
        view = RobotView(self.id, self.n, t, self.position.copy(), self.belief, self.teammates,
                         list(self.connected), self.distance, sensor_range=float(self.cfg.sim.sensor_range))
        t0, cpu0 = time.perf_counter(), time.thread_time()
        d = self.planner.decide(view)
        self.plan_ms.append((time.perf_counter() - t0) * 1e3)
        plan_cpu = (time.thread_time() - cpu0) * 1e3
        self.intent = dict(d.intent or {})
        target = None if d.target is None else (int(d.target[0]), int(d.target[1]))
        self.last_decision = self.outbox.encode("decision", t, {"target": target,
                                                                "free_cells": int(self.belief.free_cells)})
        self.pub_decision.put(self.last_decision)
        self.plan_trace.append([t, round(self.plan_ms[-1], 3), round(plan_cpu, 3),
                                round((time.perf_counter() - self.obs_clock[0]) * 1e3, 3),
                                round((time.thread_time() - self.obs_clock[1]) * 1e3, 3)])
        self.decided_tick = t
        if self.sent_belief is not None:
            grid, version, shares = self.sent_belief
            self.stats["full_map_equivalent"] += shares * whole_belief_size(grid, version)
            self.sent_belief = None
        self.record(t)

    def record(self, t: int) -> None:
        self.recorder.set_tick(t)
        self.recorder.scalars(self.id, explored_cells=self.belief.free_cells, distance=self.distance)
        self.recorder.rejections(self.inbox.rejected_by_reason)
        self.recorder.robot_belief(self.id, self.belief.grid)  # the recorder writes every few ticks
        g = getattr(getattr(self.planner, "graph", None), "combined", None)
        if g is not None and t % 5 == 0:
            coo = g.adjacency.tocoo()
            once = coo.row < coo.col
            edges = np.stack([coo.row[once], coo.col[once]], axis=1)
            route = list(getattr(self.planner, "route", []) or []) or None
            self.recorder.robot_graph(self.id, g.xy, edges, route)

    # -- resync ----------------------------------------------------------------------------------
    def bad_resync(self, j: int, why: str) -> None:
        self.inbox.reject(self.resyncs.last_reason, why)

    def answer_resync(self, query) -> None:
        """Serve a teammate's resync, but only over the radio we have now: to a connected teammate."""
        try:
            requester = wire.resync_asker(str(query.key_expr))
            since = int(query.parameters.get("since", "0"))
            if self.belief is None or requester not in getattr(self, "connected", []):
                query.reply_err(b"not connected")
                return
            body = {"belief": self.sharing.reply_resync(since)}
            query.reply(query.key_expr, self.outbox.encode("resync", max(self.obs_tick, 0), body))
        except ValueError as exc:
            query.reply_err(f"bad resync query: {exc}".encode())
        finally:
            query.drop()

    def report(self) -> dict:
        ms = sorted(self.plan_ms)
        return {"id": self.id, "planner": self.planner_name, "stop": self.stop_reason or "signal",
                "rejoined": self.rejoin, "restored_from": sorted(self.restored_from),
                "decisions": len(self.plan_ms), "plan_ms_median": ms[len(ms) // 2] if ms else None,
                "plan_trace": self.plan_trace,
                "rejected": self.inbox.rejected, "rejected_by_reason": dict(self.inbox.rejected_by_reason),
                "duplicates": self.inbox.duplicates,
                "gaps": self.sharing.gaps if self.belief is not None else 0, **self.stats}


def serve(args: argparse.Namespace) -> int:
    agent = Agent(args)
    with client_session(args.connect, process.credentials(args), lease=agent.cfg.runtime.lease) as session:
        try:
            agent.run(session)
        except RuntimeError as exc:
            agent.log(f"error: {exc}")
            return 1
    process.write_report(args.out, agent.name, agent.report())
    if agent.stop_reason == "world gone":
        agent.log("error: the world server is gone (its liveliness token dropped); stopping")
        return 3
    if agent.stop_reason == "router gone":
        agent.log(f"error: no Zenoh router for {agent.cfg.runtime.router_timeout:.0f} s; stopping")
        return 3
    agent.log(f"stopped ({agent.stop_reason or 'signal'}) after {len(agent.plan_ms)} decisions")
    return 0
