"""The one interface every planner implements, learned or hand-written.

A planner is one robot's decision maker. It sees only what that robot knows (`RobotView`: its own
belief, its last word on each teammate, who it is connected to now), never the ground truth, so
the same object runs in the evaluation harness, in training and inside a `robot_agent` process.
Anything it wants teammates to know travels in two ways, both only over live links:
- `Decision.intent`: a small dict (route, rendezvous agreement) that the simulator passes on with
  the robot's pose, including second hand to robots that were out of range (information hopping);
- `share(peer)` / `receive(sender, payload)`: bulkier planner state such as global-graph deltas.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from ir2swarm.belief import Belief


@dataclass
class RobotView:
    robot_id: int
    n_robots: int
    step: int
    position: np.ndarray  # (x, y) cell
    belief: Belief
    teammates: dict  # id -> ir2swarm.sim.TeammateRecord (position, step, explored_cells, intent)
    connected: list[int]  # teammates in this robot's connected component now (multi-hop)
    distance: float = 0.0  # path length travelled so far (cells)
    sensor_range: float | None = None  # the robot's own lidar range (cells); None = unknown
    # Privileged, for teachers and oracle references only (never set in the runtime): the frontier
    # of the whole team's merged belief, i.e. what is still unexplored by anybody.
    team_frontier: np.ndarray | None = None

    def teammate_age(self, k: int) -> int:
        rec = self.teammates.get(k)
        return self.step - rec.step if rec is not None else self.step


@dataclass
class Decision:
    target: Optional[tuple[int, int]]  # next waypoint (x, y); None = stay
    intent: dict = field(default_factory=dict)


class Planner(ABC):
    """Base class: subclasses implement `decide`; sharing hooks default to nothing."""

    name = "planner"
    privileged = False  # True: reads RobotView.team_frontier (a teacher, not a fair baseline)

    def __init__(self, robot_id: int, n_robots: int, map_shape: tuple[int, int], params: dict | None = None,
                 rng: np.random.Generator | None = None, graph: dict | None = None):
        self.robot_id = robot_id
        self.n_robots = n_robots
        self.map_shape = map_shape
        self.params = dict(params or {})
        self.rng = rng or np.random.default_rng(robot_id)
        self.graph_overrides = dict(graph or {})  # GraphParams overrides from the config

    @abstractmethod
    def decide(self, view: RobotView) -> Decision: ...

    def share(self, peer: int) -> Any:
        """Payload for a connected teammate (None = nothing to send)."""
        return None

    def receive(self, sender: int, payload: Any) -> None:
        """Fold in what a connected teammate shared."""

    def forget(self, peer: int) -> None:
        """What we sent `peer` may not have arrived (its process restarted, the radio was down):
        the next `share(peer)` starts from scratch."""


def check_params(name: str, params: dict, defaults: dict, prefix: str = "planner") -> dict:
    """Planner knobs from a config: unknown keys and wrong types are errors naming the key
    (`prefix.key`: the config section they came from)."""
    from ir2swarm.config import ConfigError

    out = dict(defaults)
    for key, value in params.items():
        if key not in defaults:
            raise ConfigError(f"{prefix}.{key}: unknown key for planner '{name}' (expected one of: {', '.join(sorted(defaults))})")
        want = type(defaults[key])
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise ConfigError(f"{prefix}.{key}: expected {want.__name__}, got {value!r}")
        out[key] = value
    return out
