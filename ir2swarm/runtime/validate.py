"""Checks of a decoded message against the run it arrives in (pure: no Zenoh, no I/O).

`wire.decode` knows only the envelope and each kind's schema. Here the receiver's `Context` (the
run's key space, team size and map shape, once known) decides the rest, raising
`wire.WireError(reason)`:

* spoofed: the sender is not in the roster (world/0, broker/0, robot/0..n-1, driver/0..n-1) or may
  not send on that key (only robot k transmits on radio/tx/k, only the world on world/...);
* wrong_key: a kind the key does not carry (a decision on an obs key), or a share on robot k's
  receive key addressed to someone else;
* out_of_bounds: a cell, pose, target, record, graph node or belief delta outside the map, a robot
  id outside the team, a links matrix of another size;
* early: a share that needs the map shape before the receiver knows it (the robot has not had
  its start message yet; a lost share is recovered through resync).

Keys outside the runtime's key space (a hardware robot's own pose/grid keys) get the roster check
only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ir2swarm import wire
from ir2swarm.wire import WireError

_CELL_FIELDS = ("goal", "heading", "target", "route", "tour", "frontier")  # intent fields that hold map points


@dataclass
class Context:
    keys: wire.Keys
    n_robots: int | None = None  # None until known (a robot learns it from its start message)
    shape: tuple[int, int] | None = None  # (rows, cols) of the map

    def in_team(self, k: int) -> bool:
        return k >= 0 and (self.n_robots is None or k < self.n_robots)


def _fail(reason: str, why: str) -> None:
    raise WireError(why, reason)


# -- which key carries what from whom -----------------------------------------------------------

def route(ctx: Context, key: str) -> tuple[dict[str, Callable[[str], bool]], int | None, bool] | None:
    """(kind -> may this sender send it here, the robot the key belongs to or None, whether its
    receiver applies what comes (a robot) rather than forwards it (the broker)) for a key of this
    run's data space; None for a key outside it. WireError(wrong_key): a key nobody listens on."""
    prefix = ctx.keys.base + "/"
    if not key.startswith(prefix):
        return None
    parts = key[len(prefix):].split("/")

    def robot_id(text: str) -> int:
        if not (text.isascii() and text.isdigit()) or not ctx.in_team(int(text)):
            _fail("wrong_key", f"no robot {text!r} in this run ({key})")
        return int(text)

    def world(sender: str) -> bool:
        return sender == "world/0"

    if parts[0] == "world" and len(parts) == 3 and parts[1] == "obs":
        return {"obs": world}, robot_id(parts[2]), True
    if parts[0] == "world" and len(parts) == 2 and parts[1] in ("links", "progress", "control"):
        return {{"links": "links", "progress": "progress", "control": "stop"}[parts[1]]: world}, None, False
    if parts[0] == "robot" and len(parts) == 3 and parts[2] == "decision":
        k = robot_id(parts[1])
        return {"decision": lambda s: s == f"robot/{k}"}, k, False
    if parts[0] == "radio" and len(parts) == 3 and parts[1] in ("tx", "rx"):
        k = robot_id(parts[2])
        if parts[1] == "tx":
            return {"share": lambda s: s == f"robot/{k}", "tick_end": lambda s: s == f"robot/{k}"}, k, False
        return {"share": lambda s: s.startswith("robot/") and s != f"robot/{k}",
                "delivered": lambda s: s == "broker/0"}, k, True
    if parts[0] == "team" and len(parts) == 3:
        k, j = robot_id(parts[1]), robot_id(parts[2])
        return {"share": lambda s: s == f"robot/{j}"}, k, True
    _fail("wrong_key", f"no process listens on {key}")
    return None


def kinds_on(ctx: Context, key: str) -> tuple[str, ...] | None:
    """The kinds `key` carries (None: any kind; () for a key nobody listens on)."""
    try:
        r = route(ctx, key)
    except WireError:
        return ()
    return None if r is None else tuple(r[0])


# -- the check ------------------------------------------------------------------------------------

