"""`ir2swarm bench impaired`: does the runtime still finish when every link loses 30 % of its
messages and delays the rest by 2 ticks?

Scenario (issue 9, item 5): `ir2swarm launch` (real processes) on generated hybrid maps (the
default 500x500 preset), 4 robots, the default planner, the same seeds with clean and with impaired
links. Impairments act per radio hop in the comms broker (`ir2swarm.comms.Channel`), so a relayed
message can be lost on any hop; a robot that sees a gap in a teammate's belief deltas asks that
teammate for a resync (a direct query, answered only while the two are connected). Reported per
condition: success rate, steps, the longest robot distance, bytes of deltas; and the recovery's
overhead: resync bytes over all belief-sharing bytes of the impaired runs.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

LAUNCH_TIMEOUT = 600.0  # s per run
CONDITIONS = {"clean": {}, "impaired": {"loss": 0.3, "latency_ticks": 2}}
TARGET_POINTS = 10.0  # success rate within this many points of the clean runs


def _launch(seed: int, comms: dict, out: Path, robots: int, kind: str) -> dict:
    cfg = out.with_suffix(".yaml")
    lines = ["comms:"] + [f"  {k}: {v}" for k, v in comms.items()] if comms else []
    cfg.write_text("\n".join(lines) + "\n")
    cmd = [sys.executable, "-m", "ir2swarm.cli", "launch", "--no-progress", "--robots", str(robots), "--kind", kind,
           "--seed", str(seed), "--out", str(out)] + (["--config", str(cfg)] if comms else [])
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=LAUNCH_TIMEOUT)
    summary_path = out / "summary.json"
    if not summary_path.exists():
        raise RuntimeError(f"launch (seed {seed}, {comms or 'clean'}) wrote no summary ({proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    return json.loads(summary_path.read_text())


def _figures(all_runs: list[dict]) -> dict:
    """Figures over the runs that ran (a launch that never got going, steps None, is an error:
    reported, not counted as an exploration failure)."""
    runs = [r for r in all_runs if r.get("steps") is not None] or [{"success": False, "steps": 0, "robots": [{"distance": 0}],
                                                                     "bytes": {"map_delta": 0, "graph_delta": 0},
                                                                     "messages": {"dropped": 0, "delivered": 0}}]
    ok = [r for r in runs if r["success"]]
    b = [r["bytes"] for r in runs]
    shared = sum(x["map_delta"] + x["graph_delta"] for x in b)
    return {"runs": len(runs), "errors": len(all_runs) - len([r for r in all_runs if r.get("steps") is not None]),
            "success_pct": 100.0 * len(ok) / len(runs),
            "steps_mean": statistics.fmean(r["steps"] for r in runs),
            "distance_max_mean": statistics.fmean(max(x["distance"] for x in r["robots"]) for r in runs),
            "share_bytes": shared, "resync_bytes": sum(x.get("resync", 0) for x in b),
            "resyncs": sum(sum(x.get("resyncs", 0) for x in r["robots"]) for r in runs),
            "steps_all": [r.get("steps") for r in all_runs], "success_all": [r["success"] for r in all_runs],
            "dropped": sum(r["messages"]["dropped"] for r in runs),
            "delivered": sum(r["messages"]["delivered"] for r in runs)}


def run_impaired_bench(json_path: str | None, runs: int = 10, seed: int = 0, robots: int = 4,
                       kind: str = "hybrid") -> dict:
    results: dict = {"scenario": {"runs": runs, "robots": robots, "kind": kind, "seeds": [seed + i for i in range(runs)],
                                  "impaired": CONDITIONS["impaired"]}}
    with tempfile.TemporaryDirectory(prefix="ir2-impaired-") as tmp:
        per: dict[str, list[dict]] = {c: [] for c in CONDITIONS}
        for i in range(runs):
            for cond, comms in CONDITIONS.items():
                s = _launch(seed + i, comms, Path(tmp) / f"{cond}-{i}", robots, kind)
                per[cond].append(s)
                print(f"  seed {seed + i} {cond:8s}: success={s['success']} steps={s['steps']} "
                      f"resyncs={sum(r.get('resyncs', 0) for r in s['robots'])}", file=sys.stderr, flush=True)
    for cond, rs in per.items():
        results[cond] = _figures(rs)
    clean, bad = results["clean"], results["impaired"]
    gap = clean["success_pct"] - bad["success_pct"]
    results["success_gap_points"] = {"value": gap, "target": TARGET_POINTS, "meets_target": gap <= TARGET_POINTS}
    results["recovery_overhead"] = bad["resync_bytes"] / max(1, bad["share_bytes"] + bad["resync_bytes"])
    print(f"{'':10s} {'S %':>6s} {'steps':>7s} {'D max':>8s} {'share KB':>9s} {'resync KB':>9s} {'dropped':>8s}")
    for cond in CONDITIONS:
        f = results[cond]
        print(f"{cond:10s} {f['success_pct']:6.1f} {f['steps_mean']:7.1f} {f['distance_max_mean']:8.1f} "
              f"{f['share_bytes'] / 1e3:9.1f} {f['resync_bytes'] / 1e3:9.1f} {f['dropped']:8d}")
    print(f"success gap {gap:.1f} points (target <= {TARGET_POINTS}); recovery: resync bytes = "
          f"{100 * results['recovery_overhead']:.1f} % of the impaired runs' sharing bytes")
    if json_path:
        Path(json_path).write_text(json.dumps(results, indent=1))
    return results
