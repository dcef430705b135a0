"""Can a run's SAC critics steer its policy? (session 24). Usage:
python scripts/critic_probe.py CHECKPOINT.pt EPISODES [SEED] > LOG

Rolls out EPISODES hybrid episodes with the checkpoint's policy (sampled, as SAC does), then asks
its twin critics about every decision: how well Q(s, a) predicts the return that followed, how
much the slots' values differ at one state (the advantage the policy step follows) against how
much the two critics disagree about them, and whether the two critics rank the slots alike."""
import json
import sys

import numpy as np
import torch

from ir2swarm.policy import collate, masked_distribution
from ir2swarm.train.config import TrainConfig
from ir2swarm.config import from_dict
from ir2swarm.train.rollout import Rollouts
from ir2swarm.train.sac import CriticGreedy, SACLearner
from ir2swarm.policy import PolicyNet, net_config
from ir2swarm.graph import GraphParams

path, episodes = sys.argv[1], int(sys.argv[2])
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 424242
torch.set_num_threads(1)
data = torch.load(path, map_location="cpu", weights_only=False)
cfg = from_dict(TrainConfig, data["config"])
policy = PolicyNet(net_config(cfg.network))
policy.load_state_dict(data["policy"])
learner = SACLearner(policy, cfg.sac, GraphParams().k_neighbors)
learner.load_state_dict(data["sac"])
worker = Rollouts(data["config"], 0)
worker.set_weights(data["policy"])

items = []
for k in range(episodes):
    spec = {"mode": "sac", "seed": seed + k, "map_seed": seed + k, "kind": "hybrid", "n_robots": 4, "max_steps": 196}
    res = worker.run(spec)
    items += res["transitions"]
    print(json.dumps({"episode": k, "D": res["metrics"]["distance_max"], "success": res["metrics"]["success"],
                      "transitions": len(res["transitions"])}), flush=True)

q_taken, returns, spread, disagree, rank_corr, agree_pi, gap_best = [], [], [], [], [], [], []
with torch.no_grad():
    for i in range(0, len(items), 32):
        part = items[i:i + 32]
        s = collate([t["obs"] for t in part])
        q1, q2 = learner.critic(s)
        p, _ = masked_distribution(policy(s))
        for j, t in enumerate(part):
            m = s["slot_mask"][j].numpy()
            if m.sum() < 2:
                continue
            a1, a2 = q1[j].numpy()[m], q2[j].numpy()[m]
            qmin = np.minimum(a1, a2)
            q_taken.append(min(q1[j, t["action"]].item(), q2[j, t["action"]].item()))
            returns.append(t["return"])
            spread.append(qmin.std())
            disagree.append(np.abs((a1 - a1.mean()) - (a2 - a2.mean())).mean())
            r1, r2 = np.argsort(np.argsort(a1)), np.argsort(np.argsort(a2))
            rank_corr.append(np.corrcoef(r1, r2)[0, 1] if r1.std() > 0 and r2.std() > 0 else np.nan)
            pj = p[j].numpy()[m]
            agree_pi.append(int(np.argmax(qmin) == np.argmax(pj)))
            gap_best.append(qmin.max() - float((pj * qmin).sum()))  # what the policy step could gain here

q_taken, returns = np.array(q_taken), np.array(returns)
err = q_taken - returns
out = {"decisions": len(q_taken), "return_mean": returns.mean(), "return_std": returns.std(),
       "q_minus_return_mean": err.mean(), "q_minus_return_rmse": float(np.sqrt((err ** 2).mean())),
       "q_return_corr": float(np.corrcoef(q_taken, returns)[0, 1]),
       "slot_value_spread_median": float(np.median(spread)),
       "critic_disagreement_median": float(np.median(disagree)),
       "critic_rank_corr_median": float(np.nanmedian(rank_corr)),
       "critic_argmax_is_policy_argmax": float(np.mean(agree_pi)),
       "gain_over_policy_median": float(np.median(gap_best))}
print(json.dumps({k: round(float(v), 4) if isinstance(v, float) else v for k, v in out.items()}))

# Greedy episodes on the same maps: the policy's argmax, then the critics' (argmax of min(Q1, Q2)
# over the slots the planner allows): if the critics' slot preferences were right, following them
# would not cost D.
for name in ("policy", "critic"):
    if name == "critic":
        worker.policy = CriticGreedy(learner.critic).eval()
    ds = []
    for k in range(episodes):
        spec = {"mode": "greedy", "seed": seed + k, "map_seed": seed + k, "kind": "hybrid", "n_robots": 4, "max_steps": 196}
        m = worker.run(spec)["metrics"]
        ds.append(m["distance_max"] if m["success"] else float("nan"))
    print(json.dumps({"greedy": name, "D": [round(d, 1) for d in ds], "mean": float(np.nanmean(ds)),
                      "failures": int(np.isnan(ds).sum())}), flush=True)