def check(ctx: Context, key: str, msg: wire.Message) -> bool:
    """Raise WireError(reason) unless `msg` may arrive on `key` in this run and fits its map.
    Returns whether it was checked whole: False for a share the broker forwards unread (the robot
    it is for checks its map bounds), which must then not count as the sender's newest message."""
    role, ident = msg.sender.split("/")
    if (role in ("world", "broker") and ident != "0") or (role in ("robot", "driver") and not ctx.in_team(int(ident))):
        _fail("spoofed", f"{msg.sender} is not in this run's roster")
    r = route(ctx, key)
    if r is None:
        return True
    senders, owner, applies = r
    if msg.kind not in senders:
        _fail("wrong_key", f"{key} does not carry {msg.kind}")
    if not senders[msg.kind](msg.sender):
        _fail("spoofed", f"{msg.sender} may not send {msg.kind} on {key}")
    body_check = _BODIES.get(msg.kind)
    if body_check is not None:
        body_check(ctx, msg.body, owner, applies)
    return applies or msg.kind != "share"


def _robot_ids(ctx: Context, ids: Any, what: str) -> None:
    if ctx.n_robots is not None and any(not 0 <= int(k) < ctx.n_robots for k in ids):
        _fail("out_of_bounds", f"{what}: robot ids {list(ids)} outside a team of {ctx.n_robots}")


def _points(ctx: Context, xy: Any, what: str, cells: bool = True) -> None:
    """(x, y) points inside the map: whole cells (`cells`) or planner coordinates (0..w, 0..h)."""
    pts = np.asarray(xy)
    if pts.size == 0:
        return
    if pts.dtype.kind not in "iuf" or pts.shape[-1] != 2:
        _fail("type", f"{what}: not (x, y) points")
    pts = pts.reshape(-1, 2).astype(np.float64)
    if not np.isfinite(pts).all():
        _fail("out_of_bounds", f"{what}: not finite")
    if ctx.shape is None:
        return
    h, w = ctx.shape
    hi = np.array([w, h], np.float64) - (1 if cells else 0)
    if (pts < 0).any() or (pts > hi).any():
        _fail("out_of_bounds", f"{what}: outside the {w}x{h} map")


def _obs(ctx: Context, b: dict, owner: int | None, applies: bool) -> None:
    rows, cols, occ = b["rows"], b["cols"], b["occupied"]
    if not (len(rows) == len(cols) == len(occ)):
        _fail("out_of_bounds", "obs: rows, cols and occupied differ in length")
    if not (np.isfinite(b["distance"]) and b["distance"] >= 0):
        _fail("out_of_bounds", f"obs.distance {b['distance']!r}")
    start = b["start"]
    if start is not None:
        n, shape = int(start["n_robots"]), tuple(int(s) for s in start["shape"])
        if (ctx.n_robots is not None and n != ctx.n_robots) or (ctx.shape is not None and shape != ctx.shape):
            _fail("out_of_bounds", f"obs.start: {n} robots on {shape}, this run has {ctx.n_robots} on {ctx.shape}")
        if owner is not None and owner >= n:
            _fail("out_of_bounds", f"obs.start: robot {owner} outside a team of {n}")
        _points(Context(ctx.keys, n, shape), start["starts"], "obs.start.starts")
    here = ctx if ctx.shape is not None or start is None else Context(ctx.keys, int(start["n_robots"]),
                                                                        tuple(int(s) for s in start["shape"]))
    _robot_ids(here, b["connected"], "obs.connected")
    _points(here, b["pose"], "obs.pose")
    if here.shape is not None and len(rows):
        h, w = here.shape
        if rows.min() < 0 or cols.min() < 0 or rows.max() >= h or cols.max() >= w:
            _fail("out_of_bounds", f"obs: scanned cells outside the {w}x{h} map")


def _decision(ctx: Context, b: dict, owner: int | None, applies: bool) -> None:
    if b["target"] is not None:
        _points(ctx, np.asarray(b["target"]), "decision.target")
    if b["free_cells"] < 0 or (ctx.shape is not None and b["free_cells"] > ctx.shape[0] * ctx.shape[1]):
        _fail("out_of_bounds", f"decision.free_cells {b['free_cells']}")


