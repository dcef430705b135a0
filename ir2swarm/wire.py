"""Key space and wire format of the Zenoh runtime (one module, so every process agrees).

Key space (``<run>`` is the run id; data and liveliness live under separate prefixes):

* ``ir2/<run>/world/obs/<k>``     world -> robot k: its own pose, distance and scan for a tick
* ``ir2/<run>/world/links``       world -> broker: the tick's link matrix (comms model on the truth)
* ``ir2/<run>/world/progress``    world -> launch: tick, explored %, links (the progress bar)
* ``ir2/<run>/world/control``     world -> everyone: stop
* ``ir2/<run>/robot/<k>/decision`` robot k -> world: next waypoint, cells known
* ``ir2/<run>/radio/tx/<k>``      robot k -> broker only (what it shares, addressed to a teammate)
* ``ir2/<run>/radio/rx/<k>``      broker -> robot k only (what the radio let through)
* ``ir2/<run>/robot/<k>/resync/<j>``  robot j asks robot k's queryable for its belief since a version
* ``ir2/<run>/team/<k>/<j>``      robot j -> robot k directly (hardware robots: no broker, the real radio)
* ``ir2lv/<run>/<role>/<id>``     liveliness token of each process (role: world, broker, robot)

Every message is one msgpack envelope ``{v, from, seq, tick, kind, body}``: schema version, sender
(``role/id``), per-sender sequence number (receivers drop duplicates by (sender, seq)), tick and
kind. numpy arrays travel as raw bytes + dtype + shape (deflated when that saves a quarter), tuples
and numpy scalars keep their type, so a planner's intent arrives exactly as it left. Belief deltas
use the belief's own compact encoding (`ir2swarm.belief.encode_delta`). `decode` checks the
envelope, the kind's byte cap and the body's schema, and raises `WireError` (only) for anything
wrong, with a machine-readable `reason` (one of `REASONS`) that receivers count. Checks that need
the run (roster, map bounds, which key carries what) live in `ir2swarm.runtime.validate`.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable

import msgpack
import numpy as np

from ir2swarm.belief import BeliefDelta, DeltaError, decode_delta

SCHEMA_VERSION = 1
DATA_PREFIX = "ir2"
LIVELINESS_PREFIX = "ir2lv"
ROLES = ("world", "broker", "robot", "driver")  # driver: a real robot's own stack (pose, grid; takes goals)
MAX_MESSAGE_BYTES = 64 << 20
# Largest message of each kind (bytes, as it travels); `runtime.max_message_bytes` overrides. Sized
# from real runs with headroom: a share's bulk is a belief delta (a first contact on a 1000x1000 map
# packs to ~250 KB before deflate) and a graph; an obs carries one scan; a ROS grid is a whole map.
DEFAULT_MAX_BYTES = {
    "obs": 1 << 20, "decision": 4 << 10, "links": 1 << 20, "progress": 4 << 10, "share": 8 << 20,
    "tick_end": 1 << 10, "delivered": 64 << 10, "stop": 4 << 10, "resync": 16 << 20,
    "pose": 1 << 10, "grid": 32 << 20, "goal": 1 << 10,
}
# The arrays of a message may decode to at most this many times its wire size, or the floor
# (deflate bombs; an all-false 1000x1000 links matrix deflates ~1000:1, hence the floor)
INFLATE_FACTOR, INFLATE_FLOOR = 64, 4 << 20
# Why a message was rejected (WireError.reason; receivers count them in `rejected_by_reason`)
REASONS = ("malformed", "truncated", "oversized", "version", "type", "unknown_kind", "wrong_key", "replayed",
           "spoofed", "out_of_bounds", "early")
_COMPRESS_FROM = 256  # bytes; smaller arrays are not worth a zlib call
_EXT_ARRAY, _EXT_TUPLE, _EXT_SCALAR = 1, 2, 3
_DTYPES = {np.dtype(t).str for t in (bool, np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32,
                                     np.uint64, np.int64, np.float32, np.float64)}
_RUN_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


class WireError(ValueError):
    """A message that cannot be decoded or does not match its kind's schema; `reason` says why
    (one of `REASONS`): malformed bytes, truncated bytes, over its kind's cap, another schema
    version, a field of the wrong type (or missing / extra), an unknown kind, a kind or addressee
    its key does not carry, a replay, a sender not in the roster (or not allowed on that key), a
    cell or pose outside the map, or a message the receiver cannot check yet."""

    def __init__(self, message: str, reason: str = "malformed"):
        super().__init__(message)
        self.reason = reason if reason in REASONS else "malformed"


def message_caps(overrides: dict | None = None) -> dict[str, int]:
    """Per-kind byte caps: the defaults, updated by `overrides` (kind -> bytes). ValueError names a
    kind that does not exist or a cap that is not a positive integer."""
    caps = dict(DEFAULT_MAX_BYTES)
    for kind, cap in (overrides or {}).items():
        if kind not in caps:
            raise ValueError(f"max_message_bytes.{kind}: unknown message kind (expected one of: "
                             f"{', '.join(sorted(caps))})")
        if isinstance(cap, bool) or not isinstance(cap, int) or not 0 < cap <= MAX_MESSAGE_BYTES:
            raise ValueError(f"max_message_bytes.{kind}: expected bytes in 1..{MAX_MESSAGE_BYTES}, got {cap!r}")
        caps[kind] = cap
    return caps


# -- key space -----------------------------------------------------------------------------------

def check_run_id(run: str) -> str:
    if not isinstance(run, str) or not _RUN_ID.match(run) or run in (".", ".."):
        raise ValueError(f"run id {run!r}: use 1-64 letters, digits, '_', '-' or '.'")
    return run


@dataclass(frozen=True)
class Keys:
    run: str

    def __post_init__(self) -> None:
        check_run_id(self.run)

    @property
    def base(self) -> str:
        return f"{DATA_PREFIX}/{self.run}"

    def obs(self, k: int) -> str:
        return f"{self.base}/world/obs/{int(k)}"

    @property
    def links(self) -> str:
        return f"{self.base}/world/links"

    @property
    def progress(self) -> str:
        return f"{self.base}/world/progress"

    @property
    def control(self) -> str:
        return f"{self.base}/world/control"

    def decision(self, k: int | str) -> str:
        return f"{self.base}/robot/{k}/decision"

    def tx(self, k: int | str) -> str:
        return f"{self.base}/radio/tx/{k}"

    def rx(self, k: int) -> str:
        return f"{self.base}/radio/rx/{int(k)}"

    def resync(self, k: int, asker: int | str = "*") -> str:
        """Robot k's resync queryable, asked by robot `asker`. The asker is in the key, not in a
        parameter, so a router ACL can let robot j ask only as itself (`robot/*/resync/<j>`);
        robot k declares its queryable on `robot/<k>/resync/*`."""
        return f"{self.base}/robot/{int(k)}/resync/{asker if asker == '*' else int(asker)}"

    def team(self, dst: int | str, src: int | str) -> str:
        """Hardware robots, no broker: `src` -> `dst` directly through the router (the real radio
        decides what arrives); robot k subscribes to `team(k, "*")`."""
        return f"{self.base}/team/{dst}/{src}"

    def token(self, role: str, ident: int | str = 0) -> str:
        if role not in ROLES:
            raise ValueError(f"unknown role {role!r}")
        return f"{LIVELINESS_PREFIX}/{self.run}/{role}/{ident}"

    @property
    def tokens(self) -> str:
        return f"{LIVELINESS_PREFIX}/{self.run}/**"


def resync_asker(key: str) -> int:
    """The asking robot's id from a resync query's key (`.../robot/<k>/resync/<j>`); ValueError if
    the key has no robot id there."""
    parts = str(key).rsplit("/", 2)
    if len(parts) != 3 or parts[1] != "resync" or not parts[2].isdigit():
        raise ValueError(f"not a resync key: {key!r}")
    return int(parts[2])


def parse_token(key: str) -> tuple[str, str] | None:
    """(role, id) of a liveliness key of this layout, None for anything else."""
    parts = str(key).split("/")
    if len(parts) == 4 and parts[0] == LIVELINESS_PREFIX and parts[2] in ROLES:
        return parts[2], parts[3]
    return None


# -- values: arrays, tuples and numpy scalars as msgpack extensions -----------------------------------

def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return msgpack.ExtType(_EXT_ARRAY, _pack_array(obj))
    if isinstance(obj, np.generic):
        arr = np.asarray(obj)
        if arr.dtype.str not in _DTYPES:
            raise TypeError(f"cannot send numpy scalar of dtype {arr.dtype}")
        return msgpack.ExtType(_EXT_SCALAR, _packb([arr.dtype.str, arr.tobytes()]))
    if isinstance(obj, tuple):
        return msgpack.ExtType(_EXT_TUPLE, _packb(list(obj)))
    if isinstance(obj, (list, dict)):  # subclasses (strict_types sends them here)
        return list(obj) if isinstance(obj, list) else dict(obj)
    raise TypeError(f"cannot send a {type(obj).__name__}")


def _pack_array(arr: np.ndarray) -> bytes:
    if not arr.flags.c_contiguous:
        arr = arr.copy(order="C")  # (not ascontiguousarray: it turns 0-d arrays into 1-d)
    if arr.dtype.str not in _DTYPES:
        raise TypeError(f"cannot send an array of dtype {arr.dtype}")
    raw = arr.tobytes()
    packed, compressed = raw, False
    if len(raw) >= _COMPRESS_FROM:
        squeezed = zlib.compress(raw, 1)
        if len(squeezed) < 0.75 * len(raw):
            packed, compressed = squeezed, True
    return _packb([arr.dtype.str, list(arr.shape), compressed, packed])


def _packb(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True, strict_types=True, default=_default)


class _Budget:
    """Bytes the arrays of one message may still decode to (a small message must not inflate to
    gigabytes); one per `unpack_value` call."""

    def __init__(self, limit: int):
        self.left = limit

    def hook(self, code: int, data: bytes) -> Any:
        return _ext_hook(code, data, self)


def _ext_hook(code: int, data: bytes, budget: _Budget | None = None) -> Any:
    if code == _EXT_ARRAY:
        header = _unpackb(data, budget)
        if not isinstance(header, list) or len(header) != 4:
            raise WireError("bad array header", "type")
        dtype, shape, compressed, packed = header
        if dtype not in _DTYPES or not isinstance(shape, list) or not all(
                isinstance(s, int) and not isinstance(s, bool) and 0 <= s for s in shape) or len(shape) > 8:
            raise WireError(f"bad array header {dtype!r} {shape!r}", "type")
        nbytes = int(np.prod(shape, dtype=np.float64)) * np.dtype(dtype).itemsize  # float: no int64 overflow
        if not isinstance(packed, bytes):
            raise WireError("bad array body", "type")
        if nbytes > MAX_MESSAGE_BYTES or (budget is not None and nbytes > budget.left):
            raise WireError(f"an array of {nbytes:.0f} bytes exceeds what this message may hold", "oversized")
        nbytes = int(nbytes)
        if budget is not None:
            budget.left -= nbytes
        if compressed is True:
            inflater = zlib.decompressobj()
            packed = inflater.decompress(packed, nbytes + 1)
        elif compressed is not False:
            raise WireError("bad array compression flag", "type")
        if len(packed) != nbytes:
            raise WireError(f"array body holds {len(packed)} bytes, {dtype}{shape} needs {nbytes}", "truncated")
        return np.frombuffer(packed, dtype=dtype).reshape(shape).copy()
    if code == _EXT_TUPLE:
        items = _unpackb(data, budget)
        if not isinstance(items, list):
            raise WireError("bad tuple", "type")
        return tuple(items)
    if code == _EXT_SCALAR:
        item = _unpackb(data, budget)
        if not isinstance(item, list) or len(item) != 2:
            raise WireError("bad numpy scalar", "type")
        dtype, raw = item
        if dtype not in _DTYPES or not isinstance(raw, bytes) or len(raw) != np.dtype(dtype).itemsize:
            raise WireError("bad numpy scalar", "type")
        return np.frombuffer(raw, dtype=dtype)[0]
    raise WireError(f"unknown extension type {code}")


def _unpackb(data: bytes, budget: _Budget | None = None) -> Any:
    hook = _ext_hook if budget is None else budget.hook
    return msgpack.unpackb(data, raw=False, strict_map_key=False, ext_hook=hook)


def pack_value(obj: Any) -> bytes:
    """msgpack with numpy arrays, numpy scalars and tuples kept exactly."""
    try:
        return _packb(obj)
    except (TypeError, ValueError, OverflowError) as exc:
        raise WireError(f"cannot encode: {exc}") from exc


def unpack_value(data: bytes, max_bytes: int = MAX_MESSAGE_BYTES) -> Any:
    """Inverse of `pack_value`; WireError (only) for anything malformed. `max_bytes`: the most the
    message may be; its arrays may decode to `INFLATE_FACTOR` times its size (`INFLATE_FLOOR` at least)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"expected bytes, got {type(data).__name__}", "type")
    max_bytes = min(int(max_bytes), MAX_MESSAGE_BYTES)
    if len(data) > max_bytes:
        raise WireError(f"message of {len(data)} bytes exceeds {max_bytes}", "oversized")
    try:
        return _unpackb(bytes(data), _Budget(max(len(data) * INFLATE_FACTOR, INFLATE_FLOOR)))
    except WireError:
        raise
    except Exception as exc:  # msgpack raises many types (ExtraData, FormatError, ValueError, ...)
        text = str(exc)
        # the bytes end before the value does: msgpack says "incomplete input", or finds a header
        # announcing more items than bytes remain ("exceeds max_..._len")
        cut = "incomplete input" in text or ("exceeds max_" in text and "_len" in text)
        raise WireError(f"malformed message: {type(exc).__name__}: {exc}", "truncated" if cut else "malformed") from None


