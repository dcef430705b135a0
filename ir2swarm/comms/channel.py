"""Connectivity graph helpers and an impaired message channel.

* :func:`components` / :func:`component_labels`: multi-hop connected components of a link graph.
* :func:`routes` -> :class:`RouteTable`: BFS shortest-hop next-hop table so the broker can relay.
* :class:`LinkImpairments` + :class:`Channel`: per-directed-link FIFO queues with loss, latency and
  a per-tick bandwidth cap, used by the simulator and the comms broker.

Channel semantics (all in ticks; ``deliver`` is meant to be called once per tick, ticks increasing):

* **loss** -- decided once, at :meth:`Channel.send`: the message is dropped with probability
  ``loss`` (one ``rng.random()`` draw per send when ``loss > 0``, none otherwise).
* **latency** -- a message sent at tick ``t`` is deliverable from tick ``t + latency_ticks`` on
  (latency 0: the same tick's ``deliver`` can hand it over).
* **bandwidth** -- each directed link moves at most ``bandwidth_bytes_per_tick`` bytes per
  ``deliver`` call, FIFO.  Bytes are credited to the head message, so a message bigger than the cap
  accumulates credit over several ticks and is handed over whole on the tick its last byte arrives:
  a message of ``S`` bytes on an otherwise idle up link takes ``ceil(S / cap)`` ticks.  Credit left
  over after a message completes flows on to the next ready message in the same tick; credit not
  used in a tick is lost (no bursting after idle ticks).  A partially transferred message keeps its
  progress if the link goes down (resumable transfer).  ``None``: unlimited.
* **down links** -- a deliverable message whose link is down stays queued; once its link has been
  down for ``max_queue_ticks`` ticks in a row (counted from the first ``deliver`` that saw it
  deliverable on a down link; an up link resets the count) it is dropped.  The bound exists because
  the traffic is map / graph deltas and positions: by the time a link comes back, later messages
  supersede stale ones, and unbounded queues would replay a burst of outdated state (and grow
  without limit while robots are apart).

Everything is deterministic given the rng: iteration is over links in sorted (src, dst) order.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

__all__ = [
    "Channel",
    "ChannelStats",
    "LinkImpairments",
    "RouteTable",
    "component_labels",
    "components",
    "routes",
]


def _as_adjacency(adjacency: Any) -> np.ndarray:
    adj = np.asarray(adjacency, dtype=bool)
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
        raise ValueError(f"adjacency must be a square bool matrix, got shape {adj.shape}")
    return adj


# ----------------------------------------------------------------------------------------------
# components and routes
# ----------------------------------------------------------------------------------------------


def component_labels(adjacency: np.ndarray) -> np.ndarray:
    """int[n] component id per robot (links taken as undirected, multi-hop).

    Ids are numbered 0, 1, ... in order of each component's smallest member, so robot 0 is always
    in component 0.  The diagonal is ignored.
    """
    adj = _as_adjacency(adjacency)
    n = adj.shape[0]
    und = adj | adj.T
    labels = np.full(n, -1, dtype=np.int64)
    nxt = 0
    for s in range(n):
        if labels[s] >= 0:
            continue
        labels[s] = nxt
        frontier = np.zeros(n, dtype=bool)
        frontier[s] = True
        while frontier.any():
            reach = und[frontier].any(axis=0) & (labels < 0)
            labels[reach] = nxt
            frontier = reach
        nxt += 1
    return labels


def components(adjacency: np.ndarray) -> list[list[int]]:
    """Connected components (multi-hop), each sorted, the list sorted by first member."""
    labels = component_labels(adjacency)
    out: list[list[int]] = [[] for _ in range(int(labels.max()) + 1 if labels.size else 0)]
    for i, c in enumerate(labels.tolist()):
        out[c].append(i)
    return out


@dataclass(frozen=True)
class RouteTable:
    """Shortest-hop routes over a link graph.

    next_hop[s, d]: the neighbour of ``s`` to forward to for ``d`` (``s`` itself when ``d == s``,
    -1 when unreachable).  hops[s, d]: hop count (0 on the diagonal, -1 when unreachable).
    adjacency[u, v] means u can send to v (a directed graph is allowed; links() are symmetric).
    Ties between equally short paths go to the lowest-index neighbour first found by BFS.
    """

    next_hop: np.ndarray
    hops: np.ndarray

    @property
    def n(self) -> int:
        return int(self.next_hop.shape[0])

    def reachable(self, src: int, dst: int) -> bool:
        return bool(self.hops[src, dst] >= 0)

    def route(self, src: int, dst: int) -> list[int] | None:
        """Nodes from src to dst inclusive (``[src]`` when equal), following next_hop; None if cut off."""
        if not (0 <= src < self.n and 0 <= dst < self.n):
            raise IndexError(f"route({src}, {dst}) outside 0..{self.n - 1}")
        if self.hops[src, dst] < 0:
            return None
        path = [int(src)]
        node = int(src)
        while node != dst:
            node = int(self.next_hop[node, dst])
            path.append(node)
        return path


def routes(adjacency: np.ndarray) -> RouteTable:
    """BFS from every node; O(n * (n + e)), fine for swarm sizes."""
    adj = _as_adjacency(adjacency).copy()
    np.fill_diagonal(adj, False)
    n = adj.shape[0]
    nbrs = [np.flatnonzero(adj[u]).tolist() for u in range(n)]
    next_hop = np.full((n, n), -1, dtype=np.int64)
    hops = np.full((n, n), -1, dtype=np.int64)
    for s in range(n):
        next_hop[s, s] = s
        hops[s, s] = 0
        q: deque[int] = deque()
        for v in nbrs[s]:
            next_hop[s, v] = v
            hops[s, v] = 1
            q.append(v)
        while q:
            u = q.popleft()
            for v in nbrs[u]:
                if hops[s, v] < 0:
                    hops[s, v] = hops[s, u] + 1
                    next_hop[s, v] = next_hop[s, u]
                    q.append(v)
    return RouteTable(next_hop=next_hop, hops=hops)


# ----------------------------------------------------------------------------------------------
# impairments and the channel
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkImpairments:
    """Per-directed-link impairments: loss probability in [0, 1), latency and bandwidth in ticks."""

    loss: float = 0.0
    latency_ticks: int = 0
    bandwidth_bytes_per_tick: int | None = None

    def __post_init__(self) -> None:
        try:
            loss = float(self.loss)
        except (TypeError, ValueError):
            raise ValueError(f"loss must be a number in [0, 1), got {self.loss!r}") from None
        if not (0.0 <= loss < 1.0):
            raise ValueError(f"loss must be in [0, 1), got {self.loss!r}")
        object.__setattr__(self, "loss", loss)
        object.__setattr__(self, "latency_ticks", _non_negative_int("latency_ticks", self.latency_ticks))
        if self.bandwidth_bytes_per_tick is not None:
            bw = _non_negative_int("bandwidth_bytes_per_tick", self.bandwidth_bytes_per_tick)
            if bw == 0:
                raise ValueError("bandwidth_bytes_per_tick must be > 0 (or None for unlimited)")
            object.__setattr__(self, "bandwidth_bytes_per_tick", bw)

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> LinkImpairments:
        """Build from a config mapping; raises ValueError naming an unknown key."""
        known = {f.name for f in fields(cls)}
        for key in cfg:
            if key not in known:
                raise ValueError(f"unknown link impairment {key!r}; allowed: {sorted(known)}")
        return cls(**cfg)


def _non_negative_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be a non-negative int, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be a non-negative int, got {value!r}")
    return int(value)


@dataclass
class ChannelStats:
    sent: int = 0  # send() calls
    dropped_loss: int = 0  # dropped at send time (loss)
    dropped_expired: int = 0  # dropped after waiting max_queue_ticks on a down link
    delivered: int = 0
    bytes_delivered: int = 0


@dataclass
class _Message:
    payload: bytes
    ready_tick: int
    remaining: int
    down_since: int | None = None


@dataclass
class Channel:
    """Per-directed-link FIFO message queues with loss, latency and bandwidth (module docstring).

    ``rng`` may be None only when ``impairments.loss == 0`` (nothing is ever drawn then).
    """

    impairments: LinkImpairments = field(default_factory=LinkImpairments)
    rng: np.random.Generator | None = None
    max_queue_ticks: int = 10
    stats: ChannelStats = field(default_factory=ChannelStats, init=False)
    _queues: dict[tuple[int, int], deque[_Message]] = field(default_factory=dict, init=False, repr=False)
    _last_tick: int | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.impairments, LinkImpairments):
            raise TypeError("impairments must be a LinkImpairments")
        if self.rng is None and self.impairments.loss > 0:
            raise ValueError("a lossy Channel needs a numpy.random.Generator (rng)")
        self.max_queue_ticks = _non_negative_int("max_queue_ticks", self.max_queue_ticks)

    def reset(self) -> None:
        """Drop everything queued and zero the stats (new episode); the rng is kept."""
        self._queues.clear()
        self._last_tick = None
        self.stats = ChannelStats()

    def pending(self, src: int | None = None, dst: int | None = None) -> int:
        """Number of queued messages (optionally only on src -> dst)."""
        if src is not None and dst is not None:
            return len(self._queues.get((src, dst), ()))
        return sum(len(q) for q in self._queues.values())

    def send(self, src: int, dst: int, payload: bytes, tick: int) -> bool:
        """Queue ``payload`` on src -> dst at ``tick``; False when it was lost (loss draw)."""
        src = _non_negative_int("src", src)
        dst = _non_negative_int("dst", dst)
        if src == dst:
            raise ValueError(f"send from robot {src} to itself")
        if not isinstance(payload, (bytes, bytearray, memoryview)):
            raise TypeError(f"payload must be bytes, got {type(payload).__name__}")
        tick = int(tick)
        self.stats.sent += 1
        loss = self.impairments.loss
        if loss > 0 and self.rng.random() < loss:  # type: ignore[union-attr]
            self.stats.dropped_loss += 1
            return False
        data = bytes(payload)
        msg = _Message(data, tick + self.impairments.latency_ticks, len(data))
        self._queues.setdefault((src, dst), deque()).append(msg)
        return True

    def deliver(self, tick: int, links: np.ndarray) -> list[tuple[int, int, bytes]]:
        """Hand over what arrives at ``tick`` over the up links ``links[src, dst]``.

        Returns ``(src, dst, payload)`` in sorted (src, dst) order, FIFO within a link.  A link whose
        endpoint lies outside ``links`` counts as down.  Ticks must strictly increase between calls.
        """
        tick = int(tick)
        if self._last_tick is not None and tick <= self._last_tick:
            raise ValueError(f"deliver(tick={tick}) after tick {self._last_tick}: once per tick")
        self._last_tick = tick
        up = np.asarray(links, dtype=bool)
        n = up.shape[0] if up.ndim == 2 else 0
        cap = self.impairments.bandwidth_bytes_per_tick
        out: list[tuple[int, int, bytes]] = []
        for key in sorted(self._queues):
            q = self._queues[key]
            if not q:
                continue
            src, dst = key
            if src < n and dst < up.shape[1] and up[src, dst]:
                budget = math.inf if cap is None else cap
                while q and q[0].ready_tick <= tick:
                    msg = q[0]
                    if msg.remaining <= budget:
                        budget -= msg.remaining
                        q.popleft()
                        out.append((src, dst, msg.payload))
                        self.stats.delivered += 1
                        self.stats.bytes_delivered += len(msg.payload)
                    else:
                        msg.remaining -= int(budget)
                        break
                for msg in q:  # an up link resets the outage count of whatever is still queued
                    if msg.ready_tick <= tick:
                        msg.down_since = None
            else:
                keep: deque[_Message] = deque()
                for msg in q:
                    if msg.ready_tick <= tick:
                        if msg.down_since is None:
                            msg.down_since = tick
                        if tick - msg.down_since >= self.max_queue_ticks:
                            self.stats.dropped_expired += 1
                            continue
                    keep.append(msg)
                self._queues[key] = keep
        return out
