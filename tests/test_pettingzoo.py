"""The PettingZoo ParallelEnv wrapper (ir2swarm.train.pettingzoo_env): API, spaces, equivalence with SwarmEnv."""

import dataclasses

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test

from ir2swarm.config import Config
from ir2swarm.maps import generate
from ir2swarm.policy import PolicyNet, collate, net_config
from ir2swarm.train.env import SwarmEnv
from ir2swarm.train.pettingzoo_env import SwarmParallelEnv, batch_from_observations


def small_env(**kw):
    args = dict(kind="simple", map_seed=3, n_robots=3, max_steps=6)
    args.update(kw)
    return SwarmParallelEnv(**args)


def masked_actions(env, obs, rng):
    """A random valid slot per live agent (seeded)."""
    return {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}


def test_parallel_api_test_passes():
    env = small_env(max_steps=4)
    parallel_api_test(env, num_cycles=4)


def test_observations_lie_in_their_declared_space_for_a_whole_episode():
    env = small_env()
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=2)
    while True:
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), a
            n = int(o["node_mask"].sum())
            assert n > 0 and o["node_mask"][:n].all() and not o["node_mask"][n:].any()
            assert o["action_mask"][0] == 1 and (o["action_slots"][o["action_mask"] == 1] < n).all()
            assert (o["action_slots"][o["action_mask"] == 0] == -1).all()
            assert (o["adjacency"] == o["adjacency"].T).all()  # an undirected graph
            assert (o["adjacency"][n:, :] == np.eye(env.max_nodes, dtype=np.int8)[n:, :]).all()  # padding: self loop only
        obs, _, term, trunc, _ = env.step(masked_actions(env, obs, rng))
        if all(term.values()) or all(trunc.values()):
            break
    assert all(trunc.values()) and not any(term.values()) and env.agents == []


def test_rewards_equal_swarm_env_for_the_same_seed_and_actions():
    gt = generate("simple", 3)
    cfg = Config()
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, max_steps=6))
    env = SwarmParallelEnv(map=gt, n_robots=3, config=cfg)
    ref = SwarmEnv(cfg)
    obs, _ = env.reset(seed=5)
    preps = ref.reset(gt, 3, 5)
    rng = np.random.default_rng(1)
    total = 0.0
    while env.agents:
        for i, a in enumerate(env.agents):
            n = preps[i].inputs.n_nodes
            np.testing.assert_array_equal(obs[a]["features"][:n], preps[i].inputs.features)
        actions = masked_actions(env, obs, rng)
        obs, rewards, term, trunc, _ = env.step(actions)
        res = ref.step([actions[f"robot_{i}"] for i in range(3)])
        preps = ref.observe()
        np.testing.assert_array_equal([rewards[f"robot_{i}"] for i in range(3)], res.rewards)
        assert all(v == res.done for v in term.values())
        total += abs(res.rewards).sum()
    assert total > 0  # the rewards compared were not all zero


def test_reset_with_a_seed_is_deterministic_and_seeds_differ():
    def episode(seed):
        env = small_env(max_steps=4)
        rng = np.random.default_rng(0)
        obs, _ = env.reset(seed=seed)
        trace = [obs["robot_0"]["features"].copy()]
        while env.agents:
            obs, rew, *_ = env.step(masked_actions(env, obs, rng))
            trace.append(obs["robot_1"]["features"].copy())
            trace.append(np.array(list(rew.values())))
        return trace

    a, b, c = episode(7), episode(7), episode(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_reset_without_seed_draws_a_new_episode_seed_reproducibly():
    def seeds(env):
        out = []
        for _ in range(2):
            env.reset()
            out.append(env.episode_seed)
        return out

    s1, s2 = seeds(small_env(seed=3)), seeds(small_env(seed=3))
    assert s1 == s2 and s1[0] != s1[1]


def test_masked_out_action_is_carried_out_as_stay_and_flagged():
    env_a, env_b = small_env(), small_env()
    obs, _ = env_a.reset(seed=1)
    env_b.reset(seed=1)
    empty = np.flatnonzero(obs["robot_0"]["action_mask"] == 0)
    assert len(empty), "scenario needs an empty slot for robot_0"
    valid = {a: 1 for a in env_a.agents}
    bad = dict(valid, robot_0=int(empty[0]))
    stay = dict(valid, robot_0=0)
    obs_a, rew_a, _, _, info_a = env_a.step(bad)
    obs_b, rew_b, _, _, info_b = env_b.step(stay)
    assert info_a["robot_0"]["invalid_action"] and not info_b["robot_0"]["invalid_action"]
    assert not info_a["robot_1"]["invalid_action"]
    assert rew_a == rew_b
    np.testing.assert_array_equal(env_a.env.sim.positions(), env_b.env.sim.positions())


def test_bad_actions_and_steps_after_the_end_are_errors():
    env = small_env(max_steps=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="outside Discrete"):
        env.step({a: 30 for a in env.agents})
    with pytest.raises(ValueError, match="integer"):
        env.step({a: 0.5 for a in env.agents})
    with pytest.raises(ValueError, match="no action for"):
        env.step({"robot_0": 0})
    _, _, _, trunc, _ = env.step({a: 0 for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_all_agents_terminate_together_when_the_task_completes():
    cfg = Config()
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, done_fraction=0.01))
    env = SwarmParallelEnv(kind="simple", map_seed=3, n_robots=2, config=cfg, max_steps=50)
    env.reset(seed=0)
    _, rew, term, trunc, _ = env.step({a: 0 for a in env.agents})
    assert all(term.values()) and not any(trunc.values()) and env.agents == []
    assert all(r >= env.env.reward_cfg.completion - 1 for r in rew.values())  # the completion bonus reached everyone


def test_graph_larger_than_max_nodes_is_a_clear_error():
    with pytest.raises(ValueError, match="max_nodes=20"):
        small_env(max_nodes=20).reset(seed=0)


def test_construction_errors():
    with pytest.raises(ValueError, match="exactly one"):
        SwarmParallelEnv()
    with pytest.raises(ValueError, match="exactly one"):
        SwarmParallelEnv(map=generate("simple", 0), kind="simple")


def test_padded_batch_gives_the_policy_the_same_logits_as_collate():
    torch.manual_seed(0)
    policy = PolicyNet(net_config("tiny")).eval()
    env = small_env()
    obs, _ = env.reset(seed=4)
    batch = batch_from_observations([obs[a] for a in env.agents])
    with torch.no_grad():
        padded = policy(batch)
        direct = policy(collate([p.inputs for p in env.env.prepared]))
    assert padded.shape == direct.shape == (3, env.k)
    finite = torch.isfinite(direct)
    assert torch.equal(finite, torch.isfinite(padded)) and finite.sum() > 3
    torch.testing.assert_close(padded[finite], direct[finite], atol=1e-5, rtol=1e-5)