def narrow_ints(arr: np.ndarray) -> np.ndarray:
    """The same integers in the smallest unsigned dtype that holds them (int64 graph xy and edge
    indices fit uint16 on any map up to 65535 cells a side): a quarter of the bytes, same values."""
    arr = np.asarray(arr)
    if arr.dtype.kind not in "iu" or arr.size == 0 or arr.min() < 0:
        return arr
    top = int(arr.max())
    for dtype in (np.uint8, np.uint16, np.uint32):
        if top <= np.iinfo(dtype).max:
            return arr.astype(dtype)
    return arr


def prepack(value: Any) -> tuple[Any, int]:
    """`value` with its arrays packed now, and its packed size: put the result in a body and the
    message encoder copies the packed arrays as they are (sized once, not packed twice)."""
    def walk(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            return msgpack.ExtType(_EXT_ARRAY, _pack_array(v))
        if isinstance(v, dict):
            return {k: walk(x) for k, x in v.items()}
        return v

    try:
        packed = walk(value)
        return packed, len(_packb(packed))
    except (TypeError, ValueError, OverflowError) as exc:
        raise WireError(f"cannot encode: {exc}") from exc


# -- body schemas ---------------------------------------------------------------------------------

def _int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _num(v: Any) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating))) and not isinstance(v, (bool, np.bool_))


