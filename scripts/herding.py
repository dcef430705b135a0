"""How often linked robots herd, and what same-step headings would change (session 16).

    python scripts/herding.py PRESET SEED N_MAPS PLANNER [--same-turn]

Runs the first N_MAPS episodes of `ir2swarm eval --config configs/paper-PRESET.yaml --seed SEED`
with the same simulator, planners and graph exchange as `run_episode`, and prints success, mean D
and the herding share: robot-steps (from step 10, past the start block) in which a robot stands
within 15 cells of a linked lower-id teammate. --same-turn: linked robots decide in id order and
each reads the intent a lower id chose in this step, not the previous one (a diagnostic; the
simulator and the runtime deliver intents with the next step). See models/HISTORY.md, "Session 16".
"""
import dataclasses
import sys

import numpy as np

from ir2swarm.config import load_config
from ir2swarm.eval.episode import exchange, team_planner, views
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate
from ir2swarm.sim import Simulator

HERD_RADIUS = 15.0

preset, seed, n_maps, planner = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
same_turn = "--same-turn" in sys.argv[5:]
cfg = load_config(f"configs/paper-{preset}.yaml")
herd = total = successes = 0
distances = []
for index in range(n_maps):
    s = episode_seed(seed, index)
    gt = generate(cfg.eval.kind, s)
    sim = Simulator(cfg.sim, cfg.comms)
    info = sim.reset(gt, seed=s)
    n = len(sim.robots)
    planners = [team_planner(planner, i, n, gt.shape, cfg, s) for i in range(n)]
    while not (info.done or info.truncated):
        exchange(planners, info)
        component = {m: c for c in info.components for m in c}
        targets, intents = [], []
        for p, view in zip(planners, views(sim, info, privileged=planners[0].privileged)):
            d = p.decide(view)
            targets.append(d.target)
            intents.append(d.intent)
            if same_turn:  # the views hold the robots' record dicts: later deciders see this now
                for j in component[p.robot_id]:
                    if j > p.robot_id:
                        rec = sim.robots[j].teammates[p.robot_id]
                        sim.robots[j].teammates[p.robot_id] = dataclasses.replace(
                            rec, intent=dict(d.intent or {}), step=sim.step_count)
        info = sim.step(targets, intents)
        if info.step >= 10:
            component = {m: c for c in info.components for m in c}
            xy = np.array([r.position[:2] for r in sim.robots], float)
            for i in range(n):
                total += 1
                herd += any(np.hypot(*(xy[i] - xy[j])) <= HERD_RADIUS for j in component[i] if j < i)
    distances.append(max(r.distance for r in sim.robots))
    successes += bool(info.done)
    print(index, round(distances[-1]), bool(info.done), flush=True)
print(f"{planner} {preset} seed {seed} {'same-turn' if same_turn else 'previous-step'} intents: "
      f"S {successes}/{n_maps}  D {np.mean(distances):.1f}  herding {herd / max(total, 1):.3f}")
