"""Pace probe (session 38): the step at which the most-explored robot's own map first holds each
share of the map, ir2 against pursuit on the same maps, and the paired difference.

Usage: python scripts/pace_probe.py PRESET SEED MAPS (e.g. corridor 0 16: the first 16 maps of eval
seed 0 of configs/paper-corridor.yaml)."""
import sys
import numpy as np
from ir2swarm.config import load_config
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate

preset, seed, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
levels = [0.5, 0.75, 0.9, 0.95, 0.98, 0.99]
cfg = load_config(f"configs/paper-{preset}.yaml")
res = {"ir2": [], "pursuit": []}
for idx in range(n):
    es = episode_seed(seed, idx)
    gt = generate(cfg.eval.kind, es)
    for p in res:
        first = {l: np.nan for l in levels}
        def on_step(sim, info):
            top = max(info.explored)
            for l in levels:
                if np.isnan(first[l]) and top >= l:
                    first[l] = info.step
        ep = run_episode(gt, p, cfg, es, on_step=on_step)
        res[p].append([first[l] for l in levels] + [ep["steps"]])
a, b = np.array(res["ir2"]), np.array(res["pursuit"])
d = a - b
print("level", levels + ["end"])
print("ir2     ", np.nanmean(a, 0).round(1))
print("pursuit ", np.nanmean(b, 0).round(1))
print("diff    ", np.nanmean(d, 0).round(2), "+-", (np.nanstd(d, 0) / np.sqrt(np.sum(~np.isnan(d), 0))).round(2))
