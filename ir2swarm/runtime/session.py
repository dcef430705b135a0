"""Zenoh sessions the way every runtime process opens them, and a polled inbox.

Clients connect to one router with multicast scouting off, so every message passes the router and
nothing else on the network joins in. Subscribers receive into FIFO handler channels (no work in
Zenoh's callback threads); a process's own loop drains them through `Inbox.poll`.
"""

from __future__ import annotations

import json
import socket
import time
from collections import Counter
from contextlib import contextmanager
from typing import Iterator

import zenoh

from ir2swarm import wire
from ir2swarm.runtime import validate

RECONNECT = {"period_init_ms": 250, "period_max_ms": 500, "period_increase_factor": 2.0}
CHANNEL_CAPACITY = 4096  # messages per subscriber queue; a full queue back-pressures only that reader


def session_config(mode: str = "client", connect: str | None = None, listen: str | None = None,
                   security=None, lease: float | None = None) -> zenoh.Config:
    """security: None (plain TCP), a client's `security.Credentials` or the router's `security.RouterSecurity`."""
    if mode not in ("client", "peer", "router"):
        raise ValueError(f"zenoh mode {mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
        # back within half a second of the router (zenoh's default backs off to 4 s), so that after a
        # router restart every client is back well inside runtime.liveliness_grace of the others
        conf.insert_json5("connect/retry", json.dumps(RECONNECT))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps([listen]))
    if lease is not None:  # how long a silent peer counts as alive (runtime.lease); keep-alives at 1/4 of it
        conf.insert_json5("transport/link/tx/lease", json.dumps(max(1, int(lease * 1000))))
    if security is not None:
        from ir2swarm.runtime import security as sec

        sec.apply(conf, security, connect, listen)
    return conf


def free_loopback_endpoint() -> str:
    """A TCP endpoint on a port that was free a moment ago (the router binds it right after)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def open_router(endpoint: str, security=None, lease: float | None = None) -> zenoh.Session:
    return zenoh.open(session_config("router", listen=endpoint, security=security, lease=lease))


@contextmanager
def client_session(connect: str, security=None, lease: float | None = None) -> Iterator[zenoh.Session]:
    """A client session to the router at `connect`, closed on every exit path."""
    conf = session_config("client", connect=connect, security=security, lease=lease)
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        if security is None:
            raise
        # a refused TLS handshake or login looks like a router that never answers
        raise ConnectionError(f"no secure session to {connect}: no router there, or it refused our CA, "
                              f"certificate, user or password ({exc})") from None
    try:
        yield session
    finally:
        session.close()


def publisher(session: zenoh.Session, key: str):
    # DROP: a slow or vanished reader never stalls the sender (BLOCK would, then cut the link)
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP)


class Inbox:
    """Subscribers whose samples the owner's loop pulls: decoded, checked, deduplicated.

    A sample that fails to decode, breaks its kind's byte cap (`caps`), fails the run's checks
    (`context`: `ir2swarm.runtime.validate`, settable once the run is known) or replays an old
    message is dropped and counted in `rejected` (the total) and `rejected_by_reason`; it never
    raises. A resend of a message already taken counts in `duplicates`."""

    LOGGED_PER_REASON = 20  # then every 1000th: a flood must not flood the log too

    def __init__(self, session: zenoh.Session, keys: list[str], log=None, context=None,
                 caps: dict[str, int] | None = None):
        self._subs = [session.declare_subscriber(k, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)) for k in keys]
        self._dedupe = wire.Deduper()
        self.rejected = 0
        self.rejected_by_reason: Counter[str] = Counter()
        self.duplicates = 0
        self.context = context
        self.caps = wire.message_caps() if caps is None else dict(caps)
        self._key_caps: dict[str, int] = {}
        self._log = log

    def drain(self) -> list[tuple[str, wire.Message]]:
        out = []
        for sub in self._subs:
            while (sample := sub.try_recv()) is not None:
                key = str(sample.key_expr)
                msg = self._decode(key, sample.payload.to_bytes())
                if msg is not None:
                    out.append((key, msg))
        return out

    def poll(self, timeout: float) -> list[tuple[str, wire.Message]]:
        """Whatever arrived, waiting up to `timeout` seconds for the first message."""
        deadline = time.monotonic() + timeout
        pause = 0.0002
        while True:
            got = self.drain()
            if got or time.monotonic() >= deadline:
                return got
            time.sleep(pause)
            pause = min(pause * 2, 0.005)

    def reject(self, reason: str, why: str = "") -> None:
        """Count one rejected message (also for checks its owner makes after `poll`)."""
        self.rejected += 1
        self.rejected_by_reason[reason] += 1
        n = self.rejected_by_reason[reason]
        if self._log is not None and (n <= self.LOGGED_PER_REASON or n % 1000 == 0):
            self._log(f"rejected ({reason}, {n} so far): {why}")

    def _key_cap(self, key: str) -> int:
        """The most bytes anything on `key` may have: the largest cap of the kinds it carries."""
        if key not in self._key_caps:
            kinds = validate.kinds_on(self.context, key) if self.context is not None else None
            caps = [self.caps[k] for k in kinds] if kinds is not None else list(self.caps.values())
            self._key_caps[key] = max(caps, default=0)
        return self._key_caps[key]

    def _decode(self, key: str, raw: bytes) -> wire.Message | None:
        try:
            if len(raw) > self._key_cap(key):
                raise wire.WireError(f"{len(raw)} bytes, more than anything on this key may have", "oversized")
            msg = wire.decode(raw, self.caps)
            whole = validate.check(self.context, key, msg) if self.context is not None else True
        except wire.WireError as exc:
            self.reject(exc.reason, f"on {key}: {exc}")
            return None
        except Exception as exc:  # a check that tripped over input it did not foresee: still a rejection
            self.reject("malformed", f"on {key}: {type(exc).__name__}: {exc}")
            return None
        # after the checks: a bad message must not use up a seq, nor one checked in part (the
        # broker's shares) move the sender's newest on
        verdict = self._dedupe.verdict(msg, ordered=whole)
        if verdict == "duplicate":
            self.duplicates += 1
            return None
        if verdict is not None:
            self.reject(verdict, f"on {key}: {msg.kind} {msg.sender} seq {msg.seq} tick {msg.tick}")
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
