"""Split onset probe (session 39): where the long splits of an eval file begin. For each episode of
EVAL.json whose `alone_max` reaches T, the episode is replayed with the same planner and config and,
for the robot with the longest run of steps without any link, it prints the step the run began
and ended, that robot's own explored share and the team union's share at the onset, the distance
to its nearest teammate one step before, and the size of the component it left.

Usage: python scripts/split_onset.py PRESET|CONFIG.yaml EVAL.json [T=150] [LIMIT episodes]
(the config EVAL.json was made with; replay_ok is False where a replay does not match)."""
import json
import sys

import numpy as np

from ir2swarm.config import load_config
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate

preset, path = sys.argv[1], sys.argv[2]
threshold = int(sys.argv[3]) if len(sys.argv) > 3 else 150
limit = int(sys.argv[4]) if len(sys.argv) > 4 else 10**9
cfg = load_config(preset if preset.endswith(".yaml") else f"configs/paper-{preset}.yaml")
data = json.load(open(path))
seed, planner = data["config"]["eval"]["seed"], data["planner"]
cfg.eval.planner = planner
picked = [e for e in data["episodes"] if e["alone_max"] >= threshold][:limit]
print(f"{path}: {len(picked)} episodes with a robot alone >= {threshold} steps ({planner}, seed {seed})")
print(" index  ok  robot  onset  end  own%  union%  gap_before  left_comp  replay_ok")
for e in picked:
    es = episode_seed(seed, e["index"])
    gt = generate(cfg.eval.kind, es)
    rec = {"linked": [], "own": [], "union": [], "gap": [], "comp": []}

    def on_step(sim, info):
        n = len(sim.robots)
        linked, comp = np.zeros(n, bool), np.ones(n, int)
        for c in info.components:
            for i in c:
                linked[i], comp[i] = len(c) > 1, len(c)
        pos = np.array([r.position for r in sim.robots], float)
        gap = (np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(n) * 1e9).min(1)
        union = np.logical_or.reduce([r.sensed for r in sim.robots]) & gt.free
        rec["linked"].append(linked)
        rec["own"].append(np.array(info.explored, float))
        rec["union"].append(union.sum() / gt.free_count)
        rec["gap"].append(gap)
        rec["comp"].append(comp)

    run_episode(gt, planner, cfg, es, on_step=on_step)
    alone = ~np.array(rec["linked"])  # [steps, robots]
    best = (0, 0, 0)  # length, robot, start
    for r in range(alone.shape[1]):
        run = 0
        for t, a in enumerate(alone[:, r]):
            run = run + 1 if a else 0
            if run > best[0]:
                best = (run, r, t - run + 1)
    length, r, t0 = best
    before = max(t0 - 1, 0)
    print(f"{e['index']:6d} {int(e['success']):3d} {r:6d} {t0 + 1:6d} {t0 + length:4d} "
          f"{100 * rec['own'][t0][r]:5.1f} {100 * rec['union'][t0]:7.1f} {rec['gap'][before][r]:11.0f} "
          f"{rec['comp'][before][r]:10d}  {length == e['alone_max']}", flush=True)
