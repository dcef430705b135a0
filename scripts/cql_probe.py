"""Do conservative (or short-sighted) critics steer better? (session 24). Usage:
python scripts/cql_probe.py CHECKPOINT.pt COLLECT_EPISODES UPDATES PROBE_EPISODES CQL [CQL ...] > LOG
  env CRITIC_TARGET=mc|td (default td), CRITIC_GAMMA=G (default: the checkpoint's), FRESH_CRITICS=1

Collects SAC transitions on hybrid maps with the checkpoint's policy (sampled), then for each CQL
weight trains a copy of the checkpoint's critics alone (batch 128, the same batches; Monte-Carlo
targets are the returns discounted by CRITIC_GAMMA) and plays PROBE_EPISODES greedy episodes on
other hybrid maps following the critics' argmax (min of the twins over the allowed slots), against
the policy's own greedy episodes."""
import copy
import json
import os
import sys

import numpy as np
import torch

from ir2swarm.config import from_dict
from ir2swarm.graph import GraphParams
from ir2swarm.policy import PolicyNet, net_config
from ir2swarm.train.config import TrainConfig
from ir2swarm.train.rollout import Rollouts
from ir2swarm.train.sac import CriticGreedy, SACLearner, add_returns

path, n_collect, n_updates, n_probe = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
weights = [float(w) for w in sys.argv[5:]]
torch.set_num_threads(1)
data = torch.load(path, map_location="cpu", weights_only=False)
cfg = from_dict(TrainConfig, data["config"])
worker = Rollouts(data["config"], 0)
worker.set_weights(data["policy"])


def spec(mode, k):
    return {"mode": mode, "seed": k, "map_seed": k, "kind": "hybrid", "n_robots": 4, "max_steps": 196}


target = os.environ.get("CRITIC_TARGET", "td")
gamma = float(os.environ.get("CRITIC_GAMMA", cfg.sac.gamma))
items = []
for k in range(n_collect):
    tr = worker.run(spec("sac", 515000 + k))["transitions"]
    add_returns(tr, gamma)
    items += tr
print(json.dumps({"collected": len(items), "episodes": n_collect}), flush=True)


def probe(name):
    ds = []
    for k in range(n_probe):
        m = worker.run(spec("greedy", 424242 + k))["metrics"]
        ds.append(m["distance_max"] if m["success"] else float("nan"))
    print(json.dumps({"greedy": name, "D": [round(d, 1) for d in ds], "mean_success_only": float(np.nanmean(ds)),
                      "failures": int(np.isnan(ds).sum())}), flush=True)


policy_net = worker.policy
probe("policy")
for w in weights:
    policy = PolicyNet(net_config(cfg.network))
    policy.load_state_dict(data["policy"])
    sac_cfg = copy.deepcopy(cfg.sac)
    sac_cfg.critic_warmup, sac_cfg.warmup_target, sac_cfg.cql_weight, sac_cfg.gamma = 10**9, target, w, gamma
    torch.manual_seed(11)
    learner = SACLearner(policy, sac_cfg, GraphParams().k_neighbors)
    if not os.environ.get("FRESH_CRITICS"):
        learner.load_state_dict(data["sac"])
    learner.updates = 0
    rng = np.random.default_rng(7)
    stats = []
    for u in range(n_updates):
        stats.append(learner.update([items[i] for i in rng.integers(0, len(items), sac_cfg.batch)]))
    last = {k: float(np.mean([s.get(k, np.nan) for s in stats[-20:]])) for k in stats[-1]}
    print(json.dumps({"cql_weight": w, "target": target, "gamma": gamma, "updates": n_updates, **{k: round(v, 4) for k, v in last.items()}}), flush=True)
    worker.policy = CriticGreedy(learner.critic).eval()
    probe(f"critic cql {w}")
    worker.policy = policy_net
