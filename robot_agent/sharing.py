"""Belief sharing bookkeeping of one robot: deltas since what each teammate holds, gap detection.

`held[k]`: the version of our belief we last sent teammate k (k holds at least that, once it
arrived); a delta to k is labelled with it as its base. `have[j]`: the version of j's belief we
hold. A delta whose base is newer than `have[j]` means we missed one of j's messages: we still
merge it (merging is a max, never wrong), and ask j for everything since `have[j]` (a resync).
Merging never loses a cell, so this is exact.

`settle(peers)`: after a lossless lockstep tick in which we heard every member of our component,
each of them ends the tick holding the union, which is what we hold: so the cells we merged that
tick need not travel back. The next delta to such a peer starts after our post-merge version but
keeps its base label (`held[k]`), so the receiver's gap check is unchanged. Should a peer have
missed a teammate's share after all, it sees the gap on that teammate's next share and resyncs
from it (the cells came from there).
"""

from __future__ import annotations

import dataclasses
import zlib

import msgpack
import numpy as np

from ir2swarm.belief import DELTA_FORMAT, Belief, BeliefDelta, encode_delta


class BeliefSharing:
    def __init__(self, belief: Belief):
        self.belief = belief
        self.held: dict[int, int] = {}
        self.have: dict[int, int] = {}
        self._settled: dict[int, int] = {}  # peer -> our version it holds beyond held[peer] (settle)
        self.gaps = 0
        self.resyncs = 0

    def outgoing(self, peer: int) -> bytes:
        """The encoded delta for `peer`: every change since the version it was last sent (after
        what `settle` recorded it holds anyway)."""
        version = self.belief.version
        base = min(self.held.get(peer, 0), version)
        start = min(max(base, self._settled.pop(peer, base)), version)
        delta = self.belief.delta_since(start)
        if start != base:
            delta = dataclasses.replace(delta, base_version=base)
        self.held[peer] = version
        return encode_delta(delta)

    def settle(self, peers) -> None:
        """Every peer in `peers` holds our whole belief as it is now (see the module docstring)."""
        for k in peers:
            if k in self.held:
                self._settled[k] = self.belief.version

    def forget(self, peer: int, incoming: bool = False) -> None:
        """`peer` may hold none of what we sent (it restarted, or the radio went down with messages in
        flight): the next delta to it is our whole belief. `incoming`: its belief restarted too (a new
        process numbers versions from 0 again), so forget what we hold of it as well."""
        self.held.pop(peer, None)
        self._settled.pop(peer, None)
        if incoming:
            self.have.pop(peer, None)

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


def whole_belief_size(grid: np.ndarray, version: int) -> int:
    """Bytes of a whole belief sent the way deltas travel: `encode_delta(delta_since(0))`, byte for
    byte (every known cell is in that delta, every unknown one is 0 in its box), built from the
    grid's bounding box directly instead of gathering the change log (a few times cheaper)."""
    rows, cols = np.flatnonzero(grid.any(axis=1)), np.flatnonzero(grid.any(axis=0))
    if rows.size == 0:
        return len(encode_delta(BeliefDelta(grid.shape, 0, int(version), np.zeros(0, np.int64),
                                            np.zeros(0, np.uint8))))
    y0, x0 = int(rows[0]), int(cols[0])
    box = grid[y0:int(rows[-1]) + 1, x0:int(cols[-1]) + 1]
    bh, bw = box.shape
    patch = np.zeros(bh * bw + (-(bh * bw)) % 4, dtype=np.uint8)
    patch[:bh * bw] = box.reshape(-1)
    q = patch.reshape(-1, 4)
    packed = (q[:, 0] | (q[:, 1] << 2) | (q[:, 2] << 4) | (q[:, 3] << 6)).astype(np.uint8)
    h, w = grid.shape
    return len(msgpack.packb({"fmt": DELTA_FORMAT, "shape": [h, w], "base": 0, "version": int(version),
                              "box": [x0, y0, bw, bh], "cells": zlib.compress(packed.tobytes(), 6)},
                             use_bin_type=True))
