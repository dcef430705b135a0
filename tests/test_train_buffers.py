"""Training buffers kept across --resume: the file round trip, its refusals, and a resumed run that
ends where an uninterrupted one does."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from ir2swarm.policy.batch import GraphInput
from ir2swarm.train.buffers import BufferFileError, load_buffers, save_buffers
from ir2swarm.train.config import load_train_config
from ir2swarm.train.sac import SampleBuffer
from ir2swarm.train.trainer import Trainer

SMOKE = str(Path(__file__).resolve().parents[1] / "configs" / "train-smoke.yaml")


def _graph(rng: np.random.Generator, n: int) -> GraphInput:
    degree = rng.integers(0, 3, size=n)
    indptr = np.concatenate([[0], np.cumsum(degree + 1)]).astype(np.int32)
    indices = np.concatenate([[i, *rng.integers(0, n, size=d)] for i, d in enumerate(degree)]).astype(np.int32)
    slots = np.full(5, -1, np.int64)
    slots[: min(n, 3)] = np.arange(min(n, 3))
    return GraphInput(rng.normal(size=(n, 4)).astype(np.float32), indptr, indices, int(rng.integers(n)),
                      slots, slots >= 0)


def _buffers(rng: np.random.Generator, capacity: int = 6) -> dict:
    replay, dataset = SampleBuffer(capacity), SampleBuffer(capacity)
    states = [_graph(rng, int(n)) for n in rng.integers(1, 9, size=capacity + 3)]
    replay.extend({"obs": s, "next": s2, "action": i % 3, "reward": float(rng.normal()), "done": i == 7,
                   "robot": i % 2, "label": -1, "return": float(rng.normal())}
                  for i, (s, s2) in enumerate(zip(states, states[1:])))  # s' is the next s: shared
    dataset.extend((s, i % 3) for i, s in enumerate(states[:4]))
    return {"replay": replay, "dataset": dataset}


def _same_graph(a: GraphInput, b: GraphInput) -> bool:
    return (a.current == b.current and all(np.array_equal(getattr(a, f), getattr(b, f)) and
                                            getattr(a, f).dtype == getattr(b, f).dtype
                                            for f in ("features", "indptr", "indices", "slots", "slot_mask")))


def test_buffers_round_trip_items_fields_and_shared_states(tmp_path):
    rng = np.random.default_rng(3)
    saved = _buffers(rng)
    stamp = {"episode": 4, "updates": 9}
    save_buffers(tmp_path / "b.npz", saved, stamp)
    loaded = {"replay": SampleBuffer(6), "dataset": SampleBuffer(6)}
    assert load_buffers(tmp_path / "b.npz", loaded, stamp) is None
    for name in saved:
        assert loaded[name].added == saved[name].added and len(loaded[name]) == len(saved[name])
    for a, b in zip(saved["replay"].items, loaded["replay"].items):
        assert a.keys() == b.keys()
        assert all(a[k] == b[k] and type(a[k]) is type(b[k]) for k in a if k not in ("obs", "next"))
        assert _same_graph(a["obs"], b["obs"]) and _same_graph(a["next"], b["next"])
    items = list(loaded["replay"].items)
    assert all(p["next"] is q["obs"] for p, q in zip(items, items[1:]))  # stored once, shared again
    for (ga, la), (gb, lb) in zip(saved["dataset"].items, loaded["dataset"].items):
        assert la == lb and _same_graph(ga, gb)
    assert loaded["replay"].items.maxlen == 6  # still a FIFO of its capacity
    # empty buffers round-trip too
    empty = {"replay": SampleBuffer(3), "dataset": SampleBuffer(3)}
    save_buffers(tmp_path / "e.npz", empty, stamp)
    assert load_buffers(tmp_path / "e.npz", {"replay": SampleBuffer(3), "dataset": SampleBuffer(3)}, stamp) is None


def test_buffers_from_another_checkpoint_or_damaged_are_refused_and_leave_the_buffers(tmp_path):
    rng = np.random.default_rng(4)
    save_buffers(tmp_path / "b.npz", _buffers(rng), {"episode": 4, "updates": 9})
    target = {"replay": SampleBuffer(6), "dataset": SampleBuffer(6)}
    why = load_buffers(tmp_path / "b.npz", target, {"episode": 5, "updates": 9})
    assert "another point" in why and len(target["replay"]) == 0
    assert "not found" in load_buffers(tmp_path / "none.npz", target, {"episode": 4, "updates": 9})
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(BufferFileError, match="unreadable"):
        load_buffers(tmp_path / "bad.npz", target, {})
    whole = (tmp_path / "b.npz").read_bytes()
    (tmp_path / "short.npz").write_bytes(whole[: len(whole) // 2])  # cut short (a full disk)
    with pytest.raises(BufferFileError, match="unreadable"):
        load_buffers(tmp_path / "short.npz", target, {"episode": 4, "updates": 9})
    # a pickled object array is never unpickled
    np.savez(tmp_path / "obj.npz", format=np.array(1), evil=np.array([{"a": 1}], dtype=object))
    with pytest.raises(BufferFileError):
        load_buffers(tmp_path / "obj.npz", target, {})
    # a file cut short of a column is damaged, not half-loaded
    good = dict(np.load(tmp_path / "b.npz"))
    del good["replay.value.reward"]
    good["replay.value.action"] = good["replay.value.action"][:-1]
    np.savez(tmp_path / "cut.npz", **good)
    with pytest.raises(BufferFileError, match="damaged"):
        load_buffers(tmp_path / "cut.npz", target, {"episode": 4, "updates": 9})
    assert len(target["replay"]) == 0 and len(target["dataset"]) == 0


def _weights(trainer: Trainer) -> dict:
    return {**{f"pi.{k}": v for k, v in trainer.policy.state_dict().items()},
            **{f"q.{k}": v for k, v in trainer.sac.critic.state_dict().items()}}


@pytest.mark.parametrize("keep", [True, False])
def test_a_resumed_run_ends_where_an_uninterrupted_one_does(tmp_path, keep):
    """Stopped after its first SAC episode and resumed, a run ends with the weights of the same run
    done in one go, because the replay it samples from is restored (keep=False: it is not, and
    the runs part: the check can fail)."""
    base = load_train_config(SMOKE, {"checkpoint_buffers": keep, "validation": {"episodes": 0}})
    total = base.bc.episodes + base.sac.episodes

    def config(name: str, sac_episodes: int):
        return dataclasses.replace(base, out=str(tmp_path / name), sac=dataclasses.replace(base.sac, episodes=sac_episodes))

    whole = Trainer(config("whole", base.sac.episodes), progress=False)
    whole.run()
    first = Trainer(config("parts", base.sac.episodes - 1), progress=False)
    first.run()
    assert (tmp_path / "parts" / "buffers.npz").exists() == keep
    second = Trainer(config("parts", base.sac.episodes), resume=True, progress=False)
    assert len(second.replay) == (len(first.replay) if keep else 0)
    second.run()
    assert second.episode == whole.episode == total and second.updates > first.updates
    a, b = _weights(whole), _weights(second)
    same = all(torch.equal(a[k], b[k]) for k in a)
    assert same == keep


def test_a_failed_buffer_write_still_checkpoints(tmp_path, monkeypatch, capsys):
    import ir2swarm.train.trainer as trainer_module

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(trainer_module, "save_buffers", full_disk)
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run"), "validation": {"episodes": 0}})
    trainer = Trainer(cfg, progress=False)
    trainer.run()
    assert "not saved" in capsys.readouterr().err
    resumed = Trainer(cfg, resume=True, progress=False)  # the checkpoint was written all the same
    assert resumed.episode == trainer.episode and len(resumed.replay) == 0
