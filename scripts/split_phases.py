"""Phases of long splits (session 32). Usage: python scripts/split_phases.py PRESET PLANNER MIN OUT.json SEED:INDEX...
For each eval episode whose longest split (a robot without any link) lasts >= MIN steps: when it
starts and ends, the step the union of the maps is complete, the step every other robot's map is,
and the step the lone robot's own map is (null: not before the split ends). One JSON line each."""
import json, sys
import numpy as np
from ir2swarm.belief import FREE
from ir2swarm.config import load_config
from ir2swarm.eval.episode import run_episode, splits
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate

preset, planner, MIN, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
toks = sys.argv[5:]
cfg = load_config(f"configs/paper-{preset}.yaml")
rows = []
for tok in toks:
    seed, index = map(int, tok.split(":"))
    es = episode_seed(seed, index)
    gt = generate(cfg.eval.kind, es)
    L, U, E = [], [], []
    def on_step(sim, info):
        solo = {c[0] for c in info.components if len(c) == 1}
        L.append([i not in solo for i in range(len(sim.robots))])
        grids = [r.belief.grid == FREE for r in sim.robots]
        U.append(float(np.logical_or.reduce(grids).sum() / gt.free_count))
        E.append(list(info.explored))
    res = run_episode(gt, planner, cfg, es, on_step=on_step)
    L = np.array(L); U = np.array(U); E = np.array(E)
    long = [sp for sp in splits(L) if sp[2] - sp[1] >= MIN]
    best = max(long, key=lambda sp: sp[2] - sp[1]) if long else None
    if best is None:
        print(tok, "no long split", flush=True); continue
    i, t0, t1 = best
    seg = range(t0, t1)
    u_done = next((t for t in range(len(U)) if U[t] >= cfg.sim.done_fraction), None)
    lone_done = next((t for t in seg if E[t, i] >= cfg.sim.done_fraction), None)
    others_done = next((t for t in seg if all(E[t, j] >= cfg.sim.done_fraction for j in range(L.shape[1]) if j != i)), None)
    row = {"tok": tok, "D": res["distance_max"], "steps": res["steps"], "success": res["success"], "robot": i,
           "start": t0, "end": t1, "to_end": t1 == len(L), "union_done": u_done, "lone_done": lone_done,
           "others_done": others_done, "lone_explored_start": float(E[t0 - 1, i]), "union_start": float(U[t0])}
    rows.append(row)
    print(json.dumps(row), flush=True)
json.dump(rows, open(out, "w"))
