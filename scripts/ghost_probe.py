"""Session 26 probe (commit with ir2swarm/planners/ghost.py): how well each handover way predicts where the owed teammate is now. Usage: python scripts/ghost_probe.py PRESET SEED FIRST LAST"""
import sys, yaml, json
import numpy as np
from ir2swarm.config import Config, from_dict
from ir2swarm.eval import episode as E
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate
from ir2swarm.planners import ir2 as I
from ir2swarm.planners.pursuit import nearest_chain
from ir2swarm.planners.ghost import ghost_way

preset, seed, first, last = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
SIM = {}
rows = []
def along(points, cum, L):
    j = np.searchsorted(cum, L)
    if j >= len(cum): return points[-1]
    if j == 0: return points[0]
    f = (L - cum[j-1]) / max(cum[j] - cum[j-1], 1e-9)
    return points[j-1] + f * (points[j] - points[j-1])
orig = I.IR2Planner.handover_slot
def probe(self, g, obs, view):
    out = orig(self, g, obs, view)
    k = self.handover_to
    if out >= 0 and k is not None:
        rec = self.believed[k]
        if rec.position is None: return out
        speed = view.distance / view.step if view.step > 0 and view.distance > 0 else 10.0
        intent = rec.intent or {}
        lead = [np.asarray(xy, float)[:2] for xy in (rec.position, intent.get("heading")) if xy is not None]
        front = np.asarray(intent.get("frontier") or [], float).reshape(-1, 2)
        chain = lead + [front[i] for i in nearest_chain(lead[-1], front, len(front))]
        cum = np.concatenate([[0.0], np.cumsum([np.hypot(*(b - a)) for a, b in zip(chain, chain[1:])])])
        L = speed * (view.step - rec.step)
        sp = along(np.asarray(chain), cum, L)
        grid = self._mate_maps.get(k)
        if grid is not None:
            pts, gc = ghost_way(g, view.belief.grid, grid, rec.position, 80.0, L + 10, heading=intent.get("heading"))
            gp = along(pts, gc, L)
        else:
            gp = sp
        true = SIM["sim"].robots[k].position.astype(float)
        rows.append((view.step - rec.step, float(np.hypot(*(sp - true))), float(np.hypot(*(gp - true))),
                     float(np.hypot(*(np.asarray(rec.position[:2], float) - true)))))
    return out
I.IR2Planner.handover_slot = probe
OrigSim = E.Simulator
class S(OrigSim):
    def __init__(self, *a, **k):
        super().__init__(*a, **k); SIM["sim"] = self
E.Simulator = S
d = yaml.safe_load(open(f"configs/paper-{preset}.yaml"))
d.setdefault("planners", {}).setdefault("ir2", {})["handover_way"] = "ghost"  # keeps the snapshots
cfg = from_dict(Config, d)
for i in range(first, last):
    es = episode_seed(seed, i)
    n0 = len(rows)
    r = E.run_episode(generate(cfg.eval.kind, es), "ir2", cfg, es)
    R = np.asarray(rows[n0:]) if len(rows) > n0 else np.zeros((0, 4))
    print(i, r["success"], r["steps"], round(r["distance_max"]), "n", len(R),
          "median err shared/ghost/stand", np.median(R, 0).round(1)[1:] if len(R) else "-", flush=True)
R = np.asarray(rows)
print("ALL n", len(R), "median", np.median(R, 0).round(1), "mean", R.mean(0).round(1))
for lo, hi in ((0, 20), (20, 60), (60, 1000)):
    m = (R[:, 0] >= lo) & (R[:, 0] < hi)
    if m.any(): print("age", lo, hi, m.sum(), "median err shared/ghost/stand", np.median(R[m], 0).round(1)[1:])