def _array(ndim: int | None = None, kinds: str = "biuf", last: int | None = None) -> Callable[[Any], bool]:
    def ok(v: Any) -> bool:
        if isinstance(v, msgpack.ExtType):  # an array `prepack`ed by the sender: check its header
            if v.code != _EXT_ARRAY:
                return False
            dtype, shape = msgpack.unpackb(v.data, raw=False)[:2]
            kind, dims = np.dtype(dtype).kind, len(shape)
        else:
            if not isinstance(v, np.ndarray):
                return False
            kind, shape, dims = v.dtype.kind, v.shape, v.ndim
        return (kind in kinds and (ndim is None or dims == ndim)
                and (last is None or (dims >= 1 and shape[-1] == last)))
    return ok


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: v is None or check(v)


def _ints(v: Any) -> bool:
    return isinstance(v, list) and all(_int(x) for x in v)


def _xy(v: Any) -> bool:
    return isinstance(v, (list, tuple, np.ndarray)) and len(v) == 2 and all(_int(x) for x in v)


def _record(v: Any) -> bool:
    return (isinstance(v, dict) and set(v) == {"position", "step", "explored_cells", "intent"}
            and _array(1, "iu", 2)(v["position"]) and _int(v["step"]) and _int(v["explored_cells"])
            and isinstance(v["intent"], dict))


