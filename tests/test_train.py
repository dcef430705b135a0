"""Training: reward pieces, teacher labels, and a smoke run that checkpoints and resumes exactly."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from ir2swarm.config import ConfigError, load_config
from ir2swarm.maps import GroundTruth
from ir2swarm.policy import PolicyNet, collate, load_model, masked_distribution, net_config
from ir2swarm.train.config import load_train_config
from ir2swarm.train.env import SwarmEnv
from ir2swarm.train.reward import RewardConfig, frontier_removed, pooled_frontier, step_rewards
from ir2swarm.train.trainer import Trainer, episode_spec, evaluation_seeds

SMOKE = str(Path(__file__).resolve().parents[1] / "configs" / "train-smoke.yaml")


def test_pooled_frontier_merges_beliefs_and_pools():
    a = np.zeros((8, 8), np.uint8)
    b = np.zeros((8, 8), np.uint8)
    a[0:4, 0:4] = 1  # robot A knows the top-left block free
    b[0:4, 0:8] = 1  # robot B knows the whole top half free
    f = pooled_frontier([a, b], pool=4)
    # merged: top half free, bottom half unknown -> frontier only in the top row of blocks
    assert f.tolist() == [[True, True], [False, False]]
    assert pooled_frontier([a], pool=4).tolist() == [[True, False], [False, False]]


def test_frontier_removed_counts_only_points_in_a_robot_s_range():
    before = np.array([[True, True, False, False]])
    after = np.array([[False, True, False, False]])
    pos = np.array([[1.5, 1.5], [100.0, 100.0]])  # robot 0 sits on block 0, robot 1 far away
    assert frontier_removed(before, after, pos, pool=4, sensor_range=10).tolist() == [1.0, 0.0]


def test_step_rewards_follow_the_coefficients():
    cfg = RewardConfig()
    r = step_rewards(cfg, removed=np.array([25.0]), utility_feature=np.array([0.5]), surplus=np.array([0.2]),
                     travelled=np.array([512.0]), done=True, utility_scale=1 / 50)
    # 25/25 + (0.5*50)/50 + 0.2 - 512/512 + 40
    assert r.tolist() == pytest.approx([1.0 + 0.5 + 0.2 - 1.0 + 40.0])


def small_map() -> GroundTruth:
    free = np.zeros((60, 80), bool)
    free[5:55, 5:75] = True
    free[5:40, 38:42] = False  # a wall with a gap at the bottom
    return GroundTruth(free, (8, 8, 14, 14), name="box")


def test_teacher_labels_point_along_the_teacher_s_move():
    cfg = load_config(None, {"sim": {"max_steps": 30, "sensor_range": 20}})
    policy = PolicyNet(net_config("tiny"))
    env = SwarmEnv(cfg, teacher="nearest", policy=policy)
    preps = env.reset(small_map(), 2, seed=3)
    steps = 0
    while True:
        for i, prep in enumerate(preps):
            d = env.teacher_decisions[i]
            if d.target is None or prep is None:
                continue
            node = prep.obs.neighbor_indices[env.labels[i]]
            assert node >= 0
            pos = env.views[i].position
            # the labelled node lies in the direction the teacher drives (not behind the robot)
            to_target = np.asarray(d.target, float) - pos
            to_node = prep.graph.xy[node] - pos
            if np.hypot(*to_target) > 0 and np.hypot(*to_node) > 0:
                assert np.dot(to_target, to_node) > 0
        res = env.step([0] * env.n_robots, use_teacher=[True] * env.n_robots)
        steps += 1
        if res.done or res.truncated:
            break
        preps = env.observe()
    assert steps > 3


def test_a_labelled_student_moves_with_the_hop_limit_it_has_in_evaluation():
    """In a DAgger env the student reads the teacher's graph; its moves must still be cut at
    max_hop_spacings as in evaluation (they were once whole edges: its own graph stayed empty)."""
    cfg = load_config(None, {"sim": {"max_steps": 25, "sensor_range": 20}, "planner": {"max_hop_spacings": 1.0}})
    torch.manual_seed(0)
    env = SwarmEnv(cfg, teacher="nearest", policy=PolicyNet(net_config("tiny")))
    preps = env.reset(small_map(), 2, seed=3)
    limit = 1.25 * env.students[0].max_hop + 1e-6  # HOP_SLACK: a leg this short is driven whole
    hops = []
    while True:
        slots = [int(p.obs.neighbor_mask.nonzero()[0][-1]) if p is not None else 0 for p in preps]  # the last open slot
        before = np.array(env.sim.distances())
        res = env.step(slots)
        hops.extend(np.array(env.sim.distances()) - before)
        if res.done or res.truncated:
            break
        preps = env.observe()
    assert max(hops) <= limit and max(hops) > 0.5 * limit


def test_shared_heading_is_that_of_the_move_made_and_returns_as_own_goal():
    """Students read teammates' headings and their own previous one; in training these must be the
    headings of the moves actually made (teacher or student), as ir2 robots share them at eval."""
    from ir2swarm.observation import FEATURES
    from ir2swarm.planners.ir2 import heading

    cfg = load_config(None, {"sim": {"max_steps": 12, "sensor_range": 20}})
    env = SwarmEnv(cfg, teacher="nearest", policy=PolicyNet(net_config("tiny")))
    preps = env.reset(small_map(), 2, seed=3)
    own = FEATURES.index("own_goal")
    seen_heading = 0
    for step in range(10):
        slots = [int(p.obs.neighbor_mask.sum()) - 1 if p is not None else 0 for p in preps]  # the student's own picks
        use_teacher = [step % 2 == 0, step % 2 == 1]  # each robot alternates teacher / student moves
        taken = [env.labels[i] if use_teacher[i] else slots[i] for i in range(2)]
        expected = [heading(p.graph, p.obs, int(p.obs.neighbor_indices[a])) if p is not None else None
                    for p, a in zip(preps, taken)]
        res = env.step(slots, use_teacher)
        for r, h in zip(env.sim.robots, expected):
            assert r.intent.get("heading") == (list(h) if h is not None else None)
            assert "goal" in r.intent  # the teacher's own intent travels on beside it
        if res.done or res.truncated:
            break
        preps = env.observe()
        for p, h in zip(preps, expected):
            if p is not None and h is not None:
                marked = p.obs.node_xy[p.obs.features[:, own] == 1]
                assert len(marked) == 1
                assert np.hypot(*(marked[0] - np.asarray(h))) <= np.hypot(*(p.obs.node_xy - np.asarray(h)).T).min() + 1e-9
                seen_heading += 1
    assert seen_heading > 3


def test_training_seeds_avoid_evaluation_seeds():
    cfg = load_train_config(SMOKE)
    seeds = {episode_spec(cfg, i, None)["seed"] for i in range(200)}
    assert len(seeds) == 200 and not seeds & evaluation_seeds()


def test_bad_training_config_names_the_key(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("bc: {teachr: nearest}\n")
    with pytest.raises(ConfigError, match="bc.teachr"):
        load_train_config(p)
    p.write_text("env: {sim: {max_step: 3}}\n")
    with pytest.raises(ConfigError, match="sim.max_step"):
        load_train_config(p)


def test_env_by_kind_sets_that_kind_s_episodes_only(tmp_path, monkeypatch):
    from ir2swarm.config import planner_params
    from ir2swarm.train import rollout

    p = tmp_path / "t.yaml"
    p.write_text("env: {planner: {max_hop_spacings: 2.0}, sim: {sensor_range: 60}}\n"
                 "env_by_kind: {corridor: {planner: {split_radius: 70.0}}}\n")
    cfg = load_train_config(p)
    corridor, hybrid = cfg.env_config(100, "corridor"), cfg.env_config(100, "hybrid")
    assert planner_params(corridor, "ir2") == {"max_hop_spacings": 2.0, "split_radius": 70.0}
    assert planner_params(hybrid, "ir2") == {"max_hop_spacings": 2.0}
    assert corridor.sim.sensor_range == 60 and corridor.sim.max_steps == 100
    assert cfg.env == {"planner": {"max_hop_spacings": 2.0}, "sim": {"sensor_range": 60}}  # not changed

    class Seen(Exception):
        pass

    def capture(env_cfg, *a, **k):
        raise Seen(planner_params(env_cfg, "ir2"))

    monkeypatch.setattr(rollout, "SwarmEnv", capture)
    worker = rollout.Rollouts(dataclasses.asdict(cfg))
    with pytest.raises(Seen) as seen:
        worker.run({"mode": "greedy", "kind": "corridor", "map_seed": 1, "seed": 1, "n_robots": 2, "max_steps": 10})
    assert seen.value.args[0]["split_radius"] == 70.0

    for text, match in [("env_by_kind: {maze: {}}\n", "env_by_kind.maze: unknown map kind"),
                        ("env_by_kind: {corridor: {planner: {split_radus: 1}}}\n", "env_by_kind.corridor: .*split_radus"),
                        ("env_by_kind: {corridor: 3}\n", "env_by_kind.corridor: expected a mapping"),
                        ("env: {planners: {pursuitt: {}}}\n", "planners.pursuitt: unknown planner")]:
        p.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_train_config(p)


def _params(module: torch.nn.Module) -> dict:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def test_smoke_training_learns_checkpoints_and_resumes_identically(tmp_path):
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run"), "validation": {"snapshots": True}})
    trainer = Trainer(cfg, progress=False)
    before = _params(trainer.policy)
    trainer.run()
    after = _params(trainer.policy)
    assert any(not torch.equal(before[k], after[k]) for k in before)  # it learnt something
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    losses = [float(r[k]) for r in rows for k in ("bc_loss", "q_loss", "pi_loss") if r.get(k)]
    assert losses and all(np.isfinite(losses))
    assert {r["phase"] for r in rows} >= {"bc", "sac", "val"}
    assert (tmp_path / "run" / "curve.png").stat().st_size > 0
    # the validation at the start kept the initial weights as a snapshot
    snap, meta = load_model(tmp_path / "run" / "model-ep0.pt")
    assert meta["episodes"] == 0
    assert all(torch.equal(before[k], v) for k, v in snap.state_dict().items())

    resumed = Trainer(cfg, resume=True, progress=False)
    for k, v in _params(trainer.policy).items():
        assert torch.equal(v, resumed.policy.state_dict()[k])
    for k, v in trainer.sac.critic.state_dict().items():
        assert torch.equal(v, resumed.sac.critic.state_dict()[k])
    assert resumed.episode == trainer.episode and resumed.updates == trainer.updates
    assert resumed.rng.bit_generator.state == trainer.rng.bit_generator.state
    assert resumed.sac.log_alpha.item() == trainer.sac.log_alpha.item()
    assert resumed.bc.opt.state_dict()["state"].keys() == trainer.bc.opt.state_dict()["state"].keys()

    # a longer budget continues the same log from where it stopped
    longer = dataclasses.replace(cfg, sac=dataclasses.replace(cfg.sac, episodes=cfg.sac.episodes + 1))
    more = Trainer(longer, resume=True, progress=False)
    more.run()
    rows2 = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    episodes = [int(r["episode"]) for r in rows2 if r["phase"] != "val"]
    assert episodes == list(range(1, trainer.episode + 2))


def test_init_from_a_model_with_fewer_inputs_widens_it_and_scores_as_it_did(tmp_path, monkeypatch):
    # how the 12-input stage 2v starts from the 11-input soup: the new column reads zero weight
    from ir2swarm.policy import network, save_model
    from ir2swarm.policy.batch import collate, from_observation

    torch.manual_seed(3)
    narrow = PolicyNet(net_config("tiny"))  # 11 inputs
    source = save_model(tmp_path / "narrow.pt", narrow)
    monkeypatch.setitem(network.PRESETS, "tiny-12", dataclasses.replace(net_config("tiny"), n_features=12))
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run"), "network": "tiny-12", "init_from": str(source)})
    wide = Trainer(cfg, progress=False).policy
    assert wide.trunk.embed.weight.shape == (16, 12) and not wide.trunk.embed.weight[:, 11].any()
    from ir2swarm.observation import FEATURES, Observation

    rng = np.random.default_rng(0)
    n = 12
    xy = rng.integers(0, 100, (n, 2))
    adj = np.eye(n, dtype=bool) | np.eye(n, k=1, dtype=bool) | np.eye(n, k=-1, dtype=bool)
    feats = rng.random((n, len(FEATURES))).astype(np.float32)  # claim_lower included
    slots = np.array([0, 1, -1, -1])
    batch = collate([from_observation(Observation(xy[:, 0], xy, feats, adj, 0, slots, slots >= 0))])
    assert batch["features"].shape[-1] >= 12 and batch["features"][..., 11].any()
    wide.eval(), narrow.eval()
    with torch.no_grad():
        assert torch.equal(wide(batch), narrow(batch))
    # a model with other shapes is refused, not silently mixed
    monkeypatch.setitem(network.PRESETS, "tiny-wider", dataclasses.replace(net_config("tiny"), dim=32))
    with pytest.raises(RuntimeError, match="size mismatch"):
        Trainer(load_train_config(SMOKE, {"out": str(tmp_path / "run2"), "network": "tiny-wider",
                                          "init_from": str(source)}), progress=False)


def test_init_critics_from_takes_another_run_s_critics_and_refuses_a_model_file(tmp_path):
    torch.manual_seed(4)
    donor = Trainer(load_train_config(SMOKE, {"out": str(tmp_path / "donor")}), progress=False)
    with torch.no_grad():
        for p in [*donor.sac.critic.parameters(), *donor.policy.parameters()]:
            p.add_(1.0)  # weights unlike any a fresh run draws (the trainer seeds torch)
    donor.save()
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run"),
                                    "init_critics_from": str(tmp_path / "donor" / "checkpoint.pt")})
    run = Trainer(cfg, progress=False)
    for name, v in donor.sac.critic.state_dict().items():
        assert torch.equal(run.sac.critic.state_dict()[name], v)
        assert torch.equal(run.sac.target.state_dict()[name], donor.sac.target.state_dict()[name])
    # the policy is not taken from the donor
    assert not any(torch.equal(v, donor.policy.state_dict()[k]) for k, v in run.policy.state_dict().items())
    with pytest.raises(ConfigError, match="no SAC critics"):
        Trainer(load_train_config(SMOKE, {"out": str(tmp_path / "run2"),
                                          "init_critics_from": str(tmp_path / "donor" / "model.pt")}), progress=False)


def test_a_fresh_run_refuses_to_overwrite_a_checkpoint(tmp_path):
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run")})
    Trainer(cfg, progress=False).save()
    with pytest.raises(ConfigError, match="--resume"):
        Trainer(cfg, progress=False)


def test_greedy_ir2_planner_is_deterministic(tmp_path):
    from ir2swarm.eval.episode import run_episode
    from ir2swarm.policy import save_model

    torch.manual_seed(0)
    model = save_model(tmp_path / "m.pt", PolicyNet(net_config("tiny")))
    cfg = load_config(None, {"sim": {"n_robots": 2, "max_steps": 12, "sensor_range": 20},
                             "planner": {"checkpoint": str(model)}})
    a = run_episode(small_map(), "ir2", cfg, seed=5)
    b = run_episode(small_map(), "ir2", cfg, seed=5)
    for key in ("distance", "explored", "steps"):
        assert a[key] == b[key]
    assert max(a["distance"]) > 0  # it moved


def test_sampled_ir2_planner_follows_its_temperature(tmp_path):
    from ir2swarm.eval.episode import run_episode
    from ir2swarm.policy import save_model

    torch.manual_seed(0)
    model = save_model(tmp_path / "m.pt", PolicyNet(net_config("tiny")))

    def run(**knobs):
        cfg = load_config(None, {"sim": {"n_robots": 2, "max_steps": 12, "sensor_range": 20},
                                 "planner": {"checkpoint": str(model), **knobs}})
        return run_episode(small_map(), "ir2", cfg, seed=5)["distance"]

    greedy = run()
    assert run(sample=True, temperature=1e-4) == greedy  # a cold softmax is the argmax
    assert run(sample=True, temperature=1.0) != greedy
    with pytest.raises(ConfigError, match="temperature"):
        run(sample=True, temperature=0.0)


def test_ctrl_c_checkpoints_and_stops(tmp_path):
    """SIGINT mid-run: the trainer finishes the update in progress, checkpoints and exits."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cfg = tmp_path / "long.yaml"
    cfg.write_text(Path(SMOKE).read_text().replace("episodes: 2, updates_per_episode: 2, batch: 8",
                                                   "episodes: 400, updates_per_episode: 2, batch: 8"))
    proc = subprocess.Popen([sys.executable, "-m", "ir2swarm.cli", "train", "--config", str(cfg), "--out", str(out),
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # wait for the first training episode in the log
            log = out / "log.csv"
            if log.exists() and sum(1 for line in log.read_text().splitlines() if ",bc," in line) >= 1:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("no training episode within 120 s")
        os.kill(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, proc.stderr
    state = torch.load(out / "checkpoint.pt", weights_only=False)
    assert 1 <= state["episode"] < 400


class StayPolicy(torch.nn.Module):
    """Always prefers slot 0 (stay on the current node): the stall a greedy policy can fall into."""

    def forward(self, batch):
        mask = batch["slot_mask"]
        logits = torch.zeros(mask.shape)
        logits[:, 0] = 10.0
        return logits.masked_fill(~mask, float("-inf"))


@pytest.mark.parametrize("stay_with_utility", [True, False])
def test_stay_is_masked_only_while_utility_is_left_and_only_when_asked(stay_with_utility):
    from ir2swarm.planners.ir2 import stay_is_idle

    cfg = load_config(None, {"sim": {"max_steps": 40, "sensor_range": 20},
                             "planners": {"ir2": {"stay_with_utility": stay_with_utility}}})
    env = SwarmEnv(cfg, policy=StayPolicy())
    preps = env.reset(small_map(), 2, seed=3)
    idle_seen = 0
    while True:
        slots = [s.choose(p) if p is not None else 0 for s, p in zip(env.students, preps)]
        for p, slot in zip(preps, slots):
            if p is not None:
                idle = stay_is_idle(p.obs)
                idle_seen += idle
                assert (slot == 0) == (stay_with_utility or not idle)
        res = env.step(slots)
        if res.done or res.truncated:
            break
        preps = env.observe()
    moved = max(env.sim.distances())
    assert idle_seen > 0
    assert (moved == 0) == stay_with_utility  # masked, the robots go on exploring


def test_select_clones_the_best_candidate_episode_reproducibly(tmp_path):
    from ir2swarm.train.rollout import Rollouts, episode_score

    p = tmp_path / "t.yaml"
    p.write_text("network: tiny\nbc: {teacher: nearest, select: [teacher, greedy, 'sample:1.0', 'sample:1.0']}\n")
    cfg = load_train_config(p)
    worker = Rollouts(dataclasses.asdict(cfg))
    spec = {"mode": "select", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 12}
    out = worker.run(spec)
    m = out["metrics"]
    scores = [episode_score({"success": s, "distance_max": d, "explored": [e]}) for s, d, e in
              zip(m["candidates_success"], m["candidates_distance"], m["candidates_explored_min"])]
    assert m["winner_index"] == max(range(4), key=lambda k: scores[k])
    assert m["distance_max"] == m["candidates_distance"][m["winner_index"]]
    assert m["map"] == "simple-3" and m["n_robots"] == 2 and np.isfinite(m["return"])
    # the winner's decisions come back as (observation, slot taken), every slot one the robot had
    assert out["samples"] and all(bool(x.slot_mask[a]) for x, a in out["samples"])
    # the two sampled candidates draw different actions (their own seeds), and a rerun repeats all
    a, b = worker.play(spec, "sample:1.0", 2)[0], worker.play(spec, "sample:1.0", 3)[0]
    assert [s for _, s in a] != [s for _, s in b]
    again = worker.run(spec)
    assert [s for _, s in again["samples"]] == [s for _, s in out["samples"]]
    assert again["metrics"]["candidates_distance"] == m["candidates_distance"]
    # the teacher candidate drives with the teacher's own slots
    samples, _ = worker.play(spec, "teacher", 0)
    assert len({s for _, s in samples}) > 1


def test_select_order_and_bad_candidates(tmp_path):
    from ir2swarm.train.rollout import episode_score

    ok_short = episode_score({"success": True, "distance_max": 900.0, "explored": [100.0]})
    ok_long = episode_score({"success": True, "distance_max": 1200.0, "explored": [100.0]})
    failed_far = episode_score({"success": False, "distance_max": 300.0, "explored": [98.0, 60.0]})
    failed_near = episode_score({"success": False, "distance_max": 300.0, "explored": [98.0, 90.0]})
    assert ok_short > ok_long > failed_near > failed_far
    p = tmp_path / "t.yaml"
    for text, match in [("bc: {select: ['sample:0']}\n", "sample:0"), ("bc: {select: [samples]}\n", "samples"),
                        ("bc: {teacher: '', select: [teacher]}\n", "needs bc.teacher")]:
        p.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_train_config(p)


def test_a_select_phase_trains_and_logs_its_winners(tmp_path):
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run")})
    cfg = dataclasses.replace(cfg, bc=dataclasses.replace(cfg.bc, select=["teacher", "greedy"]),
                              sac=dataclasses.replace(cfg.sac, episodes=0))
    trainer = Trainer(cfg, progress=False)
    before = _params(trainer.policy)
    trainer.run()
    assert any(not torch.equal(before[k], trainer.policy.state_dict()[k]) for k in before)
    rows = [r for r in csv.DictReader(open(tmp_path / "run" / "log.csv")) if r["phase"] == "bc"]
    assert len(rows) == cfg.bc.episodes and all(r["winner"] in ("teacher", "greedy") for r in rows)
    assert all(np.isfinite(float(r["bc_loss"])) for r in rows)


def _branch_worker(tmp_path, network="tiny", **bc):
    from ir2swarm.train.rollout import Rollouts

    p = tmp_path / "branch.yaml"
    p.write_text(f"network: {network}\nbc: {{teacher: ''}}\n")
    cfg = load_train_config(p, {"bc": bc})
    torch.manual_seed(0)  # the tiny network's initial weights
    return Rollouts(dataclasses.asdict(cfg))


def test_branch_labels_each_drawn_decision_with_the_slot_whose_episode_scored_best(tmp_path):
    from ir2swarm.train.rollout import episode_score

    worker = _branch_worker(tmp_path, branch_states=4, branch_slots=2, branch_anchor=3)
    spec = {"mode": "branch", "kind": "simple", "map_seed": 8, "seed": 8, "n_robots": 2, "max_steps": 16}
    out = worker.run(spec)
    m = out["metrics"]
    # the replay is the first pass's episode, so the greedy slot's score is the episode's own
    assert m["replay_matches"] and m["mismatched"] == 0
    assert m["branched"] == 4 == len(m["labelled"]) and m["branches"] <= 8
    assert len(out["samples"]) == 4 + 3 and all(bool(x.slot_mask[a]) for x, a in out["samples"])
    # the samples carry the action set the robot had: staying with utility left is closed
    # (stay_with_utility: false), so slot 0, the current node, is out of their masks
    assert any(not x.slot_mask[0] for x, _ in out["samples"])
    base = (bool(m["success"]), m["distance_max"], min(m["explored"]))
    changed = 0
    for rec in m["labelled"]:
        assert rec["tried"] and rec["greedy"] not in rec["tried"]
        for alt, outcome in rec["tried"].items():
            # each branch, played on a copy of the environment, is the episode a from-scratch
            # replay with that one decision changed gives (the copy shares no state with the main
            # episode, and the main episode did not move when the branch was played)
            def force(k, i, env, preps, slots, logits, rec=rec, alt=alt):
                if env.sim.step_count == rec["step"] and i == rec["robot"]:
                    slots[i] = alt

            replay, _ = worker.greedy_branch_pass(spec, force)
            assert (bool(replay["success"]), replay["distance_max"], min(replay["explored"])) == outcome
        # margin 0: the label is the best-scoring slot, the greedy one on a tie
        outcomes = {rec["greedy"]: base, **rec["tried"]}
        score = {a: episode_score({"success": s, "distance_max": d, "explored": [e]}) for a, (s, d, e) in outcomes.items()}
        assert score[rec["label"]] == max(score.values())
        assert rec["label"] == rec["greedy"] or score[rec["label"]] > score[rec["greedy"]]
        changed += rec["label"] != rec["greedy"]
    assert changed > 0  # this map and seed relabel (so the check above is not vacuous)
    assert m["relabelled"] == changed
    again = worker.run(spec)
    assert [a for _, a in again["samples"]] == [a for _, a in out["samples"]]  # seeded draws, deterministic episodes


def test_branch_draws_only_decisions_of_robots_alone_long_enough(tmp_path):
    spec = {"mode": "branch", "kind": "simple", "map_seed": 5, "seed": 5, "n_robots": 2, "max_steps": 16}
    m = _branch_worker(tmp_path, branch_states=4, branch_alone=1000, branch_anchor=2).run(spec)["metrics"]
    assert m["eligible"] == m["branched"] == m["branches"] == 0 and m["decisions"] == 2


def test_branch_margin_keeps_the_greedy_slot_unless_an_alternative_saves_more(tmp_path):
    # the shipped model finishes this small map; one drawn decision has an alternative 18.4 cells
    # shorter (both episodes succeed)
    policy, _ = load_model(Path(__file__).resolve().parents[1] / "models" / "ir2.pt")
    spec = {"mode": "branch", "kind": "simple", "map_seed": 6, "seed": 6, "n_robots": 2, "max_steps": 80}
    labels, greedy_d = {}, {}
    for margin in (10.0, 30.0):
        worker = _branch_worker(tmp_path, network="small-12", branch_states=3, branch_margin=margin)
        worker.set_weights(policy.state_dict())
        m = worker.run(spec)["metrics"]
        assert m["success"]
        labels[margin], greedy_d[margin] = [(r["label"], r["greedy"], r["tried"]) for r in m["labelled"]], m["distance_max"]
    assert greedy_d[10.0] == greedy_d[30.0]  # the same greedy episode and draws: only the margin differs
    saving = [(lab, greedy, greedy_d[10.0] - tried[lab][1]) for lab, greedy, tried in labels[10.0] if lab != greedy]
    assert len(saving) == 1 and 10.0 < saving[0][2] < 30.0
    assert all(lab == greedy for lab, greedy, _ in labels[30.0])


def test_branch_config_is_checked_and_needs_no_teacher(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("bc: {teacher: '', episodes: 3, branch_states: 2}\n")
    assert load_train_config(p).bc.branch_states == 2
    for text, match in [("bc: {teacher: '', episodes: 3}\n", "needs bc.teacher"),
                        ("bc: {branch_states: 2, select: [teacher, greedy]}\n", "choose one"),
                        ("bc: {branch_states: 2, branch_slots: 0}\n", "branch_slots"),
                        ("bc: {branch_states: -1}\n", "must be >= 0")]:
        p.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_train_config(p)


def test_a_branch_phase_trains_and_logs_its_relabelled_decisions(tmp_path):
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run"), "bc": {"teacher": "", "branch_states": 2, "branch_anchor": 2},
                                    "sac": {"episodes": 0}})
    trainer = Trainer(cfg, progress=False)
    before = _params(trainer.policy)
    trainer.run()
    assert any(not torch.equal(before[k], trainer.policy.state_dict()[k]) for k in before)
    rows = [r for r in csv.DictReader(open(tmp_path / "run" / "log.csv")) if r["phase"] == "bc"]
    assert len(rows) == cfg.bc.episodes and all(0 <= int(r["relabelled"]) <= 2 for r in rows)
    assert all(np.isfinite(float(r["bc_loss"])) for r in rows)


def test_sac_transitions_carry_the_no_idle_stay_mask(tmp_path):
    from ir2swarm.policy import collate, masked_distribution
    from ir2swarm.train.rollout import Rollouts
    from ir2swarm.train.sac import SACLearner

    p = tmp_path / "t.yaml"
    p.write_text("network: tiny\nbc: {teacher: nearest}\nenv: {sim: {sensor_range: 20}}\n")
    cfg = load_train_config(p)
    worker = Rollouts(dataclasses.asdict(cfg))
    worker.policy = StayPolicy()
    out = worker.run({"mode": "sac", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 20})
    tr = out["transitions"]
    closed = [t for t in tr if not t["obs"].slot_mask[0]]
    # the stay-loving policy was refused its stay while utility was left, and the learner sees why
    assert closed and all(t["action"] != 0 and t["label"] != 0 for t in closed)
    learner = SACLearner(PolicyNet(net_config("tiny")), cfg.sac, 30)
    probs, _ = masked_distribution(learner.policy(collate([t["obs"] for t in closed])))
    assert (probs[:, 0] == 0).all()
    stats = learner.update(tr)
    assert all(np.isfinite(v) for v in stats.values())


def test_sac_warmup_moves_only_the_critics_and_they_learn_at_their_own_rate(tmp_path):
    from ir2swarm.train.rollout import Rollouts
    from ir2swarm.train.sac import SACLearner

    p = tmp_path / "t.yaml"
    p.write_text("network: tiny\nbc: {teacher: nearest}\nsac: {lr: 0.00001, critic_lr: 0.001, critic_warmup: 1}\n")
    cfg = load_train_config(p)
    torch.manual_seed(0)
    worker = Rollouts(dataclasses.asdict(cfg))
    tr = worker.run({"mode": "sac", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 12})["transitions"]
    learner = SACLearner(PolicyNet(net_config("tiny")), cfg.sac, 30)
    assert [g["lr"] for g in learner.q_opt.param_groups] == [0.001]
    assert [g["lr"] for g in learner.pi_opt.param_groups] == [0.00001]
    policy0 = {k: v.clone() for k, v in learner.policy.state_dict().items()}
    critic0 = {k: v.clone() for k, v in learner.critic.state_dict().items()}
    stats = learner.update(tr)  # the warm-up step: critics only
    assert "pi_loss" not in stats
    assert all(torch.equal(v, learner.policy.state_dict()[k]) for k, v in policy0.items())
    moved = max((learner.critic.state_dict()[k] - v).abs().max().item() for k, v in critic0.items())
    assert 1e-4 < moved <= 1.5e-3  # one Adam step moves a weight by at most ~lr: critic_lr, not lr
    stats = learner.update(tr)
    assert "pi_loss" in stats and any(not torch.equal(v, learner.policy.state_dict()[k]) for k, v in policy0.items())


def test_select_improve_relabels_the_greedy_episode_and_adds_a_winning_sample(tmp_path):
    from ir2swarm.train.rollout import Rollouts

    p = tmp_path / "t.yaml"
    p.write_text("network: tiny\nbc: {teacher: nearest, select_rule: improve, select: [teacher, greedy, 'sample:1.0']}\n")
    torch.manual_seed(0)  # the untrained network's weights
    worker = Rollouts(dataclasses.asdict(load_train_config(p)))
    spec = {"mode": "select", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 12}
    out = worker.run(spec)
    m = out["metrics"]
    dagger, greedy_m = worker.play(spec, "greedy", 1, labelled=True)
    own, _ = worker.play(spec, "greedy", 1)
    assert m["winner"] in ("teacher", "greedy")  # no sample won: the DAgger data only
    assert [s for _, s in out["samples"]] == [s for _, s in dagger]
    assert [s for _, s in dagger] != [s for _, s in own]  # the teacher's labels, not the student's moves
    assert m["distance_max"] == greedy_m["distance_max"] and m["teacher_agreement"] is not None

    # where the sampled episode is the best, its own moves are added to the DAgger data
    play = worker.play
    sampled, _ = play(spec, "sample:1.0", 2)

    def sample_wins(spec, how, index, labelled=False):
        samples, metrics = play(spec, how, index, labelled)
        return samples, ({**metrics, "success": True, "distance_max": 1.0} if index == 2 else metrics)

    worker.play = sample_wins
    out = worker.run(spec)
    assert out["metrics"]["winner"] == "sample:1.0"
    assert [s for _, s in out["samples"]] == [s for _, s in dagger] + [s for _, s in sampled]
    p.write_text("bc: {select_rule: improve, select: [teacher, 'sample:1.0']}\n")
    with pytest.raises(ConfigError, match="needs a teacher and a greedy"):
        load_train_config(p)


def test_dagger_clones_only_the_decisions_the_network_makes(tmp_path, monkeypatch):
    """Where a planner rule takes the move (`handover`), the teacher's label must not be cloned:
    the network never decides there (and pursuit's labels there are mostly "stay")."""
    from ir2swarm.planners.ir2 import IR2Planner
    from ir2swarm.train.rollout import Rollouts

    p = tmp_path / "t.yaml"
    p.write_text("network: tiny\nbc: {teacher: nearest}\nenv: {sim: {sensor_range: 20}}\n")
    worker = Rollouts(dataclasses.asdict(load_train_config(p)))
    spec = {"mode": "dagger", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 8}
    free = worker.run(spec)
    assert len(free["samples"]) == free["metrics"]["decisions"] > 0
    # robot 1 handed over by the rule at every step (it stays: slot 0), robot 0 by the network
    monkeypatch.setattr(IR2Planner, "handover_slot", lambda self, g, obs, view: 0 if self.robot_id == 1 else -1)
    ruled = worker.run(spec)
    assert 2 * len(ruled["samples"]) == ruled["metrics"]["decisions"] > 0


def test_bc_can_train_only_the_new_input_columns(tmp_path):
    # what stage 2w does: fit claim_lower's column to the soup and move nothing else
    cfg = load_train_config(SMOKE, {"out": str(tmp_path / "run"), "sac": {"episodes": 0},
                                    "bc": {"train_inputs_from": 10, "lr": 0.01}})
    assert cfg.bc.episodes == 2 and cfg.bc.teacher == "nearest"  # the file's other bc keys are kept
    trainer = Trainer(cfg, progress=False)
    before = _params(trainer.policy)
    trainer.run()
    after = _params(trainer.policy)
    embed = "trunk.embed.weight"
    assert not torch.equal(before[embed][:, 10:], after[embed][:, 10:])
    assert torch.equal(before[embed][:, :10], after[embed][:, :10])
    assert all(torch.equal(before[k], after[k]) for k in before if k != embed)
    with pytest.raises(ConfigError, match="train_inputs_from 11: the network reads 11 inputs"):
        Trainer(load_train_config(SMOKE, {"out": str(tmp_path / "run2"), "bc": {"train_inputs_from": 11}}),
                progress=False)


def test_add_returns_discounts_each_robots_rewards_to_the_end_of_its_episode():
    from ir2swarm.train.sac import add_returns

    tr = [{"robot": 0, "reward": 1.0}, {"robot": 1, "reward": 5.0}, {"robot": 0, "reward": 2.0},
          {"robot": 0, "reward": 4.0}, {"robot": 1, "reward": -1.0}]
    add_returns(tr, 0.5)
    assert [t["return"] for t in tr] == [1 + 0.5 * (2 + 0.5 * 4), 5 + 0.5 * -1, 2 + 0.5 * 4, 4.0, -1.0]


def sac_rollout(tmp_path, sac_yaml: str):
    from ir2swarm.train.rollout import Rollouts

    p = tmp_path / "t.yaml"
    p.write_text(f"network: tiny\nbc: {{teacher: nearest}}\nsac: {sac_yaml}\n")
    cfg = load_train_config(p)
    torch.manual_seed(0)
    spec = {"mode": "sac", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 12}
    return cfg, Rollouts(dataclasses.asdict(cfg)).run(spec)["transitions"]


def test_sac_mc_warmup_fits_the_critics_to_the_episode_returns(tmp_path):
    """`warmup_target: mc`: during the warm-up the critics regress onto each transition's discounted
    return (stored by the rollout), so they come to predict it; TD targets from fresh target critics
    would not be the returns."""
    from ir2swarm.train.sac import SACLearner

    cfg, tr = sac_rollout(tmp_path, "{critic_lr: 0.01, critic_warmup: 1000, warmup_target: mc}")
    assert {t["robot"] for t in tr} == {0, 1} and all("return" in t for t in tr)
    learner = SACLearner(PolicyNet(net_config("tiny")), cfg.sac, 30)
    g = torch.tensor([t["return"] for t in tr])

    def fit_error():
        with torch.no_grad():
            q1, _ = learner.critic(collate([t["obs"] for t in tr]))
        return float(((q1.gather(1, torch.tensor([t["action"] for t in tr])[:, None])[:, 0] - g) ** 2).mean())

    before = fit_error()
    for _ in range(150):
        assert "pi_loss" not in learner.update(tr)
    assert fit_error() < 0.05 * before


def test_sac_kl_anchor_is_the_warm_start_and_holds_the_policy_near_it(tmp_path):
    """`kl_weight`: the anchor is a frozen copy of the policy at its first SAC step (kept across a
    checkpoint, not retaken from the policy at resume) and the KL term keeps the policy closer to it."""
    from ir2swarm.train.sac import SACLearner

    def kl_after(weight, steps=30):
        cfg, tr = sac_rollout(tmp_path, f"{{lr: 0.003, kl_weight: {weight}}}")
        torch.manual_seed(1)
        policy = PolicyNet(net_config("tiny"))
        start = {k: v.clone() for k, v in policy.state_dict().items()}
        learner = SACLearner(policy, cfg.sac, 30)
        for _ in range(steps):
            learner.update(tr)
        ref = PolicyNet(net_config("tiny"))
        ref.load_state_dict(start)
        with torch.no_grad():
            p, logp = masked_distribution(policy(collate([t["obs"] for t in tr])))
            _, logp0 = masked_distribution(ref(collate([t["obs"] for t in tr])))
        return float((p * (logp - logp0)).sum(-1).mean()), learner, start

    free, none_learner, _ = kl_after(0.0)
    held, learner, start = kl_after(10.0)
    assert none_learner.anchor is None and free > 0
    assert held < 0.5 * free
    assert all(torch.equal(v, learner.anchor.state_dict()[k]) for k, v in start.items())
    state = learner.state_dict()
    other = SACLearner(PolicyNet(net_config("tiny")), learner.cfg, 30)
    other.load_state_dict(state)
    assert all(torch.equal(v, other.anchor.state_dict()[k]) for k, v in start.items())


def test_sac_warmup_target_must_be_td_or_mc(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("sac: {warmup_target: q}\n")
    with pytest.raises(ConfigError, match="warmup_target"):
        load_train_config(p)


def test_sac_without_a_teacher_trains_validates_and_resumes_its_anchor(tmp_path):
    """Stage 2z's shape: no teacher (no DAgger, no BC term, no teacher line on the curve), critics
    warmed up on Monte-Carlo returns, then the policy held by the KL anchor; a resumed run keeps the
    anchor it had. Behaviour cloning without a teacher is refused when the config loads."""
    over = {"out": str(tmp_path / "run"), "bc": {"teacher": "", "episodes": 0},
            "sac": {"episodes": 4, "warmup_target": "mc", "critic_warmup": 2, "kl_weight": 1.0, "bc_weight": 0.0}}
    cfg = load_train_config(SMOKE, over)
    trainer = Trainer(cfg, progress=False)
    trainer.run()
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert {r["phase"] for r in rows} == {"sac", "val"} and all(not r["teacher_val_distance"] for r in rows)
    assert trainer.sac.updates > 2 and trainer.sac.anchor is not None
    resumed = Trainer(cfg, resume=True, progress=False)
    for k, v in trainer.sac.anchor.state_dict().items():
        assert torch.equal(v, resumed.sac.anchor.state_dict()[k])
    with pytest.raises(ConfigError, match="needs bc.teacher"):
        load_train_config(SMOKE, {"bc": {"teacher": ""}})


@pytest.mark.parametrize("warmup", [0, 1])
def test_sac_micro_batches_give_the_whole_batch_s_gradient(tmp_path, warmup):
    """`micro_batch`: the batch runs in size-sorted pieces, each padded to its own largest graph;
    the losses are sums over the batch / its size, so the gradients (critics on TD or Monte-Carlo
    targets; policy with its KL and BC terms) and the reported losses are the whole batch's up to
    float rounding (the CQL term too). Gradients, not the weights after the step: Adam's step hides a loss scaled
    wrongly, and turns the rounding noise of a zero gradient (attention's key bias) into +-lr."""
    import copy

    from ir2swarm.train.sac import SACLearner, size_sorted_pieces

    cfg, tr = sac_rollout(tmp_path, f"{{critic_warmup: {warmup}, warmup_target: mc, kl_weight: 1.0, bc_weight: 0.5, micro_batch: 0, cql_weight: 1.0}}")
    sizes = [t["obs"].n_nodes for t in tr]
    assert len(set(sizes)) > 1  # the graphs grow over the episode: pieces pad differently
    pieces = size_sorted_pieces(sizes, 5)
    assert sorted(np.concatenate(pieces).tolist()) == list(range(len(tr)))
    assert all(len(p) <= 5 for p in pieces) and max(sizes[i] for i in pieces[0]) <= min(sizes[i] for i in pieces[-1])
    torch.manual_seed(2)
    whole = SACLearner(PolicyNet(net_config("tiny")), cfg.sac, 30)
    whole.anchor = PolicyNet(net_config("tiny")).requires_grad_(False)  # another policy: the KL term pulls
    parts = copy.deepcopy(whole)
    parts.cfg = dataclasses.replace(cfg.sac, micro_batch=5)
    a, b = whole.update(tr), parts.update(tr)
    assert a.keys() == b.keys() and all(np.isclose(a[k], b[k], rtol=1e-4, atol=1e-6) for k in a)
    assert ("pi_loss" in a and a["kl_anchor"] > 0) == (warmup == 0)
    for net in ("critic", "policy") if warmup == 0 else ("critic",):
        grads = [(name, p.grad, q.grad) for (name, p), q in zip(getattr(whole, net).named_parameters(), getattr(parts, net).parameters())]
        assert any(g.abs().max() > 1e-4 for _, g, _ in grads)
        for name, g, h in grads:
            assert torch.allclose(g, h, rtol=1e-3, atol=1e-7), (net, name)
    assert torch.allclose(whole.log_alpha, parts.log_alpha)


def test_bc_micro_batches_give_the_whole_batch_s_gradient(tmp_path):
    import copy

    from ir2swarm.train.config import BCConfig
    from ir2swarm.train.sac import BCLearner

    _, tr = sac_rollout(tmp_path, "{}")
    items = [(t["obs"], t["label"]) for t in tr if t["label"] >= 0]
    assert len({inp.n_nodes for inp, _ in items}) > 1
    torch.manual_seed(3)
    whole = BCLearner(PolicyNet(net_config("tiny")), BCConfig(micro_batch=0))
    parts = copy.deepcopy(whole)
    parts.cfg = BCConfig(micro_batch=4)
    a, b = whole.update(items), parts.update(items)
    assert np.isclose(a["bc_loss"], b["bc_loss"], rtol=1e-5) and a["bc_acc"] == b["bc_acc"]
    for (name, p), q in zip(whole.policy.named_parameters(), parts.policy.parameters()):
        assert torch.allclose(p.grad, q.grad, rtol=1e-3, atol=1e-7), name


def test_cql_presses_down_the_slots_the_replay_never_took(tmp_path):
    """`cql_weight`: trained on the same transitions, conservative critics value the slots that
    were taken above the others by more than plain critics do; 0 leaves the loss as it was."""
    import copy

    from ir2swarm.policy import collate
    from ir2swarm.train.sac import SACLearner

    cfg, tr = sac_rollout(tmp_path, "{critic_warmup: 1000, warmup_target: mc, critic_lr: 0.003}")
    torch.manual_seed(5)
    plain = SACLearner(PolicyNet(net_config("tiny")), cfg.sac, 30)
    conservative = copy.deepcopy(plain)
    conservative.cfg = dataclasses.replace(cfg.sac, cql_weight=5.0)
    for _ in range(15):
        a, b = plain.update(tr), conservative.update(tr)
    assert "cql_gap" not in a and np.isfinite(b["cql_gap"]) and b["cql_gap"] > 0

    def taken_over_rest(learner) -> float:
        with torch.no_grad():
            s = collate([t["obs"] for t in tr])
            q1, _ = learner.critic(s)
        mask = s["slot_mask"]
        taken = torch.as_tensor([t["action"] for t in tr])
        rest = mask.clone()
        rest[torch.arange(len(tr)), taken] = False
        keep = rest.any(-1)
        q_taken = q1.gather(1, taken[:, None])[:, 0]
        q_rest = (q1 * rest).sum(-1) / rest.sum(-1).clamp(min=1)
        return (q_taken - q_rest)[keep].mean().item()

    assert taken_over_rest(conservative) > taken_over_rest(plain) + 0.05
    with pytest.raises(ConfigError, match="cql_weight"):
        p = tmp_path / "bad.yaml"
        p.write_text("sac: {cql_weight: -1}\n")
        load_train_config(p)


def test_policy_every_delays_the_policy_steps_not_the_critic_steps(tmp_path):
    from ir2swarm.train.sac import SACLearner

    cfg, tr = sac_rollout(tmp_path, "{critic_warmup: 1, policy_every: 3}")
    torch.manual_seed(3)
    learner = SACLearner(PolicyNet(net_config("tiny")), cfg.sac, 30)
    moved = []
    for _ in range(7):
        pi0 = _params(learner.policy)
        q0 = _params(learner.critic)
        stats = learner.update(tr)
        pi_moved = any(not torch.equal(v, learner.policy.state_dict()[k]) for k, v in pi0.items())
        q_moved = any(not torch.equal(v, learner.critic.state_dict()[k]) for k, v in q0.items())
        assert q_moved and pi_moved == ("pi_loss" in stats)
        moved.append(pi_moved)
    # update 0 is the warm-up; past it the policy steps on updates 1, 4, 7 -> indices 1 and 4
    assert moved == [False, True, False, False, True, False, False]
    p = tmp_path / "bad.yaml"
    p.write_text("sac: {policy_every: 0}\n")
    with pytest.raises(ConfigError, match="policy_every"):
        load_train_config(p)


def test_critic_greedy_reads_the_smaller_critic_and_closes_empty_slots(tmp_path):
    from ir2swarm.policy import TwinCritic, collate
    from ir2swarm.train.sac import CriticGreedy

    _, tr = sac_rollout(tmp_path, "{}")
    torch.manual_seed(4)
    critic = TwinCritic(net_config("tiny"))
    s = collate([t["obs"] for t in tr[:6]])
    with torch.no_grad():
        q1, q2 = critic(s)
        logits = CriticGreedy(critic)(s)
    mask = s["slot_mask"]
    assert torch.isinf(logits[~mask]).all() and (logits[~mask] < 0).all()
    assert torch.equal(logits[mask], torch.minimum(q1, q2)[mask]) and not torch.equal(q1[mask], q2[mask])


def test_split_windows_mark_the_decisions_before_a_long_loss_of_every_link():
    from ir2swarm.eval.episode import split_windows

    linked = np.ones((14, 2), bool)
    linked[4:8, 0] = False  # robot 0 alone for 4 steps from step 4: long at 4, not at 5
    linked[10:, 0] = False  # and from step 10 to the end (4 steps)
    linked[1:3, 1] = False  # robot 1 alone for 2 steps from step 1
    mask = split_windows(linked, long_steps=4, window=3)
    assert np.flatnonzero(mask[:, 0]).tolist() == [1, 2, 3, 7, 8, 9]
    assert np.flatnonzero(mask[:, 1]).tolist() == []
    assert np.flatnonzero(split_windows(linked, 2, 5)[:, 1]).tolist() == [0]  # clipped at the start
    assert not split_windows(linked, 5, 3).any()


def test_dagger_split_weight_repeats_the_split_decisions_and_can_self_label_the_rest(tmp_path, monkeypatch):
    import ir2swarm.train.rollout as rollout

    def cfg(**bc):
        p = tmp_path / "t.yaml"
        p.write_text("network: tiny\nenv: {sim: {sensor_range: 20}}\n")
        return dataclasses.asdict(load_train_config(p, {"bc": {"teacher": "nearest", **bc}}))

    spec = {"mode": "dagger", "kind": "simple", "map_seed": 3, "seed": 3, "n_robots": 2, "max_steps": 8}
    plain = rollout.Rollouts(cfg()).run(spec)
    n = len(plain["samples"])
    assert n > 0 and plain["metrics"]["split_samples"] == 0
    # every step of robot 0 counts as a split decision
    monkeypatch.setattr(rollout, "split_windows",
                        lambda linked, long, window: np.broadcast_to(np.arange(linked.shape[1]) == 0, linked.shape))
    out = rollout.Rollouts(cfg(split_weight=3, label_elsewhere="student")).run(spec)
    k = out["metrics"]["split_samples"]
    assert 0 < k < n and len(out["samples"]) == 3 * k + (n - k)
    # the split ones keep the teacher's label; the others carry the student's slot
    linked = np.array([[True, True], [False, True], [False, True], [True, True]])
    monkeypatch.setattr(rollout, "split_windows", lambda linked, long, window: np.array(
        [[True, False], [False, False], [False, True], [False, False]]))
    worker = rollout.Rollouts(cfg(split_weight=2, label_elsewhere="student"))
    samples = [("a", 5), ("b", 6), ("c", 7)]
    where = [(0, 0, 1), (0, 1, 2), (2, 1, 3)]  # (step, robot, student's slot)
    assert worker.weight_splits(samples, where, linked) == ([("a", 5), ("a", 5), ("b", 2), ("c", 7), ("c", 7)], 2)
    worker = rollout.Rollouts(cfg(split_weight=1))
    assert worker.weight_splits(samples, where, linked) == (samples, 2)
    with pytest.raises(ConfigError, match="label_elsewhere student: needs bc.split_weight"):
        load_train_config(tmp_path / "t.yaml", {"bc": {"label_elsewhere": "student"}})
    with pytest.raises(ConfigError, match="label_elsewhere: expected teacher or student"):
        load_train_config(tmp_path / "t.yaml", {"bc": {"split_weight": 2, "label_elsewhere": "self"}})
