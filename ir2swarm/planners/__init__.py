"""Planners behind one interface (`ir2swarm.planners.base.Planner`), looked up by name."""

from __future__ import annotations

import importlib

import numpy as np

from ir2swarm.planners.base import Decision, Planner, RobotView

# name -> "module:Class"; imported on demand so a planner's heavy dependencies load only when used
REGISTRY = {
    "nearest": "ir2swarm.planners.nearest:NearestFrontierPlanner",
    "pursuit": "ir2swarm.planners.pursuit:PursuitPlanner",
    "pursuit-oracle": "ir2swarm.planners.oracle:OraclePursuitPlanner",  # privileged teacher
    "preplanned": "ir2swarm.planners.preplanned:PreplannedPlanner",
    "ir2": "ir2swarm.planners.ir2:IR2Planner",
}
# planners that read privileged inputs (the team's merged map): teachers and references for the
# simulator only; a robot (runtime, hardware) cannot run them
PRIVILEGED = frozenset({"pursuit-oracle"})
ROBOT_PLANNERS = {name: path for name, path in REGISTRY.items() if name not in PRIVILEGED}


def check_robot_planner(name: str, key: str = "--planner") -> None:
    """A ConfigError naming `key` unless a robot can run planner `name` (registered, not privileged)."""
    from ir2swarm.config import ConfigError

    if name in PRIVILEGED:
        raise ConfigError(f"{key}: {name!r} reads the whole team's merged map, which no robot has: it is a "
                          f"training teacher and evaluation reference (ir2swarm train / eval) only")
    if name not in ROBOT_PLANNERS:
        raise ConfigError(f"{key}: unknown planner {name!r} (available: {', '.join(sorted(ROBOT_PLANNERS))})")


def planner_class(name: str) -> type[Planner]:
    if name not in REGISTRY:
        from ir2swarm.config import ConfigError

        raise ConfigError(f"planner: unknown planner {name!r} (available: {', '.join(sorted(REGISTRY))})")
    module, cls = REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), cls)


def planner_defaults(name: str) -> dict:
    """Every knob planner `name` accepts, with its default (its module's DEFAULTS)."""
    import sys

    return dict(getattr(sys.modules[planner_class(name).__module__], "DEFAULTS", {}))


def make_planner(name: str, robot_id: int, n_robots: int, map_shape, params: dict | None = None,
                 rng: np.random.Generator | None = None, graph: dict | None = None) -> Planner:
    return planner_class(name)(robot_id, n_robots, map_shape, params or {}, rng, graph=graph or {})


__all__ = ["Decision", "Planner", "RobotView", "REGISTRY", "PRIVILEGED", "ROBOT_PLANNERS", "check_robot_planner", "make_planner", "planner_class", "planner_defaults"]
