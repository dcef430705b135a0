"""Endgame summary of scripts/endgame_breakdown.py logs: python scripts/endgame_summary.py LOG..."""
import json, sys
import numpy as np
for f in sys.argv[1:]:
    R = [json.loads(l) for l in open(f) if l.startswith("{")]
    D = np.array([r["D"] for r in R]); Du = np.array([r["D_union"] or r["D"] for r in R])
    tu = np.array([r["t_union"] or r["steps"] for r in R]); st = np.array([r["steps"] for r in R])
    tf = np.array([r["t_first_done"] or r["steps"] for r in R])
    bm = [r["by_merge"] for r in R]
    print(f, "n", len(R), "D", D.mean().round(1), "D at union", Du.mean().round(1), "share after union",
          ((D - Du).sum() / D.sum()).round(3), "steps", st.mean(), "t_union", tu.mean().round(1),
          "first done - union", (tf - tu).mean().round(1), "last by merge", sum(b is True for b in bm), "/", len(bm))
