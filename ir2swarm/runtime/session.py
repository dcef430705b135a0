"""Zenoh sessions the way every runtime process opens them, and a polled inbox.

Clients connect to one router with multicast scouting off, so every message passes the router and
nothing else on the network joins in. Subscribers hand each sample to one bounded queue (the
callback only enqueues: no Zenoh call, no decoding, never blocks); a process's own loop drains it
through `Inbox.poll`, which wakes the moment a sample arrives (sleep-polling several channels cost
up to 5 ms per hop, and a lockstep tick has four hops).
"""

from __future__ import annotations

import json
import queue
import socket
import time
from contextlib import contextmanager
from typing import Iterator

import zenoh

from ir2swarm import wire

CHANNEL_CAPACITY = 4096  # samples an Inbox holds undrained; beyond that it drops (never blocks Zenoh)


def session_config(mode: str = "client", connect: str | None = None, listen: str | None = None) -> zenoh.Config:
    if mode not in ("client", "peer", "router"):
        raise ValueError(f"zenoh mode {mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    # no shared-memory transport: each process would map (and touch) a 16 MB pool for messages over
    # 3 KB, RSS that buys nothing for the few-KB messages of a run through one loopback router
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps([listen]))
    return conf


def free_loopback_endpoint() -> str:
    """A TCP endpoint on a port that was free a moment ago (the router binds it right after)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def open_router(endpoint: str) -> zenoh.Session:
    return zenoh.open(session_config("router", listen=endpoint))


@contextmanager
def client_session(connect: str) -> Iterator[zenoh.Session]:
    """A client session to the router at `connect`, closed on every exit path."""
    session = zenoh.open(session_config("client", connect=connect))
    try:
        yield session
    finally:
        session.close()


def publisher(session: zenoh.Session, key: str):
    # DROP: a slow or vanished reader never stalls the sender (BLOCK would, then cut the link)
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP)


class Inbox:
    """Subscribers whose samples the owner's loop pulls: decoded, checked, deduplicated.

    A sample that fails to decode is counted in `rejected` and dropped; it never raises. When the
    owner falls `CHANNEL_CAPACITY` samples behind, newer samples are dropped and counted in
    `overflowed` (the callback must not block Zenoh's threads)."""

    def __init__(self, session: zenoh.Session, keys: list[str], log=None):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._subs = [session.declare_subscriber(k, self._enqueue) for k in keys]
        self._dedupe = wire.Deduper()
        self.rejected = 0
        self.duplicates = 0
        self.overflowed = 0
        self._log = log

    def _enqueue(self, sample) -> None:  # Zenoh's thread: enqueue only
        if self._queue.qsize() >= CHANNEL_CAPACITY:
            self.overflowed += 1
            return
        self._queue.put(sample)

    def drain(self) -> list[tuple[str, wire.Message]]:
        out = []
        while True:
            try:
                sample = self._queue.get_nowait()
            except queue.Empty:
                return out
            self._take(sample, out)

    def poll(self, timeout: float) -> list[tuple[str, wire.Message]]:
        """Whatever arrived, waiting up to `timeout` seconds for the first message."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                sample = self._queue.get(timeout=max(deadline - time.monotonic(), 0.0))
            except queue.Empty:
                return []
            out: list[tuple[str, wire.Message]] = []
            self._take(sample, out)
            out.extend(self.drain())
            if out or time.monotonic() >= deadline:  # (a rejected or duplicate sample: wait on)
                return out

    def _take(self, sample, out: list) -> None:
        msg = self._decode(sample)
        if msg is not None:
            out.append((str(sample.key_expr), msg))

    def _decode(self, sample) -> wire.Message | None:
        try:
            msg = wire.decode(sample.payload.to_bytes())
        except wire.WireError as exc:
            self.rejected += 1
            if self._log is not None:
                self._log(f"rejected a message on {sample.key_expr}: {exc}")
            return None
        if not self._dedupe.fresh(msg):
            self.duplicates += 1
            return None
        return msg


def wait_for_tokens(session: zenoh.Session, keys: wire.Keys, wanted: set[tuple[str, str]], timeout: float,
                    should_stop=lambda: False) -> set[tuple[str, str]]:
    """Block until every (role, id) in `wanted` has a liveliness token; returns those still missing."""
    deadline = time.monotonic() + timeout
    missing = set(wanted)
    while missing and time.monotonic() < deadline and not should_stop():
        missing = wanted - alive(session, keys)
        if missing:
            time.sleep(0.05)
    return missing


def alive(session: zenoh.Session, keys: wire.Keys, timeout: float = 1.0) -> set[tuple[str, str]]:
    """(role, id) of every process of this run whose liveliness token is up."""
    found = set()
    for reply in session.liveliness().get(keys.tokens, timeout=timeout):
        if reply.ok is not None and (parsed := wire.parse_token(str(reply.ok.key_expr))) is not None:
            found.add(parsed)
    return found
