"""(session 22; python scripts/allocation_agreement.py FIRST LAST) How often the `allocated` input's next hop matches pursuit's label (teacher drives), against the
2w student's greedy choice, on a few training-like hybrid maps."""
import sys, numpy as np, torch
import yaml
from ir2swarm.config import Config, from_dict
from ir2swarm.maps import generate
from ir2swarm.train.env import SwarmEnv
from ir2swarm.policy import load_model, collate
from ir2swarm.observation import FEATURES

d = yaml.safe_load(open("configs/paper-hybrid.yaml"))
cfg = from_dict(Config, d)
policy, _ = load_model("models/train/stage2w/model.pt")
env = SwarmEnv(cfg, teacher="pursuit", policy=policy)
col = FEATURES.index("allocated")
n_alloc = n_stud = n_tot = n_has = 0
linked_tot = linked_alloc = 0
for m in range(int(sys.argv[1]), int(sys.argv[2])):
    gt = generate("hybrid", 50000 + m)
    preps = env.reset(gt, 4, 50000 + m)
    done = False
    while not done:
        for i, prep in enumerate(preps):
            if prep is None or prep.handover_slot >= 0:
                continue
            lab = env.labels[i]
            nodes = prep.obs.neighbor_indices
            on = [s for s in range(1, len(nodes)) if nodes[s] >= 0 and prep.obs.features[nodes[s], col] > 0]
            if prep.obs.features[nodes[0], col] > 0 and not on:
                on = [0]
            with torch.no_grad():
                logits = env.students[i].allowed(policy(collate([prep.inputs]))[0], prep)
            st = int(torch.argmax(logits))
            n_tot += 1
            n_stud += st == lab
            if on:
                n_has += 1
                n_alloc += on[0] == lab
            if env.views[i].connected:
                linked_tot += 1
                linked_alloc += bool(on) and on[0] == lab
        r = env.step([0] * 4, use_teacher=[True] * 4)
        done = r.done or r.truncated
        preps = env.observe() if not done else preps
    print(m, n_tot, "student", round(n_stud / n_tot, 3), "alloc", round(n_alloc / max(1, n_has), 3),
          "has", round(n_has / n_tot, 3), "linked alloc", round(linked_alloc / max(1, linked_tot), 3), flush=True)
