"""Belief sharing bookkeeping of one robot: deltas since what each teammate holds, gap detection.

`held[k]`: the version of our belief we last sent teammate k (k holds at least that, once it
arrived). `have[j]`: the version of j's belief we hold. A delta whose base is newer than `have[j]`
means we missed one of j's messages: we still merge it (merging is a max, never wrong), and ask j for
everything since `have[j]` (a resync). Merging never loses a cell, so this is exact.
"""

from __future__ import annotations

from ir2swarm.belief import Belief, BeliefDelta, encode_delta


class BeliefSharing:
    def __init__(self, belief: Belief):
        self.belief = belief
        self.held: dict[int, int] = {}
        self.have: dict[int, int] = {}
        self.gaps = 0
        self.resyncs = 0

    def outgoing(self, peer: int) -> bytes:
        """The encoded delta for `peer`: every change since the version it was last sent."""
        delta = self.belief.delta_since(min(self.held.get(peer, 0), self.belief.version))
        self.held[peer] = self.belief.version
        return encode_delta(delta)

    def incoming(self, sender: int, delta: BeliefDelta) -> bool:
        """Merge a teammate's delta; False when it shows a gap (then `resync_from(sender)`)."""
        self.belief.apply_delta(delta)
        have = self.have.get(sender, 0)
        if delta.base_version <= have:
            self.have[sender] = max(have, delta.version)
            return True
        self.gaps += 1
        return False

    def resync_from(self, sender: int) -> int:
        """The version to ask `sender` for everything after."""
        return self.have.get(sender, 0)

    def reply_resync(self, since: int) -> bytes:
        """What a teammate that holds our version `since` is missing (all of it if we lack that base)."""
        since = since if 0 <= since <= self.belief.version else 0
        return encode_delta(self.belief.delta_since(since))

    def apply_resync(self, sender: int, delta: BeliefDelta) -> None:
        self.belief.apply_delta(delta)
        if delta.base_version <= self.have.get(sender, 0):
            self.have[sender] = max(self.have.get(sender, 0), delta.version)
            self.resyncs += 1