def _links(ctx: Context, b: dict, owner: int | None, applies: bool) -> None:
    links, positions = b["links"], b["positions"]
    n = ctx.n_robots if ctx.n_robots is not None else links.shape[0]
    if links.shape != (n, n) or positions.shape != (n, 2):
        _fail("out_of_bounds", f"links {links.shape} / positions {positions.shape} for a team of {n}")
    _robot_ids(Context(ctx.keys, n), b["robots"], "links.robots")
    _points(ctx, positions, "links.positions")


def _record(ctx: Context, rec: dict, what: str) -> None:
    _points(ctx, rec["position"], f"{what}.position")
    top = ctx.shape[0] * ctx.shape[1] if ctx.shape is not None else np.inf
    if rec["step"] < 0 or not 0 <= rec["explored_cells"] <= top:
        _fail("out_of_bounds", f"{what}: step {rec['step']}, explored cells {rec['explored_cells']}")
    _intent(ctx, rec["intent"], f"{what}.intent")


def _intent(ctx: Context, intent: dict, what: str) -> None:
    """A planner's intent is its own business, but its map points must lie on the map and every
    number must be finite (a teammate's planner reads them)."""
    def numbers_ok(v: Any, depth: int) -> bool:
        if depth > 6:
            return False
        if isinstance(v, dict):
            return all(isinstance(k, (str, int)) and numbers_ok(x, depth + 1) for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return all(numbers_ok(x, depth + 1) for x in v)
        if isinstance(v, np.ndarray):
            return v.dtype.kind != "f" or bool(np.isfinite(v).all())
        if isinstance(v, (float, np.floating)):
            return bool(np.isfinite(v))
        return True

    if not numbers_ok(intent, 0):
        _fail("out_of_bounds", f"{what}: a number that is not finite (or nesting too deep)")
    for name in _CELL_FIELDS:
        v = intent.get(name)
        if v is None or (isinstance(v, (list, tuple)) and len(v) == 0):
            continue
        try:
            pts = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            _fail("type", f"{what}.{name}: not points")
        if pts.ndim == 0 or pts.shape[-1] != 2:
            _fail("type", f"{what}.{name}: not (x, y) points")
        _points(ctx, pts, f"{what}.{name}", cells=False)


def _share(ctx: Context, b: dict, owner: int | None, applies: bool) -> None:
    if not ctx.in_team(b["dst"]):
        _fail("out_of_bounds", f"share.dst {b['dst']} outside the team")
    if not applies:  # the broker forwards it; the robot it is for checks the rest
        return
    if b["dst"] != owner:
        _fail("wrong_key", f"a share for robot {b['dst']} on robot {owner}'s key")
    if ctx.shape is None:
        _fail("early", "a share before the map is known")
    wire.belief_delta(b, ctx.shape)  # WireError: another map (out_of_bounds) or malformed
    _record(ctx, b["record"], "share.record")
    _robot_ids(ctx, b["teammates"].keys(), "share.teammates")
    for k, rec in b["teammates"].items():
        _record(ctx, rec, f"share.teammates[{k}]")
    g = b["graph"]
    if g is not None:
        nodes, edges = g["nodes"], g["edges"]
        _points(ctx, nodes, "share.graph.nodes", cells=False)
        if edges.size and (edges.min() < 0 or edges.max() >= len(nodes)):
            _fail("out_of_bounds", f"share.graph.edges: node index outside 0..{len(nodes) - 1}")


def _tick_end(ctx: Context, b: dict, owner: int | None, applies: bool) -> None:
    if b["sent"] < 0 or (ctx.n_robots is not None and b["sent"] >= ctx.n_robots):
        _fail("out_of_bounds", f"tick_end.sent {b['sent']} in a team of {ctx.n_robots}")


def _delivered(ctx: Context, b: dict, owner: int | None, applies: bool) -> None:
    _robot_ids(ctx, b["members"], "delivered.members")
    if b["count"] < 0:
        _fail("out_of_bounds", f"delivered.count {b['count']}")


_BODIES: dict[str, Callable[[Context, dict, int | None, bool], None]] = {
    "obs": _obs, "decision": _decision, "links": _links, "share": _share, "tick_end": _tick_end,
    "delivered": _delivered,
}
