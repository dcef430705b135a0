"""Paired D differences pooled over eval seeds.

Usage: python scripts/pooled_pairs.py NEW BASE PRESET SEED... (files NEW-PRESET-sSEED.json and
BASE-PRESET-sSEED.json, e.g. runs/x/cover100 models/eval/post60 hybrid 0 2 3). NEW and BASE may
each be a comma-separated list of prefixes, tried in order per seed: the first with a complete
file (not `interrupted`) is used, e.g. models/eval/commit40,models/eval/post60 for the default on
corridor seeds where only the older, episode-for-episode equal default was run. Seeds with no file
are skipped; a partial file (an eval still running) pairs its episodes so far only when it is the
last choice. Prints both success rates, the mean paired D difference with its standard error, how
many episodes changed, and the episodes only one side finished with their exact McNemar p."""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from ir2swarm.eval.compare import mcnemar_p  # noqa: E402


def pick(prefixes: str, preset: str, seed: str) -> str | None:
    """The first prefix's file that is complete, else the last prefix's partial file."""
    names = [f"{p}-{preset}-s{seed}.json" for p in prefixes.split(",")]
    for i, name in enumerate(names):
        if os.path.exists(name) and (i == len(names) - 1 or not json.load(open(name)).get("interrupted")):
            return name
    return None


new, base, preset = sys.argv[1:4]
d, s_new, s_base, used = [], [], [], []
for seed in sys.argv[4:]:
    fa, fb = pick(new, preset, seed), pick(base, preset, seed)
    if not (fa and fb):
        continue
    by_map = {e["map"]: e for e in json.load(open(fb))["episodes"]}
    for a in json.load(open(fa))["episodes"]:
        b = by_map[a["map"]]
        d.append(a["distance_max"] - b["distance_max"])
        s_new.append(bool(a["success"]))
        s_base.append(bool(b["success"]))
    used.append(seed)
if not d:
    sys.exit(f"no seed of {' '.join(sys.argv[4:])} has both files ({new}, {base}, {preset})")
d = np.array(d)
only_new = sum(a and not b for a, b in zip(s_new, s_base))
only_base = sum(b and not a for a, b in zip(s_new, s_base))
label = lambda prefixes: "|".join(os.path.basename(p) for p in prefixes.split(","))
print(f"{label(new)} vs {label(base)}, {preset} seeds {' '.join(used)} ({len(d)} maps): "
      f"S {100 * np.mean(s_new):.1f} vs {100 * np.mean(s_base):.1f} %, dD {d.mean():+.1f} +- {d.std(ddof=1) / np.sqrt(len(d)):.1f} "
      f"(SE), changed {(abs(d) > 0.5).sum()}, shorter {(d < -0.5).sum()}, "
      f"only ok {only_new} vs {only_base} (McNemar p {mcnemar_p(only_new, only_base):.3f})")
