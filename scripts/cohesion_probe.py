"""Diagnostic (session 23): does keeping a team together pay under the paper's comms? Pursuit with
its cohesion term (`cohesion_radius` R, `cohesion_length` L: viewpoints farther than R from every
teammate known where it is score exp(-(d - R) / L)) on a preset's maps.
Usage: python scripts/cohesion_probe.py PRESET SEED EPISODES R L OUT.json
(The session-23 runs used a subclass with the same weighting before it became the knob; the two
gave identical episodes on 4 hybrid maps.)"""
import json, sys
import yaml
from ir2swarm.config import Config, from_dict
from ir2swarm.eval.harness import run_eval

preset, seed, episodes, R, L, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), sys.argv[6]
d = yaml.safe_load(open(f"configs/paper-{preset}.yaml"))
d["eval"].update(planner="pursuit", episodes=episodes, seed=seed, workers=1)
d.setdefault("planners", {}).setdefault("pursuit", {}).update(cohesion_radius=R, cohesion_length=L)
res = run_eval(from_dict(Config, d), progress=False)
res["label"] = f"pursuit-cohesive R{R:g} L{L:g}"
json.dump(res, open(out, "w"))
print(res["label"], res["summary"]["success_rate"], round(res["summary"]["distance_max_mean"], 1))
