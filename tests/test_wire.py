"""ir2swarm.wire: every decoder round-trips what its encoder makes, and turns any other bytes into
one error type (WireError), never another exception."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ir2swarm import wire
from ir2swarm.belief import Belief, encode_delta

DTYPES = [np.bool_, np.uint8, np.int16, np.int32, np.int64, np.uint64, np.float32, np.float64]
settings.register_profile("wire", max_examples=150, deadline=None)
settings.load_profile("wire")

arrays = st.sampled_from(DTYPES).flatmap(
    lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=40),
                          elements=hnp.from_dtype(np.dtype(dt), allow_nan=False)))
scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**63, 2**64 - 1), st.floats(allow_nan=False),
                    st.text(max_size=20), st.binary(max_size=40), st.builds(np.int32, st.integers(-2**31, 2**31 - 1)),
                    st.builds(np.float64, st.floats(allow_nan=False)))
values = st.recursive(st.one_of(scalars, arrays), lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.lists(inner, max_size=5).map(tuple),
    st.dictionaries(st.one_of(st.text(max_size=8), st.integers(-1000, 1000)), inner, max_size=5)), max_leaves=20)
ints = st.integers(0, 10_000)
xy = st.tuples(st.integers(0, 500), st.integers(0, 500))
metres = st.floats(-1e4, 1e4)


def same(a, b) -> bool:
    """Equal in value and in type (tuples stay tuples, numpy stays numpy with its dtype)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, np.generic):
        return a.dtype == b.dtype and a == b
    return a == b


@given(values)
def test_values_round_trip_with_their_types(v):
    assert same(wire.unpack_value(wire.pack_value(v)), v)


def test_big_arrays_are_compressed_and_object_arrays_refused():
    grid = np.zeros((500, 500), np.uint8)
    assert len(wire.pack_value(grid)) < 5_000
    with pytest.raises(wire.WireError):
        wire.pack_value(np.array([object()], dtype=object))


def _record():
    return st.builds(lambda p, s, e, g: {"position": np.array(p, np.int32), "step": s, "explored_cells": e,
                                         "intent": {"goal": list(g)}}, xy, ints, ints, xy)


def _delta_bytes(cells: list[tuple[int, int]]) -> bytes:
    b = Belief((30, 40))
    if cells:
        rows, cols = np.array(cells).T
        b.observe(rows % 30, cols % 40, (rows + cols) % 3 == 0)
    return encode_delta(b.delta_since(0))


bodies = {
    "obs": st.builds(lambda p, d, n, c, start: {
        "pose": np.array(p, np.int32), "distance": d, "rows": np.arange(n, dtype=np.int32),
        "cols": np.arange(n, dtype=np.int32), "occupied": np.arange(n) % 2 == 0, "connected": c,
        "start": {"n_robots": 2, "shape": [30, 40], "starts": np.zeros((2, 2), np.int32)} if start else None},
        xy, st.floats(0, 1e6), st.integers(0, 100), st.lists(st.integers(0, 8), max_size=4), st.booleans()),
    "decision": st.builds(lambda t, f: {"target": t, "free_cells": f}, st.one_of(st.none(), xy), ints),
    "links": st.integers(1, 6).flatmap(lambda n: st.builds(lambda m: {
        "links": m, "positions": np.zeros((n, 2), np.int32), "robots": list(range(n))},
        hnp.arrays(np.bool_, (n, n)))),
    "progress": st.builds(lambda e, l, d: {"explored": e, "links": l, "components": 1, "n_robots": 3, "done": d},
                          st.floats(0, 100), ints, st.booleans()),
    "share": st.builds(lambda dst, cells, rec, graph: {
        "dst": dst, "belief": _delta_bytes(cells), "record": rec, "teammates": {1: rec},
        "graph": {"nodes": np.array(graph, np.int64).reshape(-1, 2), "edges": np.zeros((0, 2), np.int64)} if graph else None},
        st.integers(0, 8), st.lists(st.tuples(ints, ints), max_size=30), _record(), st.lists(xy, max_size=5)),
    "tick_end": st.builds(lambda n: {"sent": n}, ints),
    "delivered": st.builds(lambda m, c: {"members": m, "count": c}, st.lists(st.integers(0, 8)), ints),
    "stop": st.builds(lambda r, ok: {"reason": r, "success": ok}, st.text(max_size=20), st.booleans()),
    "resync": st.builds(lambda cells: {"belief": _delta_bytes(cells)}, st.lists(st.tuples(ints, ints), max_size=30)),
    # hardware robots (robot_agent.hardware)
    "pose": st.builds(lambda x, y, a: {"x": x, "y": y, "yaw": a, "frame": "map", "stamp": 1.5}, metres, metres, metres),
    "grid": st.builds(lambda w, h, o: {"width": w, "height": h, "resolution": 0.05, "origin": [o, -o, 0.0],
                                       "data": np.full(w * h, -1, np.int8), "frame": "map", "stamp": 2.0},
                      st.integers(1, 30), st.integers(1, 30), metres),
    "goal": st.builds(lambda x, y, g: {"x": x, "y": y, "frame": "map", "goal_id": g, "stamp": 0.0}, metres, metres, ints),
}


