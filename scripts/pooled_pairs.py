"""Paired D differences pooled over eval seeds.

Usage: python scripts/pooled_pairs.py NEW BASE PRESET SEED... (files NEW-PRESET-sSEED.json and
BASE-PRESET-sSEED.json, e.g. runs/x/cover100 models/eval/post60 hybrid 0 2 3). Seeds with a file
missing are skipped; a partial NEW file (an eval still running) pairs its episodes so far."""
import json
import os
import sys

import numpy as np

new, base, preset = sys.argv[1:4]
d, s_new, s_base, used = [], [], [], []
for seed in sys.argv[4:]:
    fa, fb = f"{new}-{preset}-s{seed}.json", f"{base}-{preset}-s{seed}.json"
    if not (os.path.exists(fa) and os.path.exists(fb)):
        continue
    by_map = {e["map"]: e for e in json.load(open(fb))["episodes"]}
    for a in json.load(open(fa))["episodes"]:
        b = by_map[a["map"]]
        d.append(a["distance_max"] - b["distance_max"])
        s_new.append(a["success"])
        s_base.append(b["success"])
    used.append(seed)
d = np.array(d)
print(f"{os.path.basename(new)} vs {os.path.basename(base)}, {preset} seeds {' '.join(used)} ({len(d)} maps): "
      f"S {100 * np.mean(s_new):.1f} vs {100 * np.mean(s_base):.1f} %, dD {d.mean():+.1f} +- {d.std(ddof=1) / np.sqrt(len(d)):.1f} "
      f"(SE), changed {(abs(d) > 0.5).sum()}, shorter {(d < -0.5).sum()}")
