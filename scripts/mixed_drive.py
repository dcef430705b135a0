"""Session 26 probe: a team where each robot's move comes from the policy or from pursuit,
by whether the robot is linked to a teammate this step. Usage:
python scripts/mixed_drive.py PRESET SEED FIRST LAST [CHECKPOINT] > LOG. Per map and driver:
S, steps, D. Drivers: teacher (pursuit everywhere), student (the policy everywhere), linked
(pursuit while linked, the policy alone), alone (the policy while linked, pursuit alone)."""
import json, sys
from ir2swarm.config import load_config
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate
from ir2swarm.policy import load_model
from ir2swarm.train.env import SwarmEnv

preset, seed, first, last = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
policy, meta = load_model(sys.argv[5] if len(sys.argv) > 5 else None)
cfg = load_config(f"configs/paper-{preset}.yaml")
DRIVERS = ("teacher", "student", "linked", "alone")


def play(gt, es, driver):
    env = SwarmEnv(cfg, teacher="pursuit", map_surplus=bool(meta.get("map_surplus", True)), policy=policy)
    preps = env.reset(gt, cfg.sim.n_robots, es)
    while True:
        linked = [bool(v.connected) for v in env.views]
        use = {"teacher": [True] * len(linked), "student": [False] * len(linked),
               "linked": linked, "alone": [not x for x in linked]}[driver]
        slots = [env.labels[i] if use[i] or p is None else env.students[i].choose(p) for i, p in enumerate(preps)]
        res = env.step(slots, use)
        if res.done or res.truncated:
            m = env.metrics()
            return {"success": bool(m["success"]), "steps": res.info.step, "D": round(m["distance_max"], 1)}
        preps = env.observe()


for idx in range(first, last):
    es = episode_seed(seed, idx)
    gt = generate(cfg.eval.kind, es)
    print(json.dumps({"idx": idx, **{d: play(gt, es, d) for d in DRIVERS}}), flush=True)
