import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ir2swarm.belief import (FREE, OCCUPIED, UNKNOWN, Belief, BeliefDelta, DeltaError, decode_delta,
                             encode_delta, merge_grids)

grids = arrays(np.uint8, (12, 9), elements=st.integers(0, 2))


def belief_of(grid):
    b = Belief(grid.shape)
    flat = np.flatnonzero(grid)
    b._apply(flat, grid.reshape(-1)[flat])
    return b


@settings(max_examples=60, deadline=None)
@given(grids, grids, grids)
def test_merge_is_monotone_commutative_idempotent_associative(a, b, c):
    ab = merge_grids(a, b)
    assert np.array_equal(ab, merge_grids(b, a))
    assert np.array_equal(merge_grids(ab, b), ab)
    assert np.array_equal(merge_grids(ab, c), merge_grids(a, merge_grids(b, c)))
    assert (ab >= a).all() and (ab >= b).all()  # a known cell is never lost
    # the Belief object agrees with the pure function, both directions
    x, y = belief_of(a), belief_of(b)
    x.merge(y)
    y.merge(belief_of(a))
    assert np.array_equal(x.grid, ab) and np.array_equal(y.grid, ab)
    assert x.free_cells == int((ab == FREE).sum())


@settings(max_examples=40, deadline=None)
@given(grids, grids)
def test_delta_since_replays_exactly_what_changed(a, b):
    x = belief_of(a)
    v = x.version
    x.merge(belief_of(b))
    y = belief_of(a)
    y.apply_delta(x.delta_since(v))
    assert np.array_equal(y.grid, x.grid)
    wire = decode_delta(encode_delta(x.delta_since(0)))
    z = Belief(a.shape)
    z.apply_delta(wire)
    assert np.array_equal(z.grid, x.grid)


@settings(max_examples=40, deadline=None)
@given(grids)
def test_frontier_is_free_cells_next_to_unknown(a):
    b = belief_of(a)
    padded = np.pad(a == UNKNOWN, 1)
    near = np.zeros_like(a, dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= padded[1 + dy : 1 + dy + a.shape[0], 1 + dx : 1 + dx + a.shape[1]]
    assert np.array_equal(b.frontier, (a == FREE) & near)


def test_frontier_updates_incrementally_after_observe():
    b = Belief((20, 20))
    b.observe(np.arange(5, 10), np.full(5, 5), np.zeros(5, bool))
    assert b.frontier[5:10, 5].all()
    rows, cols = np.mgrid[3:13, 3:8]
    occ = (cols == 3) | (cols == 7) | (rows == 3) | (rows == 12)
    b.observe(rows.ravel(), cols.ravel(), occ.ravel())
    assert not b.frontier.any()  # enclosed room: nothing left to explore
    assert b.free_cells == int((~occ).sum())


def test_versions_and_delta_errors():
    b = Belief((10, 10))
    assert b.observe(np.array([1]), np.array([1]), np.array([False])) == 1
    assert b.observe(np.array([1]), np.array([1]), np.array([False])) == 0  # no change, no version
    assert b.version == 1
    assert len(b.delta_since(1)) == 0
    with pytest.raises(DeltaError):
        b.delta_since(5)
    with pytest.raises(DeltaError, match="cannot apply"):
        b.apply_delta(BeliefDelta((5, 5), 0, 1, np.array([0]), np.array([FREE], np.uint8)))


@pytest.mark.parametrize("junk", [b"", b"\x00\x01", b"\xc1", encode_delta(BeliefDelta((4, 4), 0, 1, np.array([3]), np.array([OCCUPIED], np.uint8)))[:-3]])
def test_malformed_wire_delta_is_a_clear_error(junk):
    with pytest.raises(DeltaError):
        decode_delta(junk)


def test_wire_delta_rejects_a_box_outside_the_map():
    import msgpack
    bad = msgpack.packb({"fmt": 1, "shape": [4, 4], "base": 0, "version": 1, "box": [2, 2, 5, 5], "cells": b""})
    with pytest.raises(DeltaError, match="does not fit"):
        decode_delta(bad)


def test_large_merge_takes_the_dense_path_and_stays_exact():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 3, (300, 300)).astype(np.uint8)
    b = rng.integers(0, 3, (300, 300)).astype(np.uint8)
    x, y = belief_of(a), belief_of(b)
    v = x.version
    changed = x.merge(y)
    assert changed == int((b > a).sum()) > 20_000  # above the dense threshold
    merged = merge_grids(a, b)
    assert np.array_equal(x.grid, merged)
    assert x.free_cells == int((merged == FREE).sum())
    assert np.array_equal(x.frontier, belief_of(merged).frontier) and x.frontier.dtype == bool
    replay = belief_of(a)
    replay.apply_delta(x.delta_since(v))  # the packed change log unpacks to the same cells
    assert np.array_equal(replay.grid, merged)
    assert len(x.delta_since(v)) == changed
