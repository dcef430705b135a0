"""Who is up, from liveliness samples, around router outages of our own (no Zenoh: a fake session
and a fake clock, so every interleaving is exact)."""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace

import zenoh

from ir2swarm import wire
from ir2swarm.runtime.presence import LINK_NEWS_LAG, Presence

KEYS = wire.Keys("run1")
GRACE = 2.0


class FakeSession:
    """Just what Presence touches: a liveliness subscriber's queue and the router link."""

    def __init__(self):
        self.queue: deque = deque()
        self.linked = True
        self.info = SimpleNamespace(routers_zid=lambda: ["r"] if self.linked else [])
        sub = SimpleNamespace(try_recv=lambda: self.queue.popleft() if self.queue else None)
        self.liveliness = lambda: SimpleNamespace(declare_subscriber=lambda *a, **k: sub)

    def sample(self, kind, role, ident):
        self.queue.append(SimpleNamespace(key_expr=KEYS.token(role, ident), kind=kind))


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


PUT, DELETE = zenoh.SampleKind.PUT, zenoh.SampleKind.DELETE


def team(n=3):
    session, clock = FakeSession(), Clock()
    presence = Presence(session, KEYS.tokens, GRACE, clock=clock)
    for k in range(n):
        session.sample(PUT, "robot", k)
    came, went = presence.poll()
    assert sorted(came) == [("robot", str(k)) for k in range(n)] and went == []
    return session, clock, presence


def test_a_delete_while_linked_counts_at_once_and_a_put_after_it_is_a_new_process():
    session, clock, presence = team()
    clock.t += 0.1
    session.sample(DELETE, "robot", 1)
    session.sample(PUT, "robot", 1)  # e.g. a restarted process, same poll
    came, went = presence.poll()
    assert went == [("robot", "1")] and came == [("robot", "1")]


def test_deletes_from_our_outage_seen_by_check_link_between_polls_do_not_count():
    """The CI failure: the world's wait_router() saw the outage and the router back through
    check_link() alone, and the next poll took the outage's queued DELETEs for real losses."""
    session, clock, presence = team()
    session.linked = False
    assert not presence.check_link()
    for k in range(3):  # our link dropped: every remote token reads as gone
        session.sample(DELETE, "robot", k)
    clock.t += 3.0
    session.linked = True
    assert presence.check_link()  # the router is back (between polls)
    clock.t += 0.05
    came, went = presence.poll()
    assert went == [] and came == []
    assert presence.outages == 1
    clock.t += 0.5  # the robots reconnect a little after us
    for k in range(3):
        session.sample(PUT, "robot", k)
    assert presence.poll() == ([], [])
    clock.t += 10 * GRACE
    assert presence.poll() == ([], [])  # nobody was lost
    # the log says how long the outage lasted and the largest reconnection lag (grace's margin)
    assert presence.drain_notes() == ["lost the Zenoh router; waiting for it (runtime.router_timeout)",
                                      "the Zenoh router is back after 3.0 s",
                                      "back from the outage: robot-0, robot-1, robot-2 (at most 0.5 s after our link)"]
    assert presence.drain_notes() == []


def test_a_token_that_stays_away_after_our_outage_counts_once_grace_of_link_has_passed():
    session, clock, presence = team()
    session.linked = False
    session.sample(DELETE, "robot", 0)
    session.sample(DELETE, "robot", 2)
    assert presence.poll() == ([], [])
    clock.t += 20.0  # a long outage does not use up the grace: only time linked counts
    session.linked = True
    session.sample(PUT, "robot", 0)
    assert presence.poll() == ([], [])
    clock.t += GRACE - 0.1
    assert presence.poll() == ([], [])
    clock.t += 0.2
    assert presence.poll() == ([], [("robot", "2")])
    assert presence.drain_notes()[-1] == "robot 2 stayed away 2.0 s after our link: gone (runtime.liveliness_grace)"
    assert presence.gone_for("robot", 2) == 0.0
    clock.t += 1.0
    assert presence.gone_for("robot", 2) == 1.0


def test_a_delete_just_after_reconnecting_waits_for_the_grace():
    session, clock, presence = team()
    session.linked = False
    presence.poll()
    clock.t += 1.0
    session.linked = True
    presence.poll()  # the outage is over by this poll
    clock.t += 0.5
    session.sample(DELETE, "robot", 1)  # late news of our outage, or a real loss: wait and see
    assert presence.poll() == ([], [])
    clock.t += GRACE
    assert presence.poll() == ([], [("robot", "1")])
    clock.t += 0.1
    session.sample(DELETE, "robot", 0)  # steady again: after the news lag only
    assert presence.poll() == ([], [])
    clock.t += LINK_NEWS_LAG
    assert presence.poll() == ([], [("robot", "0")])
    assert presence.gone_for("robot", 0) == 0.0  # just reported
    assert presence.cut_off_for() == 0.0


def test_deletes_queued_before_the_session_knows_its_link_dropped_wait_for_the_grace():
    """The CI failure of session 36: a robot's poll found the world's and the broker's DELETEs
    while the session still listed the router, took them for real losses and stopped; the next
    poll saw the outage."""
    session, clock, presence = team()
    session.sample(PUT, "world", 0)
    assert presence.poll() == ([("world", "0")], [])
    clock.t += 0.1
    session.sample(DELETE, "world", 0)
    session.sample(DELETE, "robot", 1)
    assert presence.poll() == ([], [])  # the link still reads as up: not yet a loss
    clock.t += 0.05
    session.linked = False  # now the session knows
    assert presence.poll() == ([], [])
    clock.t += 1.0
    session.linked = True
    presence.poll()
    clock.t += 0.3
    session.sample(PUT, "world", 0)
    session.sample(PUT, "robot", 1)
    assert presence.poll() == ([], [])  # back from our outage: nobody lost, nobody new
    clock.t += 10 * GRACE
    assert presence.poll() == ([], [])
    assert presence.gone_for("world") == 0.0


def test_a_delete_then_a_put_on_a_steady_link_in_different_polls_is_a_new_process():
    """A robot rejoining with --rejoin: its predecessor's token goes, its own comes REJOIN_PAUSE
    later, both inside the news lag."""
    session, clock, presence = team()
    session.sample(DELETE, "robot", 2)
    assert presence.poll() == ([], [])
    clock.t += LINK_NEWS_LAG / 2
    session.sample(PUT, "robot", 2)
    assert presence.poll() == ([("robot", "2")], [("robot", "2")])
    assert presence.gone_for("robot", 2) == 0.0  # up again
    clock.t += LINK_NEWS_LAG
    assert presence.poll() == ([], [])
