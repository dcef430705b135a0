"""A PettingZoo `ParallelEnv` over the training environment, for other multi-agent RL libraries.

A thin wrapper: `SwarmEnv` runs the loop (graph swapping, IR2 planners, hop-limited motion) and
computes the IR2 reward; this class only turns its per-robot observations into fixed-size arrays
and its per-robot vectors into PettingZoo's per-agent dicts.

Agents are "robot_0" .. "robot_{n-1}". One action per agent per step: the index of an action slot
(Discrete(K), K = the graph's `k_neighbors`, 30 by default; slot 0 is the robot's own node, i.e.
stay, slots 1.. its graph neighbours). All agents terminate together when the task completes and
are truncated together when the step budget (`max_steps`) runs out first.

Observation of one agent, a `gymnasium.spaces.Dict` of padded arrays (N = max_nodes):
  features      float32 [N, F]   the network inputs (ir2swarm.policy.batch.INPUT_FEATURES, x and y relative
                                 to the robot's node as `ir2swarm.policy.from_observation` makes them);
                                 padded rows are 0
  node_mask     int8 [N]         1 for a real node
  adjacency     int8 [N, N]      graph edges with self loops; a padded node has only its self loop,
                                 so graph-masked attention never meets an empty row
  current       int64 scalar     index of the robot's node (Discrete(N))
  action_slots  int64 [K]        node index of each action slot, -1 = empty
  action_mask   int8 [K]         1 where the slot is a real action (always 1 at slot 0)
`batch_from_observations` turns a list of these into the network's input batch (ir2swarm.policy).

Invalid actions: an action outside 0..K-1 is an error (ValueError). A slot in range whose mask is
0 (no neighbour there) is carried out as slot 0, stay, and the agent's info says
`invalid_action: True`: training code that ignores the mask does not crash an episode, and can see
when it happened.

A graph larger than `max_nodes` raises `ValueError` naming the knob: nothing is ever truncated.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ir2swarm.config import Config
from ir2swarm.graph import GraphParams
from ir2swarm.maps import GroundTruth, generate
from ir2swarm.policy.batch import INPUT_FEATURES
from ir2swarm.planners.ir2 import Prepared
from ir2swarm.train.env import StepResult, SwarmEnv
from ir2swarm.train.reward import RewardConfig

DEFAULT_MAX_NODES = 512
"""Room for the graphs of the 1000x1000 complex maps: robot 0 peaked at 248 nodes over a whole
paper-complex episode (`ir2swarm bench policy`), and the global graph is sparsified once it holds
more than 340 (`GraphParams.merge_node_threshold`), plus the dense local boxes."""


class SwarmParallelEnv(ParallelEnv):
    """PettingZoo ParallelEnv over `SwarmEnv`. Give either `map` (a fixed GroundTruth) or `kind`
    (a generator kind: with `map_seed` one fixed map, without it a fresh map per episode,
    generated from the episode seed)."""

    metadata = {"name": "ir2swarm_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, map: GroundTruth | None = None, kind: str | None = None, map_seed: int | None = None,
                 n_robots: int | None = None, max_steps: int | None = None, config: Config | None = None,
                 max_nodes: int = DEFAULT_MAX_NODES, reward: RewardConfig | None = None, teacher: str | None = None,
                 map_surplus: bool = True, seed: int = 0):
        if (map is None) == (kind is None):
            raise ValueError("give exactly one of map (a GroundTruth) or kind (a generator kind)")
        if map_seed is not None and kind is None:
            raise ValueError("map_seed goes with kind, not with a fixed map")
        cfg = config or Config()
        if max_steps is not None:
            if int(max_steps) < 1:
                raise ValueError(f"max_steps must be >= 1, got {max_steps}")
            cfg = _with_max_steps(cfg, int(max_steps))
        n = int(n_robots if n_robots is not None else cfg.sim.n_robots)
        if n < 1:
            raise ValueError(f"n_robots must be >= 1, got {n}")
        if int(max_nodes) < 1:
            raise ValueError(f"max_nodes must be >= 1, got {max_nodes}")
        self.fixed_map = map
        self.kind = kind
        self.map_seed = map_seed
        if kind is not None and map_seed is not None:
            self.fixed_map = generate(kind, int(map_seed))
        self.n_robots = n
        self.max_nodes = int(max_nodes)
        self.cfg = cfg
        self.env = SwarmEnv(cfg, reward, teacher=teacher, map_surplus=map_surplus)
        self.k = GraphParams.from_dict(cfg.graph).k_neighbors
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        self.render_mode = None
        self._seeds = np.random.default_rng(seed)  # episode seeds for reset() without a seed
        self.episode_seed: int | None = None
        f = len(INPUT_FEATURES)
        m, k = self.max_nodes, self.k
        self._obs_space = spaces.Dict({
            "features": spaces.Box(-np.inf, np.inf, shape=(m, f), dtype=np.float32),
            "node_mask": spaces.MultiBinary(m),
            "adjacency": spaces.MultiBinary([m, m]),
            "current": spaces.Discrete(m),
            "action_slots": spaces.Box(-1, m - 1, shape=(k,), dtype=np.int64),
            "action_mask": spaces.MultiBinary(k),
        })
        self._obs_spaces = {a: self._obs_space for a in self.possible_agents}
        self._act_spaces = {a: spaces.Discrete(k) for a in self.possible_agents}

    # -- spaces (the same object every call, as PettingZoo requires) ------------------------------
    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    # -- episode -----------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """seed: the SwarmEnv episode seed (same seed, same actions -> same episode); None draws the
        next one from the stream the constructor's `seed` started (and a given seed restarts it)."""
        if seed is not None:
            self._seeds = np.random.default_rng(seed)
            episode_seed = int(seed)
        else:
            episode_seed = int(self._seeds.integers(2**31))
        self.episode_seed = episode_seed
        gt = self.fixed_map if self.fixed_map is not None else generate(self.kind, episode_seed)
        self.gt = gt
        preps = self.env.reset(gt, self.n_robots, episode_seed)
        self.agents = list(self.possible_agents)
        self.steps = 0
        return self._observations(preps), self._infos(preps, [False] * self.n_robots)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("the episode is over (or never started): call reset()")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for agents not in the episode: {sorted(unknown)}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {missing}: every live agent acts each step")
        slots, invalid = [], []
        for i, agent in enumerate(self.agents):
            slot, bad = self._slot(agent, actions[agent], self.env.prepared[i])
            slots.append(slot)
            invalid.append(bad)
        res: StepResult = self.env.step(slots)
        self.steps += 1
        preps = self.env.observe()  # also at the end: the last observation of every agent
        agents = self.agents
        obs = self._observations(preps)
        rewards = {a: float(res.rewards[i]) for i, a in enumerate(agents)}
        terminated = dict.fromkeys(agents, res.done)
        truncated = dict.fromkeys(agents, res.truncated and not res.done)
        infos = self._infos(preps, invalid)
        if res.done or res.truncated:
            self.agents = []
        return obs, rewards, terminated, truncated, infos

    def close(self) -> None:
        self.agents = []

    # -- conversions -------------------------------------------------------------------------------
    def _slot(self, agent: str, action: Any, prep: Prepared | None) -> tuple[int, bool]:
        """(slot carried out, whether the action was a masked-out slot)."""
        arr = np.asarray(action)
        if arr.ndim != 0 or arr.dtype.kind not in "iu":
            raise ValueError(f"{agent}: an action is one integer slot index, got {action!r}")
        a = int(arr)
        if not 0 <= a < self.k:
            raise ValueError(f"{agent}: action {a} is outside Discrete({self.k})")
        valid = bool(prep.obs.neighbor_mask[a]) if prep is not None else a == 0
        return (a, False) if valid else (0, True)

    def _observations(self, preps: list[Prepared | None]) -> dict[str, dict]:
        return {agent: self._observation(agent, prep) for agent, prep in zip(self.possible_agents, preps)}

    def _observation(self, agent: str, prep: Prepared | None) -> dict:
        m, k = self.max_nodes, self.k
        features = np.zeros((m, len(INPUT_FEATURES)), dtype=np.float32)
        node_mask = np.zeros(m, dtype=np.int8)
        adjacency = np.zeros((m, m), dtype=np.int8)
        adjacency[np.arange(m), np.arange(m)] = 1
        slots = np.full(k, -1, dtype=np.int64)
        mask = np.zeros(k, dtype=np.int8)
        current = 0
        if prep is None:  # no graph yet: the robot can only stay
            mask[0] = 1
        else:
            g = prep.inputs
            n = g.n_nodes
            if n > m:
                raise ValueError(f"{agent}'s graph has {n} nodes, more than max_nodes={m}: construct "
                                 f"SwarmParallelEnv(max_nodes=...) with at least {n} (nothing is truncated)")
            features[:n] = g.features
            node_mask[:n] = 1
            adjacency[np.repeat(np.arange(n), np.diff(g.indptr)), g.indices] = 1
            current = g.current
            slots[:] = g.slots
            mask[:] = g.slot_mask
        return {"features": features, "node_mask": node_mask, "adjacency": adjacency,
                "current": np.int64(current), "action_slots": slots, "action_mask": mask}

    def _infos(self, preps: list[Prepared | None], invalid: list[bool]) -> dict[str, dict]:
        infos = {}
        for i, agent in enumerate(self.possible_agents):
            info = {"step": self.steps, "nodes": 0 if preps[i] is None else preps[i].inputs.n_nodes,
                    "invalid_action": bool(invalid[i])}
            if self.env.teachers:
                info["teacher_slot"] = int(self.env.labels[i])
            infos[agent] = info
        return infos


def batch_from_observations(observations: list[dict], device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """Padded observation dicts -> the input batch of `ir2swarm.policy.PolicyNet` / `TwinCritic`."""
    t = lambda key, dtype: torch.as_tensor(np.stack([o[key] for o in observations]), dtype=dtype, device=device)  # noqa: E731
    slots = t("action_slots", torch.long)
    return {"features": t("features", torch.float32), "adj": t("adjacency", torch.bool),
            "node_mask": t("node_mask", torch.bool), "current": t("current", torch.long),
            "slots": slots.clamp(min=0), "slot_mask": t("action_mask", torch.bool)}


def _with_max_steps(cfg: Config, max_steps: int) -> Config:
    import dataclasses

    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, max_steps=max_steps))
