"""Endgame diagnostic (session 22). Usage: python scripts/endgame_breakdown.py PRESET PLANNER SEED FIRST LAST
OUT.json [PLANNER_KNOBS_JSON] > LOG; python scripts/endgame_summary.py LOG. Per episode: the step the union of maps completes, step the episode ends, D then,
and whether the last robot to finish did so by a merge (map jumped while linked) or by itself."""
import json, sys
import numpy as np
from ir2swarm.config import Config, from_dict
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate
from ir2swarm.belief import FREE
import yaml

preset, planner, seed, first, last = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
out = sys.argv[6]
extra = json.loads(sys.argv[7]) if len(sys.argv) > 7 else {}
d = yaml.safe_load(open(f"configs/paper-{preset}.yaml"))
d.setdefault("planners", {}).setdefault(planner, {}).update(extra)
cfg = from_dict(Config, d)
res_all = []
for idx in range(first, last):
    es = episode_seed(seed, idx)
    gt = generate(cfg.eval.kind, es)
    rows = []
    def on_step(sim, info):
        grids = [r.belief.grid for r in sim.robots]
        union = np.logical_or.reduce([g == FREE for g in grids]).sum() / gt.free_count
        rows.append((info.step, union, list(info.explored), [list(c) for c in info.components], [r.distance for r in sim.robots]))
    res = run_episode(gt, planner, cfg, es, on_step=on_step)
    tu = next((t for t, u, *_ in rows if u >= 0.99), None)
    n = len(rows[0][2])
    done = [next((t for t, u, own, *_ in rows if own[i] >= 0.99), None) for i in range(n)]
    f = int(np.argmax([x if x is not None else 10**6 for x in done]))
    tf = done[f]
    by_merge = None
    if tf is not None and tf > 1:
        prev = rows[tf - 2][2][f]; comp = rows[tf - 1][3]
        linked = any(f in c and len(c) > 1 for c in comp)
        by_merge = bool(linked and rows[tf - 1][2][f] - prev > 0.02)
    D_union = max(rows[tu - 1][4]) if tu else None
    first_done = min(x for x in done if x is not None) if any(x is not None for x in done) else None
    rec = {"idx": idx, "success": res["success"], "steps": res["steps"], "D": res["distance_max"], "t_union": tu,
           "D_union": D_union, "t_first_done": first_done, "own_done": done, "last": f, "by_merge": by_merge}
    res_all.append(rec)
    print(json.dumps(rec), flush=True)
json.dump(res_all, open(out, "w"))
