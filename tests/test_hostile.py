"""Hostile input during a live run: >= 10,000 random and mutated payloads on every key the
processes listen on; every process stays up, every bad message is rejected and counted by reason,
and the run ends exactly as the in-process evaluation of the same seed (so nothing bad was applied:
one wrong cell or pose would change a robot's explored cells, distance or the step count)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
import zenoh

from ir2swarm import wire
from ir2swarm.belief import Belief, encode_delta
from ir2swarm.maps import load_map
from ir2swarm.runtime.session import free_loopback_endpoint, open_router
from tests.test_runtime_launch import MAX_STEPS, ROBOTS, SEED, _kill_group, assert_no_survivors, eval_episode
from tests.test_runtime_launch import small_map  # noqa: F401 (fixture)

PAYLOADS = 10_500
CAPS = {"obs": 65536, "share": 262144, "links": 16384, "decision": 2048}  # runtime.max_message_bytes
EXPECTED = {"malformed", "truncated", "oversized", "version", "type", "unknown_kind", "wrong_key", "replayed",
            "spoofed", "out_of_bounds"}


def listened_keys(keys: wire.Keys, n: int) -> list[str]:
    return ([keys.obs(k) for k in range(n)] + [keys.rx(k) for k in range(n)] + [keys.tx(k) for k in range(n)]
            + [keys.decision(k) for k in range(n)] + [keys.links, keys.control, keys.progress])


class Fuzzer:
    """Payloads built from real captured messages (each at least two ticks old, so the receiver
    already took the original) and from scratch; each has a defect by construction."""

    def __init__(self, rng: np.random.Generator, keys: wire.Keys, n: int, shape: tuple[int, int]):
        self.rng, self.keys, self.n, self.shape = rng, keys, n, shape
        self.captured: list[tuple[str, bytes, wire.Message]] = []
        self.newest_tick = 0
        self.top_seq = 0
        self.ours: set[int] = set()  # hashes of what we sent (our own puts come back to the capture)

    def capture(self, key: str, raw: bytes) -> None:
        if hash(raw) in self.ours:
            return
        try:
            msg = wire.decode(raw)
        except wire.WireError:
            return
        self.captured.append((key, raw, msg))
        self.top_seq = max(self.top_seq, msg.seq)
        if msg.sender == "world/0":
            self.newest_tick = max(self.newest_tick, msg.tick)

    def old(self) -> list[tuple[str, bytes, wire.Message]]:
        return [c for c in self.captured if c[2].tick <= self.newest_tick - 2]

    def fresh_seq(self) -> int:  # above anything any sender has used: only the defect stops it
        self.top_seq += 1_000_000_000
        return self.top_seq

    def envelope(self, msg: wire.Message, **changes) -> dict:
        env = {"v": wire.SCHEMA_VERSION, "from": msg.sender, "seq": self.fresh_seq(), "tick": self.newest_tick,
               "kind": msg.kind, "body": dict(msg.body)}
        env.update(changes)
        return env

    def pack(self, env: dict) -> bytes:
        return wire.pack_value(env)

    def payloads(self, count: int, keys: list[str]):
        pool = self.old()
        assert pool, "nothing captured yet"
        makers = [self.random_bytes, self.flip_body, self.truncate, self.oversize, self.version, self.kind,
                  self.wrong_type, self.spoof, self.replay_edited, self.renumber_old, self.out_of_bounds,
                  self.wrong_key, self.replay_verbatim]
        for i in range(count):
            key, raw, msg = pool[int(self.rng.integers(len(pool)))]
            key, payload = makers[i % len(makers)](key, raw, msg, keys)
            self.ours.add(hash(payload))
            yield key, payload

    # -- one defect each ---------------------------------------------------------------------------
    def random_bytes(self, key, raw, msg, keys):
        return keys[int(self.rng.integers(len(keys)))], self.rng.bytes(int(self.rng.integers(0, 300)))

    def flip_body(self, key, raw, msg, keys):
        start = raw.find(b"\xa4body") + 5  # the header fields have their own mutations below
        data = bytearray(raw)
        at = int(self.rng.integers(start, len(data)))
        data[at] ^= int(self.rng.integers(1, 256))
        return key, bytes(data)

    def truncate(self, key, raw, msg, keys):
        return key, raw[: int(self.rng.integers(0, len(raw)))]

    def oversize(self, key, raw, msg, keys):
        if msg.kind in ("share", "tick_end", "delivered") and int(self.rng.integers(2)):
            # a delivered over its own cap (64 KB), under the largest on the key (a share's)
            body = {"members": [0] * 70_000, "count": 0}
            return keys_rx(self.keys, key), self.pack(self.envelope(msg, kind="delivered", body=body, **{"from": "broker/0"}))
        if msg.kind in ("tick_end", "delivered"):
            key, msg = key.replace("/rx/", "/tx/"), wire.Message(msg.sender, msg.seq, msg.tick, "share", {})
        cap = CAPS.get(msg.kind, wire.DEFAULT_MAX_BYTES[msg.kind])
        return key, raw + bytes(cap)  # more than anything on this key may be

    def version(self, key, raw, msg, keys):
        return key, self.pack(self.envelope(msg, v=int(self.rng.choice([0, 2, 99]))))

    def kind(self, key, raw, msg, keys):
        return key, self.pack(self.envelope(msg, kind=str(self.rng.choice(["nope", "OBS", "", "share2"]))))

    def wrong_type(self, key, raw, msg, keys):
        body = dict(msg.body)
        name = sorted(body)[int(self.rng.integers(len(body)))]
        body[name] = ["x", {"a": 1}, ["y"]][int(self.rng.integers(3))]  # no field of these kinds takes them
        if int(self.rng.integers(3)) == 0:
            body.pop(name)
        return key, self.pack(self.envelope(msg, body=body))

    def spoof(self, key, raw, msg, keys):
        k = msg.sender_id
        others = {"world": ["world/1", "broker/0", "robot/0", "driver/0"], "broker": ["broker/1", "world/0"],
                  "robot": [f"robot/{self.n + 5}", "world/0", "broker/0", f"robot/{(k + 1) % self.n}"]}
        sender = str(self.rng.choice(others[msg.sender.split("/")[0]]))
        if msg.kind == "share" and "/radio/rx/" in key:  # any teammate may send on rx: pose as the receiver
            sender = str(self.rng.choice([f"robot/{key.rsplit('/', 1)[1]}", f"robot/{self.n + 1}", "robot/999"]))
        return key, self.pack(self.envelope(msg, **{"from": sender}))

    def replay_edited(self, key, raw, msg, keys):  # a seen (sender, seq) with other content
        env = wire.unpack_value(raw)
        env["tick"] = int(env["tick"]) + int(self.rng.integers(1, 5))
        return key, self.pack(env)

    def renumber_old(self, key, raw, msg, keys):  # an old message under a new, higher number
        env = wire.unpack_value(raw)
        env["seq"] = self.fresh_seq()
        return key, self.pack(env)

    def replay_verbatim(self, key, raw, msg, keys):
        return key, raw

    def wrong_key(self, key, raw, msg, keys):  # (never a key that carries the kind: that is a forgery)
        carried_on = {"obs": "/world/obs/", "share": "/radio/", "decision": "/decision", "links": "/world/links",
                      "progress": "/world/progress", "tick_end": "/radio/tx/", "delivered": "/radio/rx/"}
        others = [k for k in keys if carried_on[msg.kind] not in k]
        return others[int(self.rng.integers(len(others)))], self.pack(self.envelope(msg))

    def out_of_bounds(self, key, raw, msg, keys):
        h, w = self.shape
        b = dict(msg.body)
        far = [int(w + self.rng.integers(0, 50)), int(self.rng.integers(-40, h + 40))]
        if msg.kind == "obs":
            pick = int(self.rng.integers(4))
            if pick == 0:
                b["pose"] = np.array(far, np.int32).clip(0)
            elif pick == 1:
                b["rows"] = np.asarray(b["rows"]).copy()
                if len(b["rows"]):
                    b["rows"][0] = h + 3
                else:
                    b["pose"] = np.array([w, h], np.int32)
            elif pick == 2:
                b["connected"] = [self.n + 2]
            else:
                b["cols"] = np.asarray(b["cols"])[:-1] if len(b["cols"]) else np.array([w], np.int32)
                b["rows"] = np.asarray(b["rows"])[: len(b["cols"])]
        elif msg.kind == "decision":
            b["target"] = tuple(far) if int(self.rng.integers(2)) else (-1, 3)
        elif msg.kind == "share":
            pick = int(self.rng.integers(4))
            if pick == 0:  # a belief for another map
                other = Belief((h + 1, w))
                other.observe(np.array([h]), np.array([0]), np.array([False]))
                b["belief"] = encode_delta(other.delta_since(0))
            elif pick == 1:
                b["record"] = dict(b["record"], position=np.array(far, np.int32).clip(0))
            elif pick == 2:
                b["teammates"] = {self.n + 3: b["record"]}
            else:
                b["graph"] = {"nodes": np.array([[w + 10, 0], [0, 0]], np.int64), "edges": np.array([[0, 5]], np.int64)}
        elif msg.kind == "links":
            m = self.n + 1
            b.update(links=np.zeros((m, m), bool), positions=np.zeros((m, 2), np.int32))
        elif msg.kind == "delivered":
            b["members"] = [self.n + 7]
        elif msg.kind == "tick_end":
            b["sent"] = self.n + 4
        else:  # progress: nobody applies it; make it a bad sender instead
            return key, self.pack(self.envelope(msg, **{"from": "world/3"}))
        return key, self.pack(self.envelope(msg, body=b))


def keys_rx(keys: wire.Keys, key: str) -> str:
    """The receive key of the robot a share on `key` (tx or rx) is about."""
    return keys.rx(int(key.rsplit("/", 1)[1]))


def _start_launch(router: str, run_dir, map_path, cfg_path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ir2swarm.cli", "launch", "--no-progress", "--connect", router,
                             "--robots", str(ROBOTS), "--map", str(map_path), "--planner", "nearest",
                             "--seed", str(SEED), "--max-steps", str(MAX_STEPS), "--config", str(cfg_path),
                             "--out", str(run_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


@pytest.mark.slow
def test_fuzzing_a_live_run_changes_nothing(small_map, tmp_path):  # noqa: F811
    map_path, base_cfg = small_map
    cfg_path = tmp_path / "hostile.yaml"
    assert base_cfg.read_text().rstrip().splitlines()[-2] == "runtime:"  # the caps go under it
    # ticks paced at >= 0.4 s (same results), so the run outlasts the whole fuzz on a busy machine
    cfg_path.write_text(base_cfg.read_text() + "  min_tick: 0.4\n  max_message_bytes:\n"
                        + "".join(f"    {k}: {v}\n" for k, v in CAPS.items()))
    run_dir = tmp_path / "run"
    endpoint = free_loopback_endpoint()
    router = open_router(endpoint)
    proc = _start_launch(endpoint, run_dir, map_path, cfg_path)
    sent = 0
    try:
        deadline = time.monotonic() + 90
        while not (run_dir / "processes.json").exists():
            assert proc.poll() is None and time.monotonic() < deadline, "launch never came up"
            time.sleep(0.1)
        info = json.loads((run_dir / "processes.json").read_text())
        keys = wire.Keys(info["run"])
        shape = load_map(str(map_path)).shape
        fuzz = Fuzzer(np.random.default_rng(9), keys, ROBOTS, shape)
        capture = router.declare_subscriber(f"{keys.base}/**", zenoh.handlers.FifoChannel(100_000))
        targets = listened_keys(keys, ROBOTS)

        def take() -> None:
            while (s := capture.try_recv()) is not None:
                fuzz.capture(str(s.key_expr), s.payload.to_bytes())

        while not (fuzz.newest_tick >= 4 and {m.kind for _k, _r, m in fuzz.old()} >= {"obs", "share", "decision"}):
            assert proc.poll() is None and time.monotonic() < deadline, "the run never got going"
            take()
            time.sleep(0.02)
        t0 = time.monotonic()
        batch = []
        for key, payload in fuzz.payloads(PAYLOADS, targets):
            batch.append((key, payload))
            if len(batch) == 250:  # in bursts, so the processes' queues never fill up
                for k, p in batch:
                    router.put(k, p, congestion_control=zenoh.CongestionControl.BLOCK)  # never dropped on the way: every payload must be judged
                sent += len(batch)
                batch = []
                take()
                time.sleep(0.03)
        for k, p in batch:
            router.put(k, p, congestion_control=zenoh.CongestionControl.BLOCK)  # never dropped on the way: every payload must be judged
        sent += len(batch)
        for k in range(ROBOTS):  # resync queries with nonsense parameters, too
            for params in ("since=abc;from=x", "since=-5;from=99", ""):
                router.get(f"{keys.resync(k, (k + 1) % ROBOTS)}?{params}", timeout=0.5)
        fuzz_s = time.monotonic() - t0
        procs = info["processes"]
        dead = [p for p in procs if not psutil.pid_exists(p["pid"]) or psutil.Process(p["pid"]).status() == "zombie"]
        assert not dead, f"died under fuzzing: {dead}"
        out, _ = proc.communicate(timeout=150)
        capture.undeclare()
    finally:
        _kill_group(proc.pid)
        router.close()
    print(f"fuzz: {sent} payloads in {fuzz_s:.1f} s")
    assert sent >= 10_000
    assert proc.returncode == 0, out[-3000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["success"] and set(summary["exit_codes"].values()) == {0}
    by_reason = summary["messages"]["rejected_by_reason"]
    print("rejected by reason:", by_reason)
    assert EXPECTED <= set(by_reason), f"reasons never counted: {EXPECTED - set(by_reason)}"
    assert sum(by_reason.values()) == summary["messages"]["rejected"]
    assert summary["messages"]["rejected"] >= 0.8 * sent  # (verbatim replays count as resends)
    # nothing bad was applied: the run is the evaluation's episode to the cell
    expected = eval_episode(map_path.parent, base_cfg, "nearest")
    assert summary["steps"] == expected["steps"]
    assert [r["distance"] for r in summary["robots"]] == expected["distance"]
    assert [r["explored"] for r in summary["robots"]] == expected["explored"]
    assert_no_survivors(run_dir)
