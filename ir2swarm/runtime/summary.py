"""summary.json of a launch, from the reports each process wrote into RUN_DIR."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path


def _read(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def build_summary(run_dir: Path, run_id: str, children: dict, reason: str, wall_s: float,
                  broker_restarts: int = 0) -> dict:
    world = _read(run_dir / "world.json")
    broker = _read(run_dir / "broker.json")
    robots_out = []
    rejected = int(broker.get("rejected", 0)) + int(world.get("rejected", 0))
    by_reason = Counter(broker.get("rejected_by_reason", {})) + Counter(world.get("rejected_by_reason", {}))
    bytes_ = {"map_delta": 0, "graph_delta": 0, "full_map_equivalent": 0, "resync": 0}
    for r in world.get("robots", []):
        k = r["id"]
        agent = _read(run_dir / f"robot-{k}.json")
        for key in bytes_:
            bytes_[key] += int(agent.get(key if key != "resync" else "resync_bytes", 0))
        rejected += int(agent.get("rejected", 0))
        by_reason += Counter(agent.get("rejected_by_reason", {}))
        robots_out.append({"id": k, "pid": children.get(f"robot-{k}", {}).get("pid"), "distance": r["distance"],
                           "explored": r["explored"], "status": r["status"],
                           "explored_self": r.get("explored_self"), "plan_ms": agent.get("plan_ms_median"),
                           "resyncs": agent.get("resyncs", 0), "lost_tick": r.get("lost_tick"),
                           "rejoined_tick": r.get("rejoined_tick"),
                           "ticks_without_broker": agent.get("ticks_without_broker", 0),
                           "shares_lost_with_broker": agent.get("shares_lost_with_broker", 0)})
    return {
        "run": run_id,
        "reason": reason,
        "success": bool(world.get("success", False)),
        "steps": world.get("steps"),
        "map": world.get("map"),
        "seed": world.get("seed"),
        "wall_s": round(wall_s, 2),
        "tick_ms_median": world.get("tick_ms_median"),
        "tick_ms_mean": world.get("tick_ms_mean"),
        "robots": robots_out,
        "processes": {name: info["pid"] for name, info in children.items()},
        "exit_codes": {name: info["exitcode"] for name, info in children.items()},
        "messages": {"sent": broker.get("sent", 0), "delivered": broker.get("delivered", 0),
                     "dropped": broker.get("dropped", 0), "relayed": broker.get("relayed", 0), "rejected": rejected,
                     # every process's rejected messages by reason (wire.REASONS); never applied
                     "rejected_by_reason": dict(sorted(by_reason.items()))},
        "bytes": bytes_,
        # comms broker faults: [tick down, tick back] as the world saw them; shares a robot held back
        # while it was down are not lost (the next delta carries them), messages in flight were
        "broker": {"restarts": broker_restarts, "outages": world.get("broker_outages", []),
                   "first_tick": broker.get("first_tick")},
    }
