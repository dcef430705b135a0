"""How much one decision moves the episode's D: branch rollouts of the shipped model (session 21).

    python scripts/branch_sensitivity.py N_MAPS [MODEL]

On the first N_MAPS hybrid maps of a training stream (`configs/train-stage2-branch.yaml` with seed
4242, never an eval seed), the model plays its greedy episode; 12 decisions of robots out of contact
for 15+ steps are re-played with the next most likely slot, everyone greedy after (`bc.branch_*`,
margin 0). Prints per map (success, D, relabelled, branches, seconds) and the spread of the
alternative's D against the greedy episode's where both succeed. See models/HISTORY.md, "Session 21".
"""
import dataclasses
import sys

import numpy as np
import torch

from ir2swarm.policy import load_model
from ir2swarm.train.config import load_train_config
from ir2swarm.train.rollout import Rollouts
from ir2swarm.train.trainer import episode_spec

torch.set_num_threads(1)
n_maps = int(sys.argv[1])
model = sys.argv[2] if len(sys.argv) > 2 else "models/ir2.pt"
cfg = load_train_config("configs/train-stage2-branch.yaml",
                        {"bc": {"branch_margin": 0.0}, "seed": 4242, "maps": {"kinds": ["hybrid"]}})
worker = Rollouts(dataclasses.asdict(cfg))
worker.set_weights(load_model(model)[0].state_dict())
both_ok = []
for k in range(n_maps):
    m = worker.run(episode_spec(cfg, k, None) | {"mode": "branch"})["metrics"]
    print(k, m["success"], m["distance_max"], m["relabelled"], m["branches"], round(m["wall_s"]), flush=True)
    both_ok += [d - m["distance_max"] for r in m["labelled"] for ok, d, _ in r["tried"].values() if ok and m["success"]]
dd = np.array(both_ok)
print(f"branches with both episodes successful: {len(dd)}; |dD| median {np.median(np.abs(dd)):.1f}, mean dD {dd.mean():+.1f}; "
      f"alternative shorter by > 30: {(dd < -30).sum()}, longer by > 30: {(dd > 30).sum()}, within 1 cell: {(np.abs(dd) <= 1).sum()}")
