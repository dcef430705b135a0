"""Who of a run is up, from liveliness tokens, without being fooled by the router.

A token's DELETE means its process is gone only while we are linked to the router: when our own
link drops (a router restart), every remote token reads as gone at once, and comes back when the
link does. So a departure counts once the token has stayed away for `grace` seconds of router
connectivity; a token back within that time was a flap, not a loss. A restarted process (a robot
rejoining) waits out its predecessor's token and then `grace` more before declaring its own, so
it is always seen leaving and coming back.
"""

from __future__ import annotations

import time

import zenoh

from ir2swarm import wire

Member = tuple[str, str]  # (role, id) as in the token key


def router_connected(session: zenoh.Session) -> bool:
    """Whether this client is linked to its router now."""
    return any(True for _ in session.info.routers_zid())


class Presence:
    """Polled from the owner's loop (never in a callback): `poll()` -> (came, went) since last time."""

    def __init__(self, session: zenoh.Session, key_expr: str, grace: float):
        self._session = session
        self._sub = session.liveliness().declare_subscriber(key_expr, zenoh.handlers.FifoChannel(1024), history=True)
        self.grace = grace
        self.up: set[Member] = set()
        self._leaving: dict[Member, float] = {}  # member -> when its token went
        self._linked_since: float | None = time.monotonic() if router_connected(session) else None
        self.outage_since: float | None = None if self._linked_since is not None else time.monotonic()
        self.outages = 0  # router outages seen

    def check_link(self) -> bool:
        """Note whether we are linked to the router now (an outage starting or ending); True if linked."""
        now = time.monotonic()
        if router_connected(self._session):
            if self._linked_since is None:
                self._linked_since, self.outage_since = now, None
            return True
        if self._linked_since is not None:
            self._linked_since, self.outage_since = None, now
            self.outages += 1
        return False

    def poll(self) -> tuple[list[Member], list[Member]]:
        now = time.monotonic()
        self.check_link()
        came: list[Member] = []
        while (sample := self._sub.try_recv()) is not None:
            member = wire.parse_token(str(sample.key_expr))
            if member is None:
                continue
            if sample.kind == zenoh.SampleKind.PUT:
                if self._leaving.pop(member, None) is None and member not in self.up:
                    came.append(member)
                self.up.add(member)
            elif member in self.up:
                self._leaving.setdefault(member, now)
        went: list[Member] = []
        if self._linked_since is not None:
            for member, since in list(self._leaving.items()):
                if now - max(since, self._linked_since) >= self.grace:
                    del self._leaving[member]
                    self.up.discard(member)
                    went.append(member)
        return came, went

    def is_up(self, role: str, ident: int | str = 0) -> bool:
        return (role, str(ident)) in self.up

    def cut_off_for(self) -> float:
        """Seconds since the router link dropped (0 while linked)."""
        return 0.0 if self.outage_since is None else time.monotonic() - self.outage_since
