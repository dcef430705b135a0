"""Where the policy parts from its teacher: slot agreement with pursuit, split by herding (session 17).

    python scripts/agreement.py PRESET SEED N_MAPS

The shipped model drives greedily (with the ir2 planner's rules) on the first N_MAPS episodes of
`ir2swarm eval --config configs/paper-PRESET.yaml --seed SEED` in the training environment
(`SwarmEnv`, teacher pursuit); every decision the network makes is compared with the slot pursuit
would take in the same state. A herding state: a linked lower-id teammate within 15 cells. In
herding states it also prints how far from that teammate the teacher's and the student's chosen
nodes are. See models/HISTORY.md, "Session 17".
"""
import sys

import numpy as np
import torch

from ir2swarm.config import load_config
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate
from ir2swarm.policy import collate, load_model
from ir2swarm.train.env import SwarmEnv
from ir2swarm.train.rollout import policy_decides

HERD_RADIUS = 15.0

preset, seed, n_maps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
cfg = load_config(f"configs/paper-{preset}.yaml")
policy, _ = load_model(None)
env = SwarmEnv(cfg, teacher="pursuit", policy=policy)
agreement: dict[tuple[bool, str], list[int]] = {}  # (herding, phase) -> [agreeing, decisions]
away: dict[str, dict[str, list[float]]] = {}  # phase -> distances to the teammate
for index in range(n_maps):
    s = episode_seed(seed, index)
    preps = env.reset(generate(cfg.eval.kind, s), cfg.sim.n_robots, s)
    while True:
        live = [i for i, p in enumerate(preps) if p is not None]
        slots = [0] * env.n_robots
        if live:
            with torch.no_grad():
                logits = policy(collate([preps[i].inputs for i in live]))
            for i, row in zip(live, logits):
                slots[i] = int(torch.argmax(env.students[i].allowed(row, preps[i])))
        component = {m: c for c in env.info.components for m in c}
        xy = np.array([r.position[:2] for r in env.sim.robots], float)
        phase = "steps 0-39" if env.sim.step_count < 40 else "steps 40+"
        for i in live:
            if not policy_decides(preps[i]):
                continue
            mates = [j for j in component[i] if j < i and np.hypot(*(xy[i] - xy[j])) <= HERD_RADIUS]
            a = agreement.setdefault((bool(mates), phase), [0, 0])
            a[0] += int(slots[i] == env.labels[i])
            a[1] += 1
            if mates:
                obs = preps[i].obs
                d = away.setdefault(phase, {"now": [], "teacher": [], "student": []})
                node_xy = lambda slot: obs.node_xy[int(obs.neighbor_indices[slot])]  # noqa: E731
                d["now"].append(float(np.hypot(*(xy[i] - xy[mates[0]]))))
                d["teacher"].append(float(np.hypot(*(node_xy(env.labels[i]) - xy[mates[0]]))))
                d["student"].append(float(np.hypot(*(node_xy(slots[i]) - xy[mates[0]]))))
        res = env.step(slots)
        if res.done or res.truncated:
            break
        preps = env.observe()
    m = env.metrics()
    print(index, m["success"], round(m["distance_max"]), flush=True)
for (herd, phase), (agree, n) in sorted(agreement.items()):
    print(f"{'herding' if herd else 'apart'} {phase}: agreement {agree / n:.3f} over {n} decisions")
for phase, d in sorted(away.items()):
    print(f"herding {phase}: teammate {np.mean(d['now']):.1f} cells away; chosen node's distance to it: "
          f"teacher {np.mean(d['teacher']):.1f}, student {np.mean(d['student']):.1f}")
