"""Lone-robot trace (session 27). Usage: python scripts/lone_trace.py PRESET (a paper preset name or a YAML file) PLANNER SEED INDEX [EVERY]
Per step (every EVERY steps): the link components, each robot's own explored % (merged belief),
its sensed-itself %, position and distance to the nearest teammate; for spotting a robot that
leaves the team and never comes back."""
import sys
import numpy as np
from ir2swarm.config import load_config
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import generate

preset, planner, seed, index = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
every = int(sys.argv[5]) if len(sys.argv) > 5 else 5
cfg = load_config(preset if preset.endswith(".yaml") else f"configs/paper-{preset}.yaml")
es = episode_seed(seed, index)
gt = generate(cfg.eval.kind, es)


def on_step(sim, info):
    if info.step % every and not (info.done or info.truncated):
        return
    pos = np.array([r.position for r in sim.robots], dtype=float)
    gap = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(len(pos)) * 1e9
    own = " ".join(f"{100 * e:5.1f}" for e in info.explored)
    itself = " ".join(f"{100 * r.sensed_free / gt.free_count:5.1f}" for r in sim.robots)
    where = " ".join(f"({p[0]:4.0f},{p[1]:4.0f})" for p in pos)
    print(f"{info.step:4d} comps={[list(c) for c in info.components]!s:24} own {own} | self {itself} | "
          f"nearest {' '.join(f'{g:4.0f}' for g in gap.min(1))} | {where}", flush=True)


res = run_episode(gt, planner, cfg, es, on_step=on_step)
print({k: res[k] for k in ("map", "success", "steps", "distance_max", "alone_max")})
