"""Belief sharing between robot agents: deltas round-trip exactly, a receiver that missed messages
notices the gap and a resync restores it; end to end over a lossy radio, resyncs happen and the
run still completes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ir2swarm import wire
from ir2swarm.belief import Belief, decode_delta, encode_delta
from robot_agent.sharing import BeliefSharing, whole_belief_size

from tests.test_runtime_launch import launch


def scan(belief: Belief, rng: np.random.Generator, n: int = 40) -> None:
    h, w = belief.shape
    belief.observe(rng.integers(0, h, n), rng.integers(0, w, n), rng.random(n) < 0.3)


def through_wire(payload: bytes, tick: int = 0):
    """A share as it travels: envelope, decode, validated belief delta."""
    rec = {"position": np.array([0, 0], np.int32), "step": tick, "explored_cells": 0, "intent": {}}
    raw = wire.encode("robot/0", tick + 1, tick, "share", {"dst": 1, "belief": payload, "record": rec,
                                                          "teammates": {}, "graph": None})
    return wire.belief_delta(wire.decode(raw).body)


def test_deltas_round_trip_and_keep_the_receiver_exact():
    rng = np.random.default_rng(0)
    a, b = BeliefSharing(Belief((50, 60))), BeliefSharing(Belief((50, 60)))
    for tick in range(6):
        scan(a.belief, rng)
        scan(b.belief, rng)
        assert a.incoming(1, through_wire(b.outgoing(0), tick))
        assert b.incoming(0, through_wire(a.outgoing(1), tick))
        assert np.array_equal(a.belief.grid, b.belief.grid)  # each holds the union
    assert a.gaps == b.gaps == 0


def test_a_missed_message_is_detected_and_a_resync_restores_the_receiver():
    rng = np.random.default_rng(1)
    sender, receiver = BeliefSharing(Belief((50, 60))), BeliefSharing(Belief((50, 60)))
    for tick in range(5):
        scan(sender.belief, rng)
        payload = sender.outgoing(1)
        if tick == 2:
            continue  # lost on the radio
        in_sync = receiver.incoming(0, through_wire(payload, tick))
        assert in_sync == (tick < 2)
    lacking = sender.belief.grid > receiver.belief.grid
    assert lacking.any()  # the lost scan's cells are missing
    since = receiver.resync_from(0)
    receiver.apply_resync(0, decode_delta(sender.reply_resync(since)))
    assert np.array_equal(receiver.belief.grid, sender.belief.grid)
    assert receiver.have[0] == sender.belief.version
    scan(sender.belief, rng)  # and the next delta is in sync again
    assert receiver.incoming(0, through_wire(sender.outgoing(1), 5))


def test_settled_ticks_send_only_new_cells_and_stay_exact():
    """After a lossless tick in which everybody heard everybody, nobody re-sends what it merged,
    the receivers' gap checks still pass, and every member still ends each tick with the union."""
    rng = np.random.default_rng(3)
    team = [BeliefSharing(Belief((40, 40))) for _ in range(3)]
    for tick in range(8):
        for s in team:
            scan(s.belief, rng)
        own = [s.belief.delta_since(s.held.get((i + 1) % 3, 0) if tick else 0) for i, s in enumerate(team)]
        shares = {(i, k): team[i].outgoing(k) for i in range(3) for k in range(3) if k != i}
        if tick:  # only the sender's own news since the last tick travels
            for i in range(3):
                assert len(decode_delta(shares[i, (i + 1) % 3])) <= len(own[i])
        for (i, k), payload in sorted(shares.items()):
            assert team[k].incoming(i, through_wire(payload, tick))  # no gap shown
        for i, s in enumerate(team):
            s.settle([k for k in range(3) if k != i])
        assert all(np.array_equal(s.belief.grid, team[0].belief.grid) for s in team)
    assert sum(s.gaps for s in team) == 0


def test_whole_belief_size_is_the_encoded_whole_belief():
    rng = np.random.default_rng(4)
    b = Belief((30, 50))
    assert whole_belief_size(b.grid, b.version) == len(encode_delta(b.delta_since(0)))
    for _ in range(5):
        scan(b, rng)
        assert whole_belief_size(b.grid, b.version) == len(encode_delta(b.delta_since(0)))


def test_narrowed_graph_arrays_keep_their_values():
    nodes = np.array([[3, 499], [250, 0]], np.int64)
    edges = np.array([[0, 1]], np.int64)
    packed, size = wire.prepack({"nodes": wire.narrow_ints(nodes), "edges": wire.narrow_ints(edges)})
    rec = {"position": np.array([0, 0], np.int32), "step": 0, "explored_cells": 0, "intent": {}}
    raw = wire.encode("robot/0", 1, 0, "share", {"dst": 1, "belief": b"", "record": rec, "teammates": {},
                                                "graph": packed})
    graph = wire.decode(raw).body["graph"]
    assert graph["nodes"].dtype == np.uint16 and np.array_equal(graph["nodes"], nodes)
    assert np.array_equal(graph["edges"], edges) and size < len(wire.pack_value({"nodes": nodes, "edges": edges}))


def test_resync_without_the_base_sends_everything():
    rng = np.random.default_rng(2)
    s = BeliefSharing(Belief((20, 20)))
    scan(s.belief, rng)
    full = decode_delta(s.reply_resync(s.belief.version + 7))  # a base the sender never had
    assert full.base_version == 0 and np.array_equal(
        np.flatnonzero(s.belief.grid.reshape(-1)), full.indices)


@pytest.mark.slow
def test_lossy_radio_run_resyncs_and_completes(tmp_path):
    from ir2swarm.maps import generate
    from ir2swarm.maps.io import save_png

    map_path = tmp_path / "small.png"
    save_png(generate("hybrid", 5, width=250, height=250, rooms=(6, 8), long=(1, 2)), map_path)
    cfg = tmp_path / "lossy.yaml"
    cfg.write_text("comms:\n  model: proximity\n  range: 60.0\n  loss: 0.4\n  latency_ticks: 1\n")
    run_dir = tmp_path / "run"
    done = launch(["--robots", "3", "--map", str(map_path), "--planner", "nearest", "--max-steps", "40",
                   "--config", str(cfg), "--out", str(run_dir)])
    assert done.returncode == 0, done.stdout[-3000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    m = summary["messages"]
    assert m["dropped"] > 0 and m["delivered"] > 0
    assert sum(r["resyncs"] for r in summary["robots"]) > 0
    agents = [json.loads((run_dir / f"robot-{k}.json").read_text()) for k in range(3)]
    assert sum(a["gaps"] for a in agents) > 0
