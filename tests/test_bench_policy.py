"""`ir2swarm bench policy` pieces: padding, model choice, the timed env and its rebuilt reference (no timing asserted)."""

import json

import numpy as np
import torch

from ir2swarm.bench import policy as bench
from ir2swarm.config import Config
from ir2swarm.maps import generate
from ir2swarm.policy import PolicyNet, collate, net_config, save_model
from ir2swarm.train.env import SwarmEnv


def simple_episode(env, steps, seed=0):
    gt = generate("simple", 3)
    rng = np.random.default_rng(seed)
    preps = env.reset(gt, 3, seed)
    trace = []
    for _ in range(steps):
        yield preps
        slots = [bench._explore_slot(p, rng) for p in preps]
        trace.append(slots)
        env.step(slots)
        preps = env.observe()


def test_padding_to_400_nodes_leaves_the_logits_unchanged():
    torch.manual_seed(0)
    net = PolicyNet(net_config("tiny")).eval()
    env = SwarmEnv(Config())
    preps = env.reset(generate("simple", 3), 2, 0)
    batch = collate([p.inputs for p in preps])
    padded = bench._pad(batch, bench.REFERENCE_PADDING)
    assert padded["features"].shape[1] == bench.REFERENCE_PADDING > batch["features"].shape[1]
    with torch.no_grad():
        a, b = net(batch), net(padded)
    finite = torch.isfinite(a)
    assert torch.equal(finite, torch.isfinite(b))
    torch.testing.assert_close(a[finite], b[finite], atol=1e-5, rtol=1e-5)


def test_network_uses_the_model_file_only_for_its_own_preset(tmp_path, monkeypatch):
    torch.manual_seed(1)
    shipped = PolicyNet(net_config("tiny"))
    path = save_model(tmp_path / "ir2.pt", shipped)
    monkeypatch.setenv("IR2SWARM_MODEL", str(path))
    net, source = bench._network("tiny", seed=0)
    assert source == str(path)
    assert all(torch.equal(x, y) for x, y in zip(net.state_dict().values(), shipped.state_dict().values()))
    other, source = bench._network("small", seed=0)
    assert source.startswith("random") and other.cfg == net_config("small")
    monkeypatch.setenv("IR2SWARM_MODEL", str(tmp_path / "missing.pt"))
    assert bench._network("tiny", seed=0)[1].startswith("random")


def test_a_shipped_ensemble_is_timed_as_its_own_row_not_as_a_preset(tmp_path, monkeypatch):
    from ir2swarm.policy import EnsemblePolicy, ensemble_models

    torch.manual_seed(2)
    a = save_model(tmp_path / "a.pt", PolicyNet(net_config("tiny")))
    b = save_model(tmp_path / "b.pt", PolicyNet(net_config("tiny")))
    path = save_model(tmp_path / "ir2.pt", *ensemble_models([a, b]))
    monkeypatch.setenv("IR2SWARM_MODEL", str(path))
    assert bench._network("tiny", seed=0)[1].startswith("random")  # members share the preset's config
    net, source = bench._shipped_ensemble()
    assert isinstance(net, EnsemblePolicy) and "2 members" in source
    monkeypatch.setenv("IR2SWARM_MODEL", str(a))
    assert bench._shipped_ensemble() is None


def test_timed_env_behaves_as_swarm_env_and_its_twin_rebuilds_the_same_observation():
    timed, plain = bench._TimedEnv(Config()), SwarmEnv(Config())
    rebuilt = 0
    for preps_t, preps_p in zip(simple_episode(timed, 6), simple_episode(plain, 6)):
        for a, b in zip(preps_t, preps_p):
            np.testing.assert_array_equal(a.inputs.features, b.inputs.features)
            np.testing.assert_array_equal(a.inputs.slots, b.inputs.slots)
        clock, twin, view, prep = timed.students[0].clock, timed.twin, timed.views[0], preps_t[0]
        assert clock.wall > 0 and clock.cpu >= 0
        # the reference decision, as the bench makes it: same merges, graph rebuilt from scratch
        for sender, payload in clock.payloads:
            twin.receive(sender, payload)
        twin.graph.rebuild(view.belief.grid, view.belief.frontier)
        twin._belief_version = view.belief.version
        ref = twin.prepare(view)
        np.testing.assert_array_equal(ref.obs.node_ids, prep.obs.node_ids)
        np.testing.assert_allclose(ref.inputs.features, prep.inputs.features, atol=1e-6)
        rebuilt += 1
    assert rebuilt == 6


def test_explore_slot_picks_a_real_slot_and_moves_the_team():
    env = SwarmEnv(Config())
    start = None
    for preps in simple_episode(env, 5):
        start = env.sim.positions().copy() if start is None else start
        rng = np.random.default_rng(0)
        for p in preps:
            assert p.obs.neighbor_mask[bench._explore_slot(p, rng)]
    assert (env.sim.positions() != start).any()


def test_bench_runs_end_to_end_on_a_short_episode(tmp_path):
    out = tmp_path / "policy.json"
    results = bench.run_policy_bench(str(out), steps=3, robots=2, presets=("tiny",), sac_updates=1,
                                     rollout_steps=2, echo=lambda *a: None)
    data = json.loads(out.read_text())
    assert data.keys() == results.keys()
    sc = data["scenario"]
    assert sc["decisions_timed"] == 3 and sc["nodes"]["max"] >= sc["nodes"]["median"] > 0
    assert sc["reference_same_nodes"] == 1.0 and sc["references_timed"] == 1
    for key in ("tiny_forward_ms", "tiny_decision_ms"):
        assert isinstance(data[key]["meets_target"], bool) and data[key]["reference"] > 0
    assert data["tiny_forward_ms"]["weights"].startswith("random") or data["tiny_forward_ms"]["weights"].endswith(".pt")
    assert data["tiny_sac_updates_per_s"]["value"] > 0 and data["tiny_sac_updates_per_s"]["batch"] == 128