def _records(v: Any) -> bool:
    return isinstance(v, dict) and all(_int(k) and _record(r) for k, r in v.items())


def _graph(v: Any) -> bool:
    return v is None or (isinstance(v, dict) and set(v) == {"nodes", "edges"} and _array(2, "iuf", 2)(v["nodes"])
                         and _array(2, "iu", 2)(v["edges"]))


def _start(v: Any) -> bool:
    return (isinstance(v, dict) and set(v) == {"n_robots", "shape", "starts"} and _int(v["n_robots"])
            and 1 <= v["n_robots"] <= 1024 and _ints(v["shape"]) and len(v["shape"]) == 2
            and all(0 < s <= 100_000 for s in v["shape"]) and _array(2, "iu", 2)(v["starts"])
            and len(v["starts"]) == v["n_robots"])


def _finite(v: Any) -> bool:
    return _num(v) and bool(np.isfinite(v))


def _text(v: Any) -> bool:
    return isinstance(v, str) and len(v) <= 256


def _int8_cells(v: Any) -> bool:  # a ROS OccupancyGrid's data: -1 unknown, 0..100 occupancy
    return isinstance(v, np.ndarray) and v.dtype == np.int8 and v.ndim == 1


# Hardware robots (robot_agent.hardware): metres in the map frame `frame`; stamp in seconds. The
# grid is a ROS OccupancyGrid (row-major from the cell at `origin` [x, y, yaw]); NaN/inf never pass.
_HARDWARE_SCHEMAS: dict[str, dict[str, Callable[[Any], bool]]] = {
    "pose": {"x": _finite, "y": _finite, "yaw": _finite, "frame": _text, "stamp": _finite},
    "grid": {"width": _int, "height": _int, "resolution": _finite, "data": _int8_cells, "frame": _text,
             "stamp": _finite, "origin": lambda v: isinstance(v, (list, tuple)) and len(v) == 3
             and all(_finite(x) for x in v)},
    "goal": {"x": _finite, "y": _finite, "frame": _text, "goal_id": _int, "stamp": _finite},
}

