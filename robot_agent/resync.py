"""Resync queries of one robot: ask a teammate's queryable for its belief since a version, fold the
reply in when it arrives (polled from the robot's own loop, never in a callback). Shared by the
simulated agent and the hardware mode."""

from __future__ import annotations

from typing import Callable

from ir2swarm import wire


class ResyncClient:
    def __init__(self, session: Callable[[], object], keys: wire.Keys, robot_id: int, sharing, stats: dict,
                 timeout_s: float, on_bad: Callable[[int, str], None],
                 on_refused: Callable[[int, str], None] | None = None):
        """session: returns the owner's open Zenoh session when a query is made."""
        self.session, self.keys, self.robot_id = session, keys, robot_id
        self.sharing, self.stats, self.timeout_s = sharing, stats, timeout_s
        self.on_bad, self.on_refused = on_bad, on_refused
        self.pending: list = []  # (teammate, reply handler)
        self.last_reason = "malformed"  # wire.REASONS of the last bad reply (for on_bad's counters)

    def request(self, j: int) -> None:
        import zenoh

        since = self.sharing.resync_from(j)
        handler = self.session().get(f"{self.keys.resync(j, self.robot_id)}?since={since}",
                                   zenoh.handlers.FifoChannel(4), timeout=self.timeout_s)
        self.pending.append((j, handler))
        self.stats["resync_requests"] += 1

    def poll(self) -> None:
        keep = []
        for j, handler in self.pending:
            try:
                reply = handler.try_recv()
            except Exception:  # the query finished without a reply (timed out)
                continue
            if reply is None:
                keep.append((j, handler))
                continue
            if reply.ok is None:
                self.stats["resync_refused"] += 1
                if self.on_refused is not None:
                    err = reply.err.payload.to_bytes().decode(errors="replace") if reply.err is not None else "?"
                    self.on_refused(j, err)
                continue
            try:
                msg = wire.decode(reply.ok.payload.to_bytes())
                if msg.kind != "resync" or msg.sender != f"robot/{j}":
                    raise wire.WireError(f"unexpected {msg.kind} from {msg.sender}",
                                         "wrong_key" if msg.kind != "resync" else "spoofed")
                self.sharing.apply_resync(j, wire.belief_delta(msg.body, self.sharing.belief.shape))
                self.stats["resyncs"] += 1
                self.stats["resync_bytes"] = self.stats.get("resync_bytes", 0) + len(msg.raw)
            except (wire.WireError, ValueError) as exc:
                self.last_reason = getattr(exc, "reason", "malformed")
                self.on_bad(j, f"bad resync from robot {j}: {exc}")
        self.pending = keep
