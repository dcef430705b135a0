"""An eval of a rule that acts only once a robot has been alone MIN steps, run on the episodes
that need it (session 34).

Usage: python scripts/subset_eval.py CONFIG PLANNER BASE.json MIN OUT.json [CHECK]

Episodes are deterministic per (seed, index), and a rule that fires only after a robot has been
without any link for MIN decisions cannot change an episode whose longest such time (`alone_max`
in BASE, run with the same code but the rule off) stays below MIN. So only the episodes of BASE
with alone_max >= MIN are run again with CONFIG; the rest are copied from BASE. CHECK (default 2)
of the copied episodes are run too and must match BASE exactly, or the script stops: a guard
against a rule that acts earlier than it claims. OUT is an eval JSON like `ir2swarm eval --json`
writes (with "subset" listing the rerun indices), so `pooled_pairs.py` reads it."""
import copy
import json
import sys

from ir2swarm.config import load_config
from ir2swarm.eval.episode import run_episode
from ir2swarm.eval.harness import episode_seed, summarize
from ir2swarm.maps import generate

config, planner, base_file, min_alone, out = sys.argv[1:6]
check = int(sys.argv[6]) if len(sys.argv) > 6 else 2
cfg = load_config(config)
base = json.load(open(base_file))
seed = base["config"]["eval"]["seed"]
min_alone = int(min_alone)


def rerun(e: dict) -> dict:
    es = episode_seed(seed, e["index"])
    assert es == e["seed"], f"episode {e['index']}: seed {es} is not BASE's {e['seed']}"
    r = run_episode(generate(cfg.eval.kind, es), planner, cfg, es)
    r["index"] = e["index"]
    return r


copied = [e for e in base["episodes"] if e["alone_max"] < min_alone]
for e in copied[:check]:
    r = rerun(e)
    same = (r["distance_max"], r["steps"], r["success"]) == (e["distance_max"], e["steps"], e["success"])
    if not same:
        sys.exit(f"episode {e['index']} changed below MIN alone: {r['distance_max']} vs {e['distance_max']}")
episodes, redo = [], []
for e in base["episodes"]:
    if e["alone_max"] >= min_alone:
        r = rerun(e)
        redo.append(e["index"])
        print(json.dumps({"index": e["index"], "D": r["distance_max"], "base": e["distance_max"],
                          "success": r["success"]}), flush=True)
        episodes.append(r)
    else:
        episodes.append(copy.deepcopy(e))
json.dump({"planner": planner, "config": {"file": config, "base": base_file, "min_alone": min_alone},
           "interrupted": False, "episodes_planned": len(episodes), "subset": redo,
           "summary": summarize(episodes), "episodes": episodes}, open(out, "w"))
print(f"{len(redo)} of {len(episodes)} episodes rerun", flush=True)
