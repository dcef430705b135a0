"""`python -m comms_broker`: the radio between robots.

Robots publish on their own transmit keys (`ir2/<run>/radio/tx/<k>`), which only the broker
subscribes to; each robot subscribes only to its own receive key, so the radio is enforced by the
key space. The world sends the tick's link matrix (the comms model evaluated on the ground truth and
the true poses); the broker forwards a message from robot i to robot k only when a multi-hop route
joins them (`ir2swarm.comms.routes`), counting the relays. With impairments configured (loss,
latency, bandwidth) every hop goes through `ir2swarm.comms.Channel`, one hop per tick (store and
forward). In lockstep it handles tick t once the links and every live robot's `tick_end` are in
(or `runtime.tick_timeout` passed), forwards in (sender, seq) order, then tells each robot
`delivered`, after which the robot knows it has everything of tick t.
"""

from __future__ import annotations

import argparse
import struct
import time

import numpy as np

from ir2swarm import wire
from ir2swarm.comms import Channel, LinkImpairments, components, routes
from ir2swarm.runtime import process, validate
from ir2swarm.runtime.presence import WORLD_STOP_WAIT, Presence
from ir2swarm.runtime.session import Inbox, client_session, publisher

ROLE = "broker"
_DST = struct.Struct("<I")


def build_parser() -> argparse.ArgumentParser:
    from ir2swarm.cliargs import ArgumentParser

    p = ArgumentParser(prog="python -m comms_broker", description=__doc__.splitlines()[0])
    process.add_common_args(p)
    p.add_argument("--realtime", action="store_true", help="forward at once with the latest links (no lockstep)")
    return p


def main(argv: list[str] | None = None, parent_pid: int | None = None) -> int:
    return process.run_cli(serve, build_parser(), argv, parent_pid)


