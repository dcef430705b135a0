"""Preplanned agreement trace (session 28). Usage:
python scripts/preplanned_trace.py PRESET SEED INDEX [EVERY]
Per step (every EVERY steps): the link components, each robot's own explored % and its phase
(explore / meet); then each robot's agreement log (proposals, adoptions, departures, timeouts,
proposals taken back because nobody heard them)."""
import sys

import ir2swarm.eval.episode as episode
from ir2swarm.config import load_config
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate

preset, seed, index = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
every = int(sys.argv[4]) if len(sys.argv) > 4 else 10
cfg = load_config(preset if preset.endswith(".yaml") else f"configs/paper-{preset}.yaml")
es = episode_seed(seed, index)
gt = generate(cfg.eval.kind, es)
planners = []
make = episode.team_planner


def keep(*args, **kwargs):
    planners.append(make(*args, **kwargs))
    return planners[-1]


def on_step(sim, info):
    if info.step % every and not (info.done or info.truncated):
        return
    own = " ".join(f"{100 * e:5.1f}" for e in info.explored)
    print(f"{info.step:4d} comps={[list(c) for c in info.components]!s:28} own {own} | "
          f"{' '.join(p.phase for p in planners)}", flush=True)


episode.team_planner = keep  # (run_episode makes the team through this name)
res = episode.run_episode(gt, "preplanned", cfg, es, on_step=on_step)
for p in planners:
    print(f"robot {p.robot_id}:")
    for step, event, detail in p.log:
        if event in ("propose", "adopt", "depart", "timeout", "unheard"):
            print(f"  {step:4d} {event:8s} {detail}")
print({k: res[k] for k in ("map", "success", "steps", "distance_max", "alone_max")})