# kind -> field -> check; every field is required (None where allowed), no others accepted
SCHEMAS: dict[str, dict[str, Callable[[Any], bool]]] = {
    "obs": {"pose": _array(1, "iu", 2), "distance": _num, "rows": _array(1, "iu"), "cols": _array(1, "iu"),
            "occupied": _array(1, "b"), "connected": _ints, "start": _optional(_start)},
    "decision": {"target": _optional(_xy), "free_cells": _int},
    "links": {"links": _array(2, "b"), "positions": _array(2, "iuf", 2), "robots": _ints},
    "progress": {"explored": _num, "links": _int, "components": _int, "n_robots": _int, "done": lambda v: isinstance(v, bool)},
    "share": {"dst": _int, "belief": lambda v: isinstance(v, bytes), "record": _record, "teammates": _records,
              "graph": _graph},
    "tick_end": {"sent": _int},
    "delivered": {"members": _ints, "count": _int},
    "stop": {"reason": lambda v: isinstance(v, str), "success": lambda v: isinstance(v, bool)},
    "resync": {"belief": lambda v: isinstance(v, bytes)},
    **_HARDWARE_SCHEMAS,
}
_ENVELOPE = {"v", "from", "seq", "tick", "kind", "body"}


@dataclass(frozen=True)
class Message:
    sender: str  # "role/id"
    seq: int
    tick: int
    kind: str
    body: dict
    raw: bytes = field(default=b"", repr=False, compare=False)  # the bytes it came in (relays pass them on)

    @property
    def sender_id(self) -> int:
        return int(self.sender.split("/")[1])


