"""The comms broker as a real process: forwards only over the links it is given, relays over
several hops, rejects a robot transmitting as another; this test plays the world and the robots."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ir2swarm import wire
from ir2swarm.belief import Belief, encode_delta
from ir2swarm.runtime.session import Inbox, client_session, free_loopback_endpoint, open_router, publisher, wait_for_tokens

RUN = "radio-test"


@pytest.fixture
def router():
    endpoint = free_loopback_endpoint()
    session = open_router(endpoint)
    yield endpoint
    session.close()


def share_body(dst: int, sender: int) -> dict:
    b = Belief((20, 20))
    b.observe(np.array([sender]), np.array([dst]), np.array([False]))
    rec = {"position": np.array([sender, 0], np.int32), "step": 0, "explored_cells": 1, "intent": {}}
    return {"dst": dst, "belief": encode_delta(b.delta_since(0)), "record": rec, "teammates": {}, "graph": None}


def test_broker_forwards_only_over_links_and_relays(router, tmp_path):
    keys = wire.Keys(RUN)
    broker = subprocess.Popen([sys.executable, "-m", "comms_broker", "--connect", router, "--run", RUN,
                               "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, start_new_session=True)
    try:
        with client_session(router) as s:
            inboxes = {k: Inbox(s, [keys.rx(k)]) for k in range(4)}
            assert not wait_for_tokens(s, keys, {("broker", "0")}, timeout=60), "broker did not come up"
            world = wire.Outbox("world")
            robots = {k: wire.Outbox("robot", k) for k in range(4)}
            tx = {k: publisher(s, keys.tx(k)) for k in range(4)}
            time.sleep(0.3)  # let the broker's subscriptions reach the router
            # a chain 0 - 1 - 2, and robot 3 out of everybody's range
            links = np.zeros((4, 4), bool)
            links[0, 1] = links[1, 0] = links[1, 2] = links[2, 1] = True
            s.put(keys.links, world.encode("links", 0, {"links": links, "positions": np.zeros((4, 2), np.int32),
                                                        "robots": [0, 1, 2, 3]}))
            tx[0].put(robots[0].encode("share", 0, share_body(2, 0)))  # two hops, one relay
            tx[0].put(robots[0].encode("share", 0, share_body(3, 0)))  # no route
            tx[1].put(robots[1].encode("share", 0, share_body(0, 1)))  # direct
            tx[3].put(robots[2].encode("share", 0, share_body(0, 2)))  # robot 2's envelope on robot 3's key
            for k in range(4):
                tx[k].put(robots[k].encode("tick_end", 0, {"sent": 1}))
            got: dict[int, list[wire.Message]] = {k: [] for k in range(4)}
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline and sum(m.kind == "delivered" for v in got.values() for m in v) < 4:
                for k, inbox in inboxes.items():
                    got[k] += [m for _key, m in inbox.poll(0.01)]
            shares = {k: [(m.sender, m.body["dst"]) for m in v if m.kind == "share"] for k, v in got.items()}
            assert shares == {0: [("robot/1", 0)], 1: [], 2: [("robot/0", 2)], 3: []}
            delivered = {k: [m.body for m in v if m.kind == "delivered"] for k, v in got.items()}
            assert delivered[3] == [{"members": [3], "count": 0}]
            assert delivered[0] == [{"members": [0, 1, 2], "count": 1}]
            s.put(keys.control, world.encode("stop", 0, {"reason": "test", "success": True}))
        broker.wait(timeout=20)
    finally:
        if broker.poll() is None:
            os.killpg(broker.pid, signal.SIGKILL)
        out = broker.communicate()[0]
    assert broker.returncode == 0, out
    report = json.loads((tmp_path / "broker.json").read_text())
    assert report["delivered"] == 2 and report["relayed"] == 1 and report["unreachable"] == 1
    assert report["rejected"] == 1  # the spoofed sender