def test_every_kind_has_a_strategy():
    assert set(bodies) == set(wire.SCHEMAS)


@pytest.mark.parametrize("kind", sorted(bodies))
@given(data=st.data(), seq=ints, tick=ints, role=st.sampled_from(wire.ROLES), ident=st.integers(0, 99))
def test_envelopes_round_trip(kind, data, seq, tick, role, ident):
    body = data.draw(bodies[kind])
    msg = wire.decode(wire.encode(f"{role}/{ident}", seq, tick, kind, body))
    assert (msg.sender, msg.seq, msg.tick, msg.kind, msg.sender_id) == (f"{role}/{ident}", seq, tick, kind, ident)
    assert same(msg.body, body)
    if kind in ("share", "resync"):
        delta = wire.belief_delta(msg.body)
        assert delta.shape == (30, 40)


@given(st.binary(max_size=300))
def test_random_bytes_raise_only_wire_error(data):
    try:
        wire.decode(data)
    except wire.WireError:
        pass


@pytest.mark.parametrize("kind", sorted(bodies))
@given(data=st.data(), cut=st.integers(0, 10_000), flip=st.integers(0, 10_000))
def test_damaged_envelopes_raise_only_wire_error(kind, data, cut, flip):
    raw = bytearray(wire.encode("robot/1", 1, 1, kind, data.draw(bodies[kind])))
    raw[flip % len(raw)] ^= 0xFF
    for damaged in (bytes(raw), bytes(raw[: cut % len(raw)])):
        try:
            msg = wire.decode(damaged)
            if kind in ("share", "resync"):
                wire.belief_delta(msg.body)
        except wire.WireError:
            pass


@pytest.mark.parametrize("envelope", [
    {"v": 2, "from": "robot/0", "seq": 1, "tick": 0, "kind": "tick_end", "body": {"sent": 0}},  # future schema
    {"v": 1, "from": "robot/x", "seq": 1, "tick": 0, "kind": "tick_end", "body": {"sent": 0}},  # bad id
    {"v": 1, "from": "pilot/0", "seq": 1, "tick": 0, "kind": "tick_end", "body": {"sent": 0}},  # bad role
    {"v": 1, "from": "robot/0", "seq": -1, "tick": 0, "kind": "tick_end", "body": {"sent": 0}},
    {"v": 1, "from": "robot/0", "seq": 1, "tick": 0, "kind": "nope", "body": {}},
    {"v": 1, "from": "robot/0", "seq": 1, "tick": 0, "kind": "tick_end", "body": {"sent": "0"}},
    {"v": 1, "from": "robot/0", "seq": 1, "tick": 0, "kind": "tick_end", "body": {"sent": 0, "extra": 1}},
    {"v": 1, "from": "robot/0", "seq": 1, "tick": 0, "kind": "decision", "body": {"target": [1], "free_cells": 0}},
    {"v": 1, "from": "driver/0", "seq": 1, "tick": 0, "kind": "pose",  # NaN never passes
     "body": {"x": float("nan"), "y": 0.0, "yaw": 0.0, "frame": "map", "stamp": 0.0}},
    {"v": 1, "from": "driver/0", "seq": 1, "tick": 0, "kind": "grid",  # ROS data is int8, not uint8
     "body": {"width": 1, "height": 1, "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "data": np.zeros(1, np.uint8),
              "frame": "map", "stamp": 0.0}},
])
def test_schema_violations_are_wire_errors(envelope):
    with pytest.raises(wire.WireError):
        wire.decode(wire.pack_value(envelope))


def test_bad_belief_delta_is_a_wire_error():
    msg = wire.decode(wire.encode("robot/0", 1, 0, "resync", {"belief": b"\x93garbage"}))
    with pytest.raises(wire.WireError):
        wire.belief_delta(msg.body)


def test_deduper_drops_repeats_per_sender():
    d = wire.Deduper(window=4)
    msgs = [wire.decode(wire.encode(f"robot/{s}", q, 0, "tick_end", {"sent": 0})) for s, q in
            [(0, 1), (0, 2), (1, 1), (0, 1), (1, 1), (0, 3)]]
    assert [d.fresh(m) for m in msgs] == [True, True, True, False, False, True]
    for q in range(4, 30):  # beyond the window, old numbers still count as seen
        d.fresh(wire.decode(wire.encode("robot/0", q, 0, "tick_end", {"sent": 0})))
    assert not d.fresh(msgs[0])