def encode(sender: str, seq: int, tick: int, kind: str, body: dict) -> bytes:
    """One envelope; the body is checked against its kind's schema first (a bug, not a bad peer)."""
    _check_body(kind, body)
    return pack_value({"v": SCHEMA_VERSION, "from": sender, "seq": int(seq), "tick": int(tick), "kind": kind,
                       "body": body})


def decode(data: bytes, caps: dict[str, int] | None = None) -> Message:
    """The message in `data`, or WireError with its reason. `caps`: kind -> most bytes (a message
    over its kind's cap is `oversized`; nothing is decoded beyond the largest cap)."""
    caps = DEFAULT_MAX_BYTES if caps is None else caps
    msg = unpack_value(data, max(caps.values(), default=MAX_MESSAGE_BYTES))
    if not isinstance(msg, dict) or set(msg) != _ENVELOPE:
        raise WireError("not an ir2 envelope", "type")
    if msg["v"] != SCHEMA_VERSION:
        raise WireError(f"schema version {msg['v']!r}, this build speaks {SCHEMA_VERSION}", "version")
    sender, seq, tick, kind = msg["from"], msg["seq"], msg["tick"], msg["kind"]
    if not isinstance(sender, str) or parse_token(f"{LIVELINESS_PREFIX}/x/{sender}") is None:
        raise WireError(f"bad sender {sender!r}", "spoofed")
    ident = sender.split("/")[1]
    if not (ident.isascii() and ident.isdigit() and str(int(ident)) == ident):  # one spelling per sender
        raise WireError(f"bad sender id {sender!r}", "spoofed")
    if not (_int(seq) and seq >= 0 and _int(tick) and tick >= 0):
        raise WireError("sequence number and tick must be non-negative integers", "type")
    if not isinstance(kind, str) or kind not in SCHEMAS:
        raise WireError(f"unknown message kind {kind!r}", "unknown_kind")
    if len(data) > caps.get(kind, MAX_MESSAGE_BYTES):
        raise WireError(f"{kind} of {len(data)} bytes exceeds its cap of {caps[kind]}", "oversized")
    _check_body(kind, msg["body"])
    return Message(sender, int(seq), int(tick), kind, msg["body"], bytes(data))


def _check_body(kind: str, body: Any) -> None:
    schema = SCHEMAS.get(kind)
    if schema is None:
        raise WireError(f"unknown message kind {kind!r}", "unknown_kind")
    if not isinstance(body, dict) or set(body) != set(schema):
        got = sorted(map(str, body)) if isinstance(body, dict) else type(body).__name__
        raise WireError(f"{kind}: body fields {got}, expected {sorted(schema)}", "type")
    for name, check in schema.items():
        if not check(body[name]):
            raise WireError(f"{kind}.{name}: bad value", "type")


def belief_delta(body: dict, shape: tuple[int, int] | None = None) -> BeliefDelta:
    """The belief delta a share/resync body carries, decoded and checked (WireError); with `shape`,
    one for another map is `out_of_bounds` (and is never inflated)."""
    try:
        return decode_delta(body["belief"], shape)
    except DeltaError as exc:
        wrong_map = shape is not None and "map, this belief is" in str(exc)
        raise WireError(f"bad belief delta: {exc}", "out_of_bounds" if wrong_map else "malformed") from None


# -- records ------------------------------------------------------------------------------------------