class Broker:
    def __init__(self, args: argparse.Namespace):
        overrides = {"runtime": {"lockstep": False}} if args.realtime else None
        self.cfg = process.load_run_config(args, overrides)
        c = self.cfg.comms
        self.impaired = c.loss > 0 or c.latency_ticks > 0 or c.bandwidth_bytes_per_tick is not None
        rng = np.random.default_rng(np.random.SeedSequence([int(args.seed), 0xB0]))
        self.channel = Channel(LinkImpairments(c.loss, c.latency_ticks, c.bandwidth_bytes_per_tick), rng,
                               max_queue_ticks=self.cfg.runtime.max_queue_ticks) if self.impaired else None
        self.keys = wire.Keys(args.run)
        self.outbox = wire.Outbox(ROLE, 0, wire.incarnation_seq())
        self.links: dict[int, tuple[np.ndarray, list[int], float]] = {}  # tick -> (links, robots, arrival)
        self.pending: dict[int, list[wire.Message]] = {}
        self.ended: dict[int, set[int]] = {}
        self.done_tick = -1
        self.latest: tuple[np.ndarray, list[int], int] | None = None  # free-running: newest links
        self.pub_rx: dict[int, object] = {}
        self.stats = {"sent": 0, "delivered": 0, "dropped": 0, "relayed": 0, "rejected": 0, "late": 0,
                      "unreachable": 0, "ticks": 0}
        self.stop_reason = None
        self.first_tick: int | None = None  # first tick this broker saw (> 0 after a restart mid-run)

    def log(self, msg: str) -> None:
        process.log(ROLE, msg)

    def run(self, session) -> None:
        keys = self.keys
        self.session = session
        # the team size is learnt from the world's first links (the broker is not told it)
        self.inbox = inbox = Inbox(session, [keys.tx("*"), keys.links, keys.control], log=self.log,
                                   context=validate.Context(keys), caps=wire.message_caps(self.cfg.runtime.max_message_bytes))
        token = session.liveliness().declare_token(keys.token(ROLE, 0))
        presence = Presence(session, keys.token("world", 0), self.cfg.runtime.liveliness_grace)
        process.log_up(ROLE)
        try:
            while not process.stop_requested() and self.stop_reason is None:
                for key, msg in inbox.poll(0.05):
                    self.handle(key, msg)
                self.flush()
                presence.poll()
                for note in presence.drain_notes():
                    self.log(note)
                if presence.gone_for("world") > WORLD_STOP_WAIT and self.stop_reason is None:  # no `stop` came
                    self.stop_reason = "world gone"
                elif presence.cut_off_for() > self.cfg.runtime.router_timeout:
                    self.stop_reason = "router gone"
        finally:
            token.undeclare()
            inbox.drain()  # judge (count) what is still queued; nothing is forwarded any more
            self.stats["rejected"] = inbox.rejected
            self.stats["rejected_by_reason"] = dict(inbox.rejected_by_reason)

    def rx(self, k: int):
        if k not in self.pub_rx:
            self.pub_rx[k] = publisher(self.session, self.keys.rx(k))
        return self.pub_rx[k]

    def handle(self, key: str, msg: wire.Message) -> None:
        if msg.kind == "stop" and msg.sender == "world/0":
            self.stop_reason = msg.body["reason"]
        elif msg.kind == "links" and msg.sender == "world/0" and key == self.keys.links:
            links = np.asarray(msg.body["links"], bool)
            if links.shape[0] != links.shape[1]:
                self.inbox.reject("out_of_bounds", f"links {links.shape}")
                return
            if self.inbox.context.n_robots is None:
                self.inbox.context.n_robots = links.shape[0]
            if self.cfg.runtime.lockstep:
                if msg.tick > self.done_tick and msg.tick not in self.links:  # (the world resends a slow tick's)
                    self.links[msg.tick] = (links, list(msg.body["robots"]), time.monotonic())
                    if self.first_tick is None:
                        self.first_tick = msg.tick
            elif self.latest is None or msg.tick > self.latest[2]:
                self.latest = (links, list(msg.body["robots"]), msg.tick)
                if self.channel is not None:  # free-running: the channel's clock is the world's tick
                    self.hand_over(links, routes(links), msg.tick, {})
        elif msg.kind in ("share", "tick_end") and msg.sender.startswith("robot/"):
            src = msg.sender_id
            if key != self.keys.tx(src):  # a robot may only transmit as itself
                self.inbox.reject("spoofed", f"{msg.sender} on {key}")
                return
            if msg.tick <= self.done_tick and self.cfg.runtime.lockstep:
                self.stats["late"] += 1
                return
            if msg.kind == "tick_end":
                self.ended.setdefault(msg.tick, set()).add(src)
            else:
                self.stats["sent"] += 1
                if self.cfg.runtime.lockstep:
                    self.pending.setdefault(msg.tick, []).append(msg)
                elif self.latest is not None:
                    self.forward([msg], *self.latest)
                else:
                    self.stats["dropped"] += 1  # no links known yet: nobody is in range

    def flush(self) -> None:
        """Lockstep: handle every tick whose links and senders are all in (or timed out), in order."""
        if not self.cfg.runtime.lockstep:
            return
        for t in sorted(self.links):
            links, robots, arrived = self.links[t]
            complete = set(robots) <= self.ended.get(t, set())
            if not complete and time.monotonic() - arrived < self.cfg.runtime.tick_timeout:
                return  # later ticks wait for this one
            if not complete:
                self.log(f"tick {t}: no tick_end from {sorted(set(robots) - self.ended.get(t, set()))}")
            counts = self.forward(self.pending.pop(t, []), links, robots, tick=t)
            for comp in components(links):
                for k in comp:
                    if k in robots:
                        body = {"members": comp, "count": counts.get(k, 0)}
                        self.rx(k).put(self.outbox.encode("delivered", t, body))
            del self.links[t]
            self.ended.pop(t, None)
            self.done_tick = t
            self.stats["ticks"] += 1
        for t in [t for t in self.pending if t <= self.done_tick]:
            self.stats["late"] += len(self.pending.pop(t))
        for t in [t for t in self.ended if t <= self.done_tick]:
            del self.ended[t]

    def forward(self, batch: list[wire.Message], links: np.ndarray, robots: list[int],
                tick: int | None = None) -> dict[int, int]:
        """Send a batch on its way; returns messages handed to each robot now. tick None: free-running."""
        n = links.shape[0]
        table = routes(links)
        counts: dict[int, int] = {}
        for msg in sorted(batch, key=lambda m: (m.sender_id, m.seq)):
            src, dst = msg.sender_id, int(msg.body["dst"])
            if not (0 <= src < n and 0 <= dst < n) or src == dst or not table.reachable(src, dst):
                self.stats["dropped"] += 1
                self.stats["unreachable"] += 1
            elif self.channel is None:
                self.rx(dst).put(msg.raw)
                counts[dst] = counts.get(dst, 0) + 1
                self.stats["delivered"] += 1
                self.stats["relayed"] += int(table.hops[src, dst]) - 1
            else:  # impaired: store and forward, hop by hop, through the lossy, delayed, capped channel
                now = tick if tick is not None else self.latest[2]
                self.channel.send(src, int(table.next_hop[src, dst]), _DST.pack(dst) + msg.raw, now)
        if self.channel is not None and tick is not None:
            self.hand_over(links, table, tick, counts)
        return counts

    def hand_over(self, links: np.ndarray, table, tick: int, counts: dict[int, int]) -> None:
        """One channel tick: deliver what arrives, queue relayed messages on their next hop."""
        for _a, b, item in self.channel.deliver(tick, links):
            (dst,) = _DST.unpack_from(item)
            if b == dst:
                self.rx(dst).put(item[_DST.size:])
                counts[dst] = counts.get(dst, 0) + 1
                self.stats["delivered"] += 1
            elif table.reachable(b, dst):
                self.stats["relayed"] += 1
                self.channel.send(b, int(table.next_hop[b, dst]), item, tick)
            else:
                self.stats["dropped"] += 1
                self.stats["unreachable"] += 1

    def report(self) -> dict:
        s = dict(self.stats)
        if self.channel is not None:
            s["dropped"] += self.channel.stats.dropped_loss + self.channel.stats.dropped_expired
            s["dropped_loss"] = self.channel.stats.dropped_loss
            s["dropped_expired"] = self.channel.stats.dropped_expired
        s["stop"] = self.stop_reason or "signal"
        s["first_tick"] = self.first_tick
        return s


def serve(args: argparse.Namespace) -> int:
    broker = Broker(args)
    with client_session(args.connect, process.credentials(args), lease=broker.cfg.runtime.lease) as session:
        broker.run(session)
    process.write_report(args.out, ROLE, broker.report())
    if broker.inbox.rejected_by_reason:  # the broker records nothing else: its rejections, once
        recorder = process.make_recorder(args.run, ROLE, args.out)
        recorder.set_tick(max(broker.done_tick, 0))
        recorder.rejections(broker.inbox.rejected_by_reason)
        recorder.close()
    if broker.stop_reason in ("world gone", "router gone"):
        broker.log(f"error: {'the world server is gone' if broker.stop_reason == 'world gone' else 'no Zenoh router'}; stopping")
        return 3
    broker.log(f"stopped ({broker.stop_reason or 'signal'}): {broker.report()}")
    return 0
