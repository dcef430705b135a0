"""Paired D differences on shared maps: python scripts/paired_eval.py NEW.json BASE.json... (first len(NEW) maps)."""
import json, sys, numpy as np
new = json.load(open(sys.argv[1]))["episodes"]
print(sys.argv[1], len(new), "S", np.mean([e["success"] for e in new]) * 100, "D", np.mean([e["distance_max"] for e in new]).round(1))
for b in sys.argv[2:]:
    base = {e["map"]: e for e in json.load(open(b))["episodes"]}
    pairs = [(e["distance_max"], base[e["map"]]["distance_max"]) for e in new if e["map"] in base]
    d = np.array([a - c for a, c in pairs])
    print(f"  vs {b}: n {len(d)} base D {np.mean([c for _, c in pairs]):.1f} dD {d.mean():+.1f} SE {d.std(ddof=1) / np.sqrt(len(d)):.1f} shorter on {(d < 0).sum()}")
