"""How learnable is a teacher? Teacher-driven episodes on generated hybrid maps (4 robots, 196 steps),
then behaviour cloning of the small network from scratch; prints training and held-out slot accuracy.

    python scripts/bc_probe.py TEACHER N_TRAIN_EPISODES N_TEST_EPISODES UPDATES [N_FEATURES ...]

N_FEATURES: networks reading the first n inputs (8: without the goal features, 11: all), each
trained on the same episodes. Used in sessions 7 and 8 (models/HISTORY.md, "What limits the warm start").
"""
import sys, time, json
import numpy as np, torch
from ir2swarm.config import to_dict
from ir2swarm.train.config import load_train_config
from ir2swarm.train.rollout import Rollouts
from ir2swarm.train.sac import BCLearner
from ir2swarm.policy import PolicyNet, net_config, collate

torch.set_num_threads(1)
teacher = sys.argv[1]; n_train = int(sys.argv[2]); n_test = int(sys.argv[3]); updates = int(sys.argv[4])
widths = [int(a) for a in sys.argv[5:]] or [11]
cfg = load_train_config("configs/train-stage2.yaml", None)
cfg.bc.teacher = teacher
ro = Rollouts(to_dict(cfg))
def collect(seeds):
    out = []
    for s in seeds:
        spec = {"mode": "dagger", "kind": "hybrid", "map_seed": 50000 + s, "seed": 70000 + s, "n_robots": 4, "max_steps": 196, "beta": 1.0}
        r = ro.run(spec)
        out.extend(r["samples"]); print(teacher, "ep", s, r["metrics"]["success"], r["metrics"]["distance_max"], len(r["samples"]), flush=True)
    return out
t0 = time.time()
train = collect(range(n_train)); test = collect(range(1000, 1000 + n_test))
print("collected", len(train), len(test), time.time() - t0, flush=True)
def acc(pol, items):
    pol.eval(); c = 0
    with torch.no_grad():
        for i in range(0, len(items), 128):
            ch = items[i:i+128]; lg = pol(collate([x for x, _ in ch]))
            c += int((lg.argmax(-1) == torch.as_tensor([y for _, y in ch])).sum())
    pol.train(); return c / len(items)
for nf in widths:
    torch.manual_seed(0)
    pol = PolicyNet(net_config({**net_config("small").to_dict(), "n_features": nf})); bc = BCLearner(pol, cfg.bc)
    rng = np.random.default_rng(0)
    for u in range(updates + 1):
        if u % 250 == 0:
            print(json.dumps({"teacher": teacher, "n_features": nf, "updates": u, "train_acc": round(acc(pol, train[:2000]), 3),
                              "test_acc": round(acc(pol, test), 3), "t": round(time.time() - t0)}), flush=True)
        idx = rng.integers(0, len(train), 64); bc.update([train[i] for i in idx])