def test_key_space():
    keys = wire.Keys("run-1")
    assert keys.tx(3) == "ir2/run-1/radio/tx/3" and keys.rx(3) == "ir2/run-1/radio/rx/3"
    assert wire.parse_token(keys.token("robot", 3)) == ("robot", "3")
    assert not keys.token("robot", 3).startswith(keys.base)  # liveliness under its own prefix
    with pytest.raises(ValueError):
        wire.Keys("a/b")
    with pytest.raises(ValueError):
        wire.Keys("*")


# -- hostile input: reasons, caps, replays, the run's checks (ir2swarm.runtime.validate) ------------

from ir2swarm.belief import DeltaError, decode_delta  # noqa: E402
from ir2swarm.runtime import validate  # noqa: E402

SHAPE = (30, 40)
CTX = validate.Context(wire.Keys("run-1"), 9, SHAPE)  # bodies' robot ids go up to 8


@pytest.mark.parametrize("kind", sorted(bodies))
@settings(max_examples=60)
@given(data=st.data(), cut=st.integers(0, 10_000), at=st.integers(0, 10_000), xor=st.integers(1, 255),
       junk=st.binary(min_size=1, max_size=20))
def test_every_mutation_is_a_wire_error_with_a_known_reason(kind, data, cut, at, xor, junk):
    raw = wire.encode("robot/1", 1, 1, kind, data.draw(bodies[kind]))
    flipped = bytearray(raw)
    flipped[at % len(raw)] ^= xor
    spliced = raw[: at % len(raw)] + junk + raw[at % len(raw):]
    for damaged in (bytes(flipped), raw[: cut % len(raw)], spliced, raw + junk):
        try:
            msg = wire.decode(damaged)
            if kind in ("share", "resync"):
                wire.belief_delta(msg.body, SHAPE)
            validate.check(CTX, f"ir2/run-1/radio/rx/{cut % 9}", msg)
        except wire.WireError as exc:
            assert exc.reason in wire.REASONS
    with pytest.raises(wire.WireError) as cut_short:
        wire.decode(raw[: cut % len(raw)])
    assert cut_short.value.reason == "truncated"


@given(st.binary(max_size=400), st.sampled_from([None, SHAPE]))
def test_decode_delta_raises_only_delta_error(data, shape):
    try:
        d = decode_delta(data, shape)
    except DeltaError:
        return
    assert d.indices.size == d.values.size and (d.values <= 2).all() and (d.indices < d.shape[0] * d.shape[1]).all()


@given(st.lists(st.tuples(ints, ints), max_size=30), st.integers(0, 10_000), st.integers(1, 255))
def test_decode_delta_round_trips_and_damage_is_a_delta_error(cells, at, xor):
    raw = _delta_bytes(cells)
    d = decode_delta(raw, SHAPE)
    assert decode_delta(encode_delta(d), SHAPE).indices.tolist() == d.indices.tolist()
    with pytest.raises(DeltaError):
        decode_delta(raw, (SHAPE[0] + 1, SHAPE[1]))  # another map: refused before inflating
    bad = bytearray(raw)
    bad[at % len(bad)] ^= xor
    try:
        decode_delta(bytes(bad), SHAPE)
    except DeltaError:
        pass


def test_a_deflate_bomb_is_refused_without_inflating_it():
    import zlib

    import msgpack

    bomb = msgpack.packb({"fmt": 1, "shape": [100_000, 100_000], "base": 0, "version": 1,
                          "box": [0, 0, 100_000, 100_000], "cells": zlib.compress(bytes(50 << 20))}, use_bin_type=True)
    with pytest.raises(DeltaError):
        decode_delta(bomb, SHAPE)
    with pytest.raises(DeltaError):  # without a shape: inflating stops one byte past the box's size
        decode_delta(msgpack.packb({"fmt": 1, "shape": [10, 10], "base": 0, "version": 1, "box": [0, 0, 10, 10],
                                    "cells": zlib.compress(bytes(50 << 20))}, use_bin_type=True))
    arr = wire.pack_value(np.zeros(60 << 20, np.uint8))  # ~270 KB on the wire (level 1), 60 MB decoded
    assert len(arr) * wire.INFLATE_FACTOR < 60 << 20
    with pytest.raises(wire.WireError) as exc:
        wire.unpack_value(arr)
    assert exc.value.reason == "oversized"


