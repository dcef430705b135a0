"""The IR2 network, its batching and model files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ir2swarm.policy import GraphInput, ModelError, PolicyNet, TwinCritic, collate, load_model, net_config, save_model
from ir2swarm.policy.batch import INPUT_FEATURES
from ir2swarm.policy.network import attention_bias, masked_distribution


def random_graph(rng: np.random.Generator, n: int, k: int = 30, degree: int = 4) -> GraphInput:
    """A connected random graph as the observation builder would hand it over."""
    adj = np.eye(n, dtype=bool)
    for i in range(1, n):  # a spanning chain, plus random chords
        adj[i, i - 1] = adj[i - 1, i] = True
    for _ in range(n * degree // 2):
        a, b = rng.integers(0, n, size=2)
        adj[a, b] = adj[b, a] = True
    feats = rng.normal(size=(n, len(INPUT_FEATURES))).astype(np.float32)
    current = int(rng.integers(n))
    nbrs = np.concatenate([[current], np.flatnonzero(adj[current] & (np.arange(n) != current))])[:k]
    slots = np.full(k, -1, dtype=np.int64)
    slots[: len(nbrs)] = nbrs
    rows, cols = np.nonzero(adj)
    order = np.lexsort((cols != rows, rows))
    indptr = np.searchsorted(rows[order], np.arange(n + 1)).astype(np.int32)
    return GraphInput(feats, indptr, cols[order].astype(np.int32), current, slots, slots >= 0)


@pytest.fixture
def net():
    torch.manual_seed(0)
    return PolicyNet(net_config("tiny")).eval()


def test_encoder_attends_only_along_graph_edges():
    torch.manual_seed(0)
    cfg = net_config({"n_features": 8, "dim": 16, "encoder_layers": 1, "heads": 2, "ff_dim": 32, "decoder_layers": 1})
    trunk = PolicyNet(cfg).trunk.eval()
    g = random_graph(np.random.default_rng(1), 12, degree=1)
    b = collate([g])
    adj = b["adj"][0].numpy()
    i = int(np.flatnonzero(adj.sum(1) < 12)[0])
    j = int(np.flatnonzero(~adj[i])[0])  # a node i cannot see
    with torch.no_grad():
        h = trunk.embed(b["features"][..., :8])
        out = trunk.encoder[0](h, attention_bias(b["adj"]))
        b2 = {k: v.clone() for k, v in b.items()}
        b2["features"][0, j] += 5.0
        out2 = trunk.encoder[0](trunk.embed(b2["features"][..., :8]), attention_bias(b2["adj"]))
    assert torch.allclose(out[0, i], out2[0, i], atol=1e-6)  # unchanged: j is not i's neighbour
    assert not torch.allclose(out[0, j], out2[0, j])


def test_padding_does_not_change_a_graph_s_output(net):
    rng = np.random.default_rng(2)
    small, big = random_graph(rng, 9), random_graph(rng, 40)
    with torch.no_grad():
        alone = net(collate([small]))
        batched = net(collate([big, small]))
    assert torch.allclose(alone[0], batched[1], atol=1e-5)


def test_logits_are_clipped_and_masked(net):
    g = random_graph(np.random.default_rng(3), 20)
    with torch.no_grad():
        logits = net(collate([g]))[0]
    empty = ~torch.from_numpy(g.slot_mask)
    assert torch.isinf(logits[empty]).all() and (logits[empty] < 0).all()
    assert (logits[~empty].abs() <= net.cfg.logit_clip + 1e-6).all()
    p, logp = masked_distribution(logits[None])
    assert torch.isclose(p.sum(), torch.tensor(1.0)) and (p[0, empty] == 0).all() and torch.isfinite(logp).all()


def test_twin_critics_score_every_slot_independently(net):
    torch.manual_seed(0)
    critic = TwinCritic(net.cfg)
    b = collate([random_graph(np.random.default_rng(4), 15)])
    q1, q2 = critic(b)
    assert q1.shape == q2.shape == (1, 30)
    assert not torch.allclose(q1, q2)  # two networks, not one twice


def test_model_file_round_trip_and_bad_files(tmp_path, net):
    path = save_model(tmp_path / "m.pt", net, {"stage": 1})
    loaded, meta = load_model(path)
    assert meta["stage"] == 1
    b = collate([random_graph(np.random.default_rng(5), 10)])
    with torch.no_grad():
        assert torch.equal(loaded(b), net(b))
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(ModelError, match="junk.pt"):
        load_model(tmp_path / "junk.pt")
    with pytest.raises(ModelError, match="no model file"):
        load_model(tmp_path / "missing.pt")
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(ModelError, match="not an ir2swarm model"):
        load_model(tmp_path / "other.pt")


def test_averaged_model_holds_the_mean_weights_and_refuses_other_networks(tmp_path, net):
    from ir2swarm.cli import main
    from ir2swarm.policy import average_models

    torch.manual_seed(1)
    other = PolicyNet(net_config("tiny")).eval()
    a = save_model(tmp_path / "a.pt", net, {"stage": 2, "episodes": 10})
    b = save_model(tmp_path / "b.pt", other, {"stage": 2, "episodes": 40})
    assert main(["train", "--average", str(a), str(b), "--export", str(tmp_path / "avg.pt")]) == 0
    avg, meta = load_model(tmp_path / "avg.pt")
    for k, v in avg.state_dict().items():
        assert torch.allclose(v, (net.state_dict()[k] + other.state_dict()[k]) / 2, atol=1e-6), k
    assert [m["episodes"] for m in meta["averaged_from"]] == [10, 40]
    assert "--average" in meta["command"]
    same, _ = average_models([a, a])  # a model averaged with itself decides as it does
    g = collate([random_graph(np.random.default_rng(2), 12)])
    with torch.no_grad():
        assert torch.allclose(same(g), net(g), atol=1e-5)
    c = save_model(tmp_path / "c.pt", PolicyNet(net_config("small")), {})
    with pytest.raises(ModelError, match="differs"):
        average_models([a, c])
    d = save_model(tmp_path / "d.pt", other, {"map_surplus": False})
    with pytest.raises(ModelError, match="map_surplus"):
        average_models([a, d])
    assert main(["train", "--average", str(a), str(c), "--export", str(tmp_path / "x.pt")]) == 2
    assert not (tmp_path / "x.pt").exists()


def test_ensemble_averages_the_members_distributions_and_loads_from_its_file(tmp_path, net):
    from ir2swarm.cli import main
    from ir2swarm.policy import EnsemblePolicy, ensemble_models

    torch.manual_seed(3)
    wide = PolicyNet(net_config({**net_config("tiny").to_dict(), "n_features": 12})).eval()  # reads one input more
    a = save_model(tmp_path / "a.pt", net, {"episodes": 10})
    b = save_model(tmp_path / "b.pt", wide, {"episodes": 40})
    assert main(["train", "--ensemble", str(a), str(b), "--export", str(tmp_path / "ens.pt")]) == 0
    ens, meta = load_model(tmp_path / "ens.pt")
    assert isinstance(ens, EnsemblePolicy) and ens.cfg.n_features == 12  # the widest member says what to build
    assert [m["episodes"] for m in meta["ensemble_of"]] == [10, 40] and "--ensemble" in meta["command"]
    g = collate([random_graph(np.random.default_rng(4), 15), random_graph(np.random.default_rng(5), 9)])
    with torch.no_grad():
        got = ens(g)
        want = (torch.softmax(net(g), -1) + torch.softmax(wide(g), -1)) / 2
    real = g["slot_mask"]
    assert torch.allclose(got.exp()[real], want[real], atol=1e-6)
    assert torch.isinf(got[~real]).all() and (got[~real] < 0).all()  # empty slots stay closed
    assert torch.allclose(got.exp().sum(-1), torch.ones(2), atol=1e-5)
    # one member's file alone still decides as that member
    solo, _ = load_model(a)
    with torch.no_grad():
        assert torch.equal(solo(g), net(g))
    with pytest.raises(ModelError, match="at least two"):
        ensemble_models([a])
    with pytest.raises(ModelError, match="ensemble already"):
        ensemble_models([a, tmp_path / "ens.pt"])
    with pytest.raises(ModelError, match="cannot be weight-averaged"):
        from ir2swarm.policy import average_models
        average_models([tmp_path / "ens.pt", a])
    d = save_model(tmp_path / "d.pt", wide, {"map_surplus": False})
    with pytest.raises(ModelError, match="map_surplus"):
        ensemble_models([a, d])
    assert main(["train", "--ensemble", str(a), str(d), "--export", str(tmp_path / "x.pt")]) == 2
    assert not (tmp_path / "x.pt").exists()
    torch.save({"format": 1, "ensemble": [{"net": net.cfg.to_dict(), "policy": {}}, {"junk": 1}], "meta": {}},
               tmp_path / "bad.pt")
    with pytest.raises(ModelError, match="member 0"):
        load_model(tmp_path / "bad.pt")


def test_training_refuses_to_start_from_an_ensemble(tmp_path, net):
    from ir2swarm.config import ConfigError
    from ir2swarm.policy import ensemble_models
    from ir2swarm.train.trainer import Trainer

    a = save_model(tmp_path / "a.pt", net, {})
    ens_file = save_model(tmp_path / "ens.pt", ensemble_models([a, a])[0], {})
    trainer = Trainer.__new__(Trainer)  # init_weights reads only the file
    with pytest.raises(ConfigError, match="ensemble"):
        trainer.init_weights(str(ens_file))


def test_path_features_follow_the_graph_not_the_straight_line():
    from ir2swarm.observation import FEATURES, Observation
    from ir2swarm.policy.batch import PATH_CLIP, PATH_SCALE, from_observation

    # a U: 0 - 1 - 2 - 3 with 3 right below 0 (close in a straight line, far along the graph)
    xy = np.array([[0, 0], [100, 0], [100, 50], [0, 50], [500, 500]])
    adj = np.eye(5, dtype=bool)
    for a, b in ((0, 1), (1, 2), (2, 3)):
        adj[a, b] = adj[b, a] = True  # node 4 is cut off
    feats = np.zeros((5, len(FEATURES)), np.float32)
    feats[3, 2] = 0.5  # only node 3 sees frontier
    slots = np.array([0, 1, -1])
    obs = Observation(xy[:, 1] * 1000 + xy[:, 0], xy, feats, adj, 0, slots, slots >= 0)
    g = from_observation(obs)
    from_robot, to_frontier = g.features[:, 6] * PATH_SCALE, g.features[:, 7] * PATH_SCALE
    assert from_robot[:4] == pytest.approx([0, 100, 150, 250])
    assert to_frontier[:4] == pytest.approx([250, 150, 100, 0])
    assert g.features[4, 6] == g.features[4, 7] == PATH_CLIP  # unreachable
    assert g.features[0, 0] == 0 and g.features[1, 0] == 0.0 + feats[1, 0] - feats[0, 0]


def test_far_frontier_still_has_a_direction():
    """A robot whose only utility is beyond PATH_CLIP must still see which neighbour leads to it
    (clipped, every node read PATH_CLIP and a corridor robot paced for 90 steps)."""
    from ir2swarm.observation import FEATURES, Observation
    from ir2swarm.policy.batch import FAR_FRONTIER, PATH_CLIP, PATH_SCALE, from_observation

    n = 16  # a chain 0 - 1 - ... - 15, 100 cells apart; utility only at the far end
    xy = np.stack([np.arange(n) * 100, np.zeros(n)], axis=1).astype(int)
    adj = np.eye(n, dtype=bool)
    for a in range(n - 1):
        adj[a, a + 1] = adj[a + 1, a] = True
    feats = np.zeros((n, len(FEATURES)), np.float32)
    feats[n - 1, 2] = 0.5
    for current, ahead, behind in ((1, 2, 0), (12, 13, 11)):
        slots = np.array([current, ahead, behind])
        obs = Observation(np.arange(n), xy, feats, adj, current, slots, slots >= 0)
        to_frontier = from_observation(obs).features[:, 7]
        true = (n - 1 - np.arange(n)) * 100 / PATH_SCALE
        if true[current] > FAR_FRONTIER:  # far: shifted so the robot reads FAR_FRONTIER, spacing kept
            assert to_frontier[current] == pytest.approx(FAR_FRONTIER)
            assert to_frontier[ahead] < to_frontier[current] < to_frontier[behind] < PATH_CLIP
            assert to_frontier[behind] - to_frontier[ahead] == pytest.approx(2.0)
        else:  # near: the true distances, unchanged
            assert to_frontier[[current, ahead, behind]] == pytest.approx(true[[current, ahead, behind]])
        assert to_frontier[n - 1] == 0


def test_goal_features_follow_the_paper_and_path_features_and_old_models_ignore_them():
    from ir2swarm.observation import FEATURES, Observation
    from ir2swarm.policy.batch import INPUT_FEATURES, from_observation

    assert INPUT_FEATURES[:8] == FEATURES[:6] + ("path_from_robot", "path_to_frontier")
    xy = np.array([[0, 0], [10, 0], [20, 0]])
    adj = np.eye(3, dtype=bool) | np.eye(3, k=1, dtype=bool) | np.eye(3, k=-1, dtype=bool)
    feats = np.zeros((3, len(FEATURES)), np.float32)
    feats[2, FEATURES.index("goal_lower")] = 1.0
    feats[1, FEATURES.index("own_goal")] = 1.0
    slots = np.array([0, 1, -1])
    g = from_observation(Observation(xy[:, 0], xy, feats, adj, 0, slots, slots >= 0))
    assert g.features[:, INPUT_FEATURES.index("goal_lower")].tolist() == [0, 0, 1]
    assert g.features[:, INPUT_FEATURES.index("own_goal")].tolist() == [0, 1, 0]
    # a model of the 8 earlier inputs reads the same logits whatever the goal features say
    torch.manual_seed(0)
    old = PolicyNet(net_config({**net_config("tiny").to_dict(), "n_features": 8})).eval()
    other = from_observation(Observation(xy[:, 0], xy, np.where(feats > 0, 0, feats), adj, 0, slots, slots >= 0))
    with torch.no_grad():
        assert torch.equal(old(collate([g])), old(collate([other])))
