"""Motion probe (session 39): how each planner's robots spend their steps in the first part of an
episode, ir2 against pursuit on the same maps. Per robot-step up to step LIMIT: move length,
own new free cells, reversals (a move of 3+ cells pointing back, cos < -0.5, at the previous one), idle steps, steps
that sense no new free cell for the robot itself ("dry"), and new free cells the team's union
gains per step (privileged, for the probe only).

Usage: python scripts/motion_probe.py PRESET|CONFIG.yaml SEED MAPS [LIMIT=100]"""
import sys
import numpy as np
from ir2swarm.config import load_config
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate

preset, seed, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
limit = int(sys.argv[4]) if len(sys.argv) > 4 else 100
cfg = load_config(preset if preset.endswith(".yaml") else f"configs/paper-{preset}.yaml")
keys = ["move", "reverse", "idle", "dry", "own_gain", "union_gain", "linked", "pack_dist"]
res = {"ir2": [], "pursuit": []}
for idx in range(n):
    es = episode_seed(seed, idx)
    gt = generate(cfg.eval.kind, es)
    for p in res:
        st = {"pos": None, "prev": None, "sensed": None, "union": 0, "rows": []}

        def on_step(sim, info):
            if info.step > limit:
                return
            pos = np.array([r.position for r in sim.robots], float)
            sensed = np.array([r.sensed_free for r in sim.robots])
            union = np.logical_or.reduce([r.sensed for r in sim.robots]) & gt.free
            u = int(union.sum())
            if st["pos"] is not None:
                mv = pos - st["pos"]
                ln = np.linalg.norm(mv, axis=1)
                rev = np.zeros(len(ln), bool)
                if st["prev"] is not None:
                    pv = st["prev"]
                    pl = np.linalg.norm(pv, axis=1)
                    ok = (ln >= 3) & (pl >= 3)
                    cos = (mv * pv).sum(1) / np.maximum(ln * pl, 1e-9)
                    rev = ok & (cos < -0.5)
                dry = sensed - st["sensed"] <= 0
                linked = np.zeros(len(ln), bool)
                near = np.full(len(ln), np.nan)  # distance to the nearest linked teammate
                for c in info.components:
                    if len(c) > 1:
                        linked[c] = True
                        for i in c:
                            near[i] = min(np.linalg.norm(pos[i] - pos[j]) for j in c if j != i)
                for i in range(len(ln)):
                    st["rows"].append([ln[i], rev[i], ln[i] < 0.5, dry[i], sensed[i] - st["sensed"][i],
                                       (u - st["union"]) / len(ln), linked[i], near[i]])
                st["prev"] = mv
            st["pos"], st["sensed"], st["union"] = pos, sensed, u

        run_episode(gt, p, cfg, es, on_step=on_step)
        res[p].append(np.nanmean(np.array(st["rows"], float), 0))
a, b = np.array(res["ir2"]), np.array(res["pursuit"])
d = a - b
print(f"{preset} seed {seed}, {n} maps, steps <= {limit}; per robot-step means")
print(f"{'':10s}" + "".join(f"{k:>12s}" for k in keys))
for name, m in (("ir2", a.mean(0)), ("pursuit", b.mean(0)), ("diff", d.mean(0)),
                ("diff SE", d.std(0) / np.sqrt(len(d)))):
    print(f"{name:10s}" + "".join(f"{v:12.3f}" for v in m))
