"""Diagnostic (session 23): does keeping a team together pay under the paper's comms? Pursuit with
viewpoints far from every teammate (linked: where it is; absent, heard within claim_max_age: where
pursuit predicts it) scored down: weight exp(-max(0, d - R) / L), d the straight-line distance.
Usage: python scripts/cohesion_probe.py PRESET SEED EPISODES R L OUT.json
This is how the probe was first run; the same weighting is now pursuit's `cohesion_radius` /
`cohesion_length` knob (the two gave identical episodes on 4 hybrid maps), so prefer
`ir2swarm eval --config configs/diag-hybrid-cohesive.yaml --planner pursuit`."""
import json, sys
import numpy as np
import yaml
from ir2swarm import planners as registry
from ir2swarm.config import Config, from_dict
from ir2swarm.eval.harness import run_eval
from ir2swarm.planners.pursuit import DEFAULTS, PursuitPlanner, predict_position

preset, seed, episodes, R, L, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), sys.argv[6]


class CohesivePursuit(PursuitPlanner):
    name = "pursuit"

    def viewpoint_weights(self, view, vxy):
        w = np.ones(len(vxy))
        anchors = [np.asarray(view.teammates[k].position[:2], float) for k in view.connected if k in view.teammates]
        anchors += [predict_position(rec, view.step, self.speed(view))[:2] for k, rec in view.teammates.items()
                    if k not in view.connected and view.step - rec.step <= self.knobs["claim_max_age"]]
        if not anchors or len(vxy) == 0:
            return w
        a = np.asarray(anchors, float)
        d = np.sqrt(((np.asarray(vxy, float)[:, None, :] - a[None]) ** 2).sum(-1)).min(1)
        return np.exp(-np.maximum(0.0, d - R) / L)


registry.REGISTRY["pursuit"] = "__main__:CohesivePursuit"
d = yaml.safe_load(open(f"configs/paper-{preset}.yaml"))
d["eval"].update(planner="pursuit", episodes=episodes, seed=seed, workers=1)
res = run_eval(from_dict(Config, d), progress=False)
res["label"] = f"pursuit-cohesive R{R:g} L{L:g}"
json.dump(res, open(out, "w"))
print(res["label"], res["summary"]["success_rate"], round(res["summary"]["distance_max_mean"], 1))