@given(_record(), st.integers(-5, 600), st.integers(-5, 600))
def test_record_from_wire_and_its_bounds(rec, x, y):
    back = wire.record_from_wire(wire.unpack_value(wire.pack_value(rec)))
    assert back.position.tolist() == rec["position"].tolist() and back.step == rec["step"]
    body = {"dst": 2, "belief": _delta_bytes([]), "record": dict(rec, position=np.array([x, y], np.int32)),
            "teammates": {}, "graph": None}
    msg = wire.decode(wire.encode("robot/1", 1, 1, "share", body))
    inside = 0 <= x < SHAPE[1] and 0 <= y < SHAPE[0] and all(
        0 <= p[0] <= SHAPE[1] and 0 <= p[1] <= SHAPE[0] for p in [rec["intent"]["goal"]]) and (
        rec["explored_cells"] <= SHAPE[0] * SHAPE[1])  # no more cells known than the map has
    try:
        validate.check(CTX, "ir2/run-1/radio/rx/2", msg)
        assert inside
    except wire.WireError as exc:
        assert not inside and exc.reason == "out_of_bounds"


def test_caps_per_kind_are_configurable():
    raw = wire.encode("robot/0", 1, 0, "decision", {"target": (1, 2), "free_cells": 3})
    caps = wire.message_caps({"decision": len(raw) - 1})
    with pytest.raises(wire.WireError) as exc:
        wire.decode(raw, caps)
    assert exc.value.reason == "oversized"
    assert wire.decode(raw, wire.message_caps({"decision": len(raw)})).kind == "decision"
    for bad in ({"nope": 10}, {"share": 0}, {"share": True}):
        with pytest.raises(ValueError):
            wire.message_caps(bad)


def test_reasons_of_the_run_checks():
    keys = wire.Keys("run-1")
    ctx = validate.Context(keys, 3, SHAPE)
    decision = lambda sender, target: wire.decode(wire.encode(sender, 5, 1, "decision",  # noqa: E731
                                                              {"target": target, "free_cells": 3}))

    def reason(key, msg):
        try:
            validate.check(ctx, key, msg)
        except wire.WireError as exc:
            return exc.reason
        return None

    assert reason(keys.decision(1), decision("robot/1", (39, 29))) is None
    assert reason(keys.decision(1), decision("robot/1", (40, 29))) == "out_of_bounds"
    assert reason(keys.decision(1), decision("robot/2", (3, 3))) == "spoofed"  # another robot's key
    assert reason(keys.decision(1), decision("robot/9", (3, 3))) == "spoofed"  # not in the roster
    assert reason(keys.obs(1), decision("robot/1", (3, 3))) == "wrong_key"
    assert reason(keys.decision(7), decision("robot/1", (3, 3))) == "wrong_key"  # no robot 7
    links = {"links": np.zeros((4, 4), bool), "positions": np.zeros((4, 2), np.int32), "robots": [0, 1, 2]}
    assert reason(keys.links, wire.decode(wire.encode("world/0", 1, 1, "links", links))) == "out_of_bounds"
    share = {"dst": 1, "belief": encode_delta(Belief((31, 40)).delta_since(0)),
             "record": {"position": np.array([1, 1], np.int32), "step": 0, "explored_cells": 0, "intent": {}},
             "teammates": {}, "graph": None}
    assert reason(keys.rx(1), wire.decode(wire.encode("robot/0", 1, 1, "share", share))) == "out_of_bounds"
    assert reason(keys.rx(2), wire.decode(wire.encode("robot/0", 1, 1, "share", share))) == "wrong_key"
    assert reason(keys.tx(0), wire.decode(wire.encode("robot/0", 1, 1, "share", share))) is None  # broker forwards
    early = validate.Context(keys)  # a robot before its start message
    with pytest.raises(wire.WireError) as exc:
        validate.check(early, keys.rx(1), wire.decode(wire.encode("robot/0", 1, 1, "share", share)))
    assert exc.value.reason == "early"


def test_replays_and_resends():
    d = wire.Deduper()
    msg = lambda seq, tick, n=0: wire.decode(wire.encode("world/0", seq, tick, "tick_end", {"sent": n}))  # noqa: E731
    assert d.verdict(msg(10, 5)) is None
    assert d.verdict(msg(10, 5)) == "duplicate"  # the same bytes again: a resend
    assert d.verdict(msg(10, 5, n=1)) == "replayed"  # the same number, other content
    assert d.verdict(msg(11, 4)) == "replayed"  # an older tick under a newer number
    assert d.verdict(msg(9, 6)) == "replayed"  # a newer tick under an older number
    assert d.verdict(msg(9, 5)) is None  # late but in order (another key's message)
    assert d.verdict(msg(12, 8)) is None and d.verdict(msg(10, 5)) == "replayed"  # a copy ticks old
    assert d.verdict(msg(2_000_000, 8), ordered=False) is None and d.verdict(msg(13, 8)) is None