def record_to_wire(rec: Any) -> dict:
    return {"position": np.asarray(rec.position, dtype=np.int32), "step": int(rec.step),
            "explored_cells": int(rec.explored_cells), "intent": dict(rec.intent or {})}


def record_from_wire(d: dict):
    from ir2swarm.sim import TeammateRecord

    return TeammateRecord(np.asarray(d["position"], dtype=np.int32), int(d["step"]), int(d["explored_cells"]),
                          d["intent"])


# -- senders and receivers ----------------------------------------------------------------------------

def incarnation_seq() -> int:
    """First sequence number of a process started now: microseconds since the epoch. A restarted
    process (a robot rejoining, a broker brought back) numbers above everything its previous
    incarnation sent, so receivers' duplicate filters let it through while replays stay out."""
    import time

    return time.time_ns() // 1000


class Outbox:
    """Numbers one process's messages (per-sender sequence, from `start`; default 0 for tests and
    tools, `incarnation_seq()` for runtime processes)."""

    def __init__(self, role: str, ident: int | str = 0, start: int = 0):
        if role not in ROLES:
            raise ValueError(f"unknown role {role!r}")
        self.sender = f"{role}/{ident}"
        self.seq = int(start)

    def encode(self, kind: str, tick: int, body: dict) -> bytes:
        self.seq += 1
        return encode(self.sender, self.seq, tick, kind, body)


class Deduper:
    """Drops messages seen before, by (sender, seq); remembers a window per sender.

    `verdict` tells a resend (the same bytes again: the world re-publishing an unanswered tick)
    from a replay: the same (sender, seq) with other bytes, a copy two or more ticks older than the
    sender's newest message, a number older than the window, or one out of order with the sender's
    ticks (a sender numbers in order and never goes back in ticks, so of two of its messages the
    higher seq has the same or a later tick: an old message under a new number breaks that). A
    restarted process numbers above its old self (`incarnation_seq`), so it passes."""

    def __init__(self, window: int = 4096):
        self.window = window
        self._seen: dict[str, dict[int, int]] = {}  # sender -> seq -> crc32 of the bytes
        self._floor: dict[str, int] = {}
        self._newest: dict[str, tuple[int, int]] = {}  # sender -> (seq, tick) of its highest seq

    def verdict(self, msg: Message, ordered: bool = True) -> str | None:
        """None for a fresh message (now remembered), "duplicate" for a resend, "replayed".
        ordered=False: check and remember (sender, seq) only, leaving the sender's newest alone (for
        a message the receiver could check only in part: a forgery must not move it on)."""
        seen = self._seen.setdefault(msg.sender, {})
        newest = self._newest.get(msg.sender) if ordered else None
        if msg.seq in seen:
            stale = newest is not None and msg.tick + 1 < newest[1]
            return "replayed" if stale or seen[msg.seq] != zlib.crc32(msg.raw) else "duplicate"
        if msg.seq <= self._floor.get(msg.sender, 0):
            return "replayed"
        if newest is not None and ((msg.seq > newest[0] and msg.tick < newest[1])
                                   or (msg.seq < newest[0] and msg.tick > newest[1])):
            return "replayed"
        if ordered and (newest is None or msg.seq > newest[0]):
            self._newest[msg.sender] = (msg.seq, msg.tick)
        self._remember(msg, seen)
        return None

    def fresh(self, msg: Message) -> bool:
        """True for a message not seen before (by (sender, seq) only; now remembered)."""
        seen = self._seen.setdefault(msg.sender, {})
        if msg.seq <= self._floor.get(msg.sender, 0) or msg.seq in seen:
            return False
        self._remember(msg, seen)
        return True

    def _remember(self, msg: Message, seen: dict[int, int]) -> None:
        seen[msg.seq] = zlib.crc32(msg.raw)
        if len(seen) > 2 * self.window:  # forget the oldest half; anything older counts as seen
            cut = sorted(seen)[len(seen) - self.window]
            self._floor[msg.sender] = cut - 1
            self._seen[msg.sender] = {q: c for q, c in seen.items() if q >= cut}
