"""Would the teacher's moves before a long split have avoided it? (session 31)

Usage: python scripts/split_override.py [--random] PRESET|YAML LONG WINDOW SEED:INDEX...
Plays each episode as `scripts/split_agreement.py` does (greedy shipped policy, pursuit
labelling), finds the WINDOW steps before each split of LONG+ unlinked steps, then replays the
episode (the simulator is deterministic) with pursuit driving that robot on those steps. Prints
both episodes' success, steps and D: if the teacher's moves there do not shorten the episode,
cloning them with more weight cannot either. `--random` is the control: a uniformly drawn open
slot on those steps instead (the tail episodes are the longest, so any change may shorten them)."""
import sys

import numpy as np
import torch

from ir2swarm.policy import load_model
from ir2swarm.eval.episode import split_windows
from split_agreement import play, preset_config

args = sys.argv[1:]
control = args[0] == "--random"
args = args[1:] if control else args
preset, long_steps, window = args[0], int(args[1]), int(args[2])
cfg = preset_config(preset)
policy, _ = load_model(None)
torch.set_num_threads(1)
deltas = []
for tok in args[3:]:
    seed, index = map(int, tok.split(":"))
    linked, _, base = play(cfg, policy, seed, index)
    mask = split_windows(linked, long_steps, window)
    if not mask.any():
        print(f"s{seed} m{index}: no split of {long_steps}+ steps", flush=True)
        continue
    _, _, over = play(cfg, policy, seed, index, **{"random_at" if control else "teacher_at": mask})
    d = over["distance_max"] - base["distance_max"]
    deltas.append(d)
    print(f"s{seed} m{index}: student {int(base['success'])} {base['steps']} {base['distance_max']:.0f} | "
          f"{'random' if control else 'teacher'} on {int(mask.sum())} robot-steps {int(over['success'])} {over['steps']} {over['distance_max']:.0f} "
          f"| {d:+.0f}", flush=True)
if deltas:
    deltas = np.array(deltas)
    print(f"{len(deltas)} episodes with a split: D change {deltas.mean():+.1f} +- {deltas.std(ddof=1) / np.sqrt(len(deltas)) if len(deltas) > 1 else 0:.1f}, "
          f"shorter on {int((deltas < 0).sum())}")
