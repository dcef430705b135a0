"""Who of a run is up, from liveliness tokens, without being fooled by the router.

A token's DELETE means its process is gone only while we are linked to the router: when our own
link drops (a router restart), every remote token reads as gone at once, and comes back when the
link does and its owner has reconnected too. So a DELETE on a steady link (held since the last
poll and for `grace` seconds before it) counts once `LINK_NEWS_LAG` has passed with the link
still steady: the DELETEs an outage of ours causes can be queued before the session says the link
is down. A PUT of the same token in between is a new process (e.g. a broker restarted by launch).
A DELETE around an outage of ours counts only once the token has stayed away for `grace` seconds
of router connectivity (back within that time: it was an outage, not a loss). `grace` must exceed
the spread of the clients' reconnection times (`ir2swarm.runtime.session` retries every 0.5 s at
most).
"""

from __future__ import annotations

import time

import zenoh

from ir2swarm import wire

Member = tuple[str, str]  # (role, id) as in the token key
# s: how long a DELETE on a steady link waits for news of an outage of ours before it counts. A CI
# run saw a robot take the world's DELETE for a loss in the poll just before the router's; on
# loopback the two come within 1 ms of each other (8 router kills), so this leaves a wide margin
# for a descheduled runtime thread while a SIGKILLed robot is still noticed well inside a second
LINK_NEWS_LAG = 0.25
WORLD_STOP_WAIT = 0.5  # s: a world that ends cleanly sends `stop` just before its token goes
# s: a rejoining robot waits this long between its predecessor's token going and declaring its own,
# so the world (polling every tick, at most 50 ms apart) has its predecessor's DELETE before the
# new PUT: one process gone and the next come, rather than one token that never left
REJOIN_PAUSE = 0.5


def router_connected(session: zenoh.Session) -> bool:
    """Whether this client is linked to its router now."""
    return any(True for _ in session.info.routers_zid())


class Presence:
    """Polled from the owner's loop (never in a callback): `poll()` -> (came, went) since last time."""

    def __init__(self, session: zenoh.Session, key_expr: str, grace: float, clock=time.monotonic):
        self._session = session
        self._clock = clock
        self._sub = session.liveliness().declare_subscriber(key_expr, zenoh.handlers.FifoChannel(1024), history=True)
        self.grace = grace
        self.up: set[Member] = set()
        self._leaving: dict[Member, float] = {}  # member -> when its token went (around an outage)
        self._confirming: dict[Member, float] = {}  # member -> when its token went on a steady link
        self._gone_at: dict[Member, float] = {}  # member -> when it was reported gone (until it is back)
        now = clock()
        # linked from the start counts as linked for `grace` already: no outage of ours to blame
        self._linked_since: float | None = now - grace if router_connected(session) else None
        self.outage_since: float | None = None if self._linked_since is not None else now
        self.outages = 0  # router outages seen
        # what a log should say about our link and members back from an outage (the owner drains it)
        self.notes: list[str] = []
        self._outages_polled = 0  # outages seen by the last poll (check_link may see one between polls)

    def check_link(self) -> bool:
        """Note whether we are linked to the router now (an outage starting or ending); True if linked."""
        now = self._clock()
        if router_connected(self._session):
            if self._linked_since is None:
                if self.outage_since is not None:
                    self.notes.append(f"the Zenoh router is back after {now - self.outage_since:.1f} s")
                self._linked_since, self.outage_since = now, None
            return True
        if self._linked_since is not None:
            self._linked_since, self.outage_since = None, now
            self.outages += 1
            self.notes.append("lost the Zenoh router; waiting for it (runtime.router_timeout)")
        return False

    def poll(self) -> tuple[list[Member], list[Member]]:
        was_linked = self._linked_since is not None
        linked = self.check_link()
        now = self._clock()
        # no outage of ours since the last poll (one noticed by check_link() between polls counts
        # too: the DELETEs it caused may still be queued), and none just before it
        steady = (linked and was_linked and self.outages == self._outages_polled
                  and now - self._linked_since >= self.grace)
        self._outages_polled = self.outages
        if not steady:  # an outage of ours came after those DELETEs: they wait for the grace
            for member, since in self._confirming.items():
                self._leaving.setdefault(member, since)
            self._confirming.clear()
        came: list[Member] = []
        went: list[Member] = []
        back: dict[str, float] = {}  # members back from our outage -> seconds after our link
        while (sample := self._sub.try_recv()) is not None:
            member = wire.parse_token(str(sample.key_expr))
            if member is None:
                continue
            if sample.kind == zenoh.SampleKind.PUT:
                left = self._leaving.pop(member, None)
                if self._confirming.pop(member, None) is not None:  # gone and back on a steady link
                    self.up.discard(member)
                    went.append(member)
                    came.append(member)
                elif left is None and member not in self.up:
                    came.append(member)
                elif left is not None and self._linked_since is not None:
                    back[f"{member[0]}-{member[1]}"] = now - max(left, self._linked_since)
                self.up.add(member)
                self._gone_at.pop(member, None)
            elif member in self.up and steady and member not in self._leaving:
                self._confirming.setdefault(member, now)
            elif member in self.up and member not in self._confirming:
                self._leaving.setdefault(member, now)
        for member, since in list(self._confirming.items()):
            if now - since >= LINK_NEWS_LAG:  # steady all along (else moved to _leaving above)
                del self._confirming[member]
                self.up.discard(member)
                went.append(member)
        if self._linked_since is not None:
            for member, since in list(self._leaving.items()):
                if now - max(since, self._linked_since) >= self.grace:
                    del self._leaving[member]
                    self.up.discard(member)
                    went.append(member)
                    self.notes.append(f"{member[0]} {member[1]} stayed away {self.grace:.1f} s after our link: "
                                      "gone (runtime.liveliness_grace)")
        if back:  # the largest lag is the margin runtime.liveliness_grace has to cover
            self.notes.append(f"back from the outage: {', '.join(sorted(back))} "
                              f"(at most {max(back.values()):.1f} s after our link)")
        for member in went:
            if member not in self.up:  # not gone and back in this poll
                self._gone_at[member] = now
        return came, went

    def drain_notes(self) -> list[str]:
        notes, self.notes = self.notes, []
        return notes

    def gone_for(self, role: str, ident: int | str = 0) -> float:
        """Seconds since this member was reported gone (0 while up or never seen)."""
        since = self._gone_at.get((role, str(ident)))
        return 0.0 if since is None else self._clock() - since

    def cut_off_for(self) -> float:
        """Seconds since the router link dropped (0 while linked)."""
        return 0.0 if self.outage_since is None else self._clock() - self.outage_since
