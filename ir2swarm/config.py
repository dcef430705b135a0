"""Typed configuration: dataclasses with defaults = the paper preset, loaded strictly from YAML.

A key that does not exist, or a value of the wrong type, is a ConfigError naming the full key
(`sim.sensor_range`), so a typo in a preset never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import yaml


class ConfigError(ValueError):
    """A configuration file or value that does not match the schema."""


@dataclass
class CommsConfig:
    """How robots connect. Paper preset: log-distance path loss with obstacle attenuation."""

    model: Literal["signal", "proximity"] = "signal"
    range: float = 80.0  # proximity model: link if distance <= range (cells)
    p_t: float = -20.0  # transmit power (dBm)
    threshold: float = -70.0  # link if received power >= threshold (dBm)
    pl0: float = 31.0  # path loss at the reference distance (dB)
    d0: float = 35.0  # reference distance (cells)
    gamma: float = 2.0  # free-space path-loss exponent
    gamma_obs: float = 4.0  # through-obstacle path-loss exponent
    loss: float = 0.0  # per-message drop probability
    latency_ticks: int = 0  # delivery delay of every message
    bandwidth_bytes_per_tick: Optional[int] = None  # per directed link; None = unlimited


@dataclass
class SimConfig:
    """The in-process simulator (units: cells, steps)."""

    n_robots: int = 4
    max_steps: int = 196
    sensor_range: int = 80
    done_fraction: float = 0.99  # every robot's own belief must hold this share of free cells


@dataclass
class EvalConfig:
    planner: Literal["nearest", "pursuit", "preplanned", "ir2", "pursuit-oracle"] = "nearest"
    maps: Optional[str] = None  # folder of map files (PNG, ROS YAML, .npy)
    kind: Optional[str] = None  # or a generator kind
    episodes: int = 100
    seed: int = 0
    workers: int = 1


@dataclass
class RuntimeConfig:
    """The Zenoh runtime (`ir2swarm launch`, world_server, robot_agent, comms_broker); seconds."""

    lockstep: bool = True  # a tick waits for every live robot (False: free-run at realtime_hz)
    realtime_hz: float = 5.0  # tick rate when not in lockstep
    tick_timeout: float = 10.0  # longest wait for a robot's answer (or the radio) in one tick
    startup_timeout: float = 60.0  # longest wait for every process to come up
    resend_after: float = 1.0  # re-publish a tick's observation to a robot that has not answered
    # on stop: wait this long before terminate, and again before kill. A clean exit is not hurried
    # by it (the wait ends when the process does); 3 s was too short for six processes tearing
    # down torch, Zenoh and Rerun at once on 2 loaded cores (an ir2 launch counted two robots that
    # had logged "stopped (done)" as failed, exit -15, and returned 1)
    grace: float = 10.0
    max_queue_ticks: int = 10  # broker: drop a message held this long on a down link
    # per-kind byte caps over ir2swarm.wire.DEFAULT_MAX_BYTES, e.g. {share: 4194304}; bigger is rejected
    max_message_bytes: dict[str, int] = field(default_factory=dict)

    # zenoh transport/link/tx/lease: a process whose link stays silent this long is dropped (its
    # liveliness token with it). On loopback a killed process's link closes at once; over a radio
    # the lease bounds how long a dead robot goes unnoticed (zenoh's default is 10 s)
    lease: float = 10.0
    broker_restarts: int = 3  # launch brings a dead comms broker back this many times
    router_timeout: float = 30.0  # a process cut off from the router waits this long for it to come back
    # around our own router outage, a token must stay gone this long (of router connectivity) to
    # count as lost: longer than the clients' reconnections spread (0.5 s retries, runtime.session,
    # plus handshakes on loaded cores; 2 s once took a robot for lost in CI). Processes log the lag.
    liveliness_grace: float = 5.0
    min_tick: float = 0.0  # lockstep: a tick lasts at least this long (watching live; results unchanged)

    def __post_init__(self) -> None:
        from ir2swarm.wire import message_caps

        for name in ("tick_timeout", "startup_timeout", "resend_after", "lease", "router_timeout"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        for name in ("grace", "liveliness_grace", "broker_restarts", "max_queue_ticks", "min_tick"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")

        message_caps(self.max_message_bytes)  # ValueError -> ConfigError naming the kind


@dataclass
class Config:
    sim: SimConfig = field(default_factory=SimConfig)
    comms: CommsConfig = field(default_factory=CommsConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    graph: dict[str, Any] = field(default_factory=dict)  # GraphParams overrides, checked there
    planner: dict[str, Any] = field(default_factory=dict)  # knobs for whichever planner runs, checked there
    # knobs per planner name, over `planner` for that planner only (see planner_params)
    planners: dict[str, dict[str, Any]] = field(default_factory=dict)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)


def planner_params(cfg: Config, name: str) -> dict[str, Any]:
    """The knobs planner `name` runs with: the top-level `planner:` section (whichever planner
    runs), then `planners: {name: ...}` over it, so a preset can tune each baseline on its own."""
    return {**cfg.planner, **cfg.planners.get(name, {})}


def check_planners(sections: dict[str, Any]) -> None:
    """`planners:` names and keys: an unknown planner or knob is a ConfigError naming it."""
    from ir2swarm.planners import REGISTRY, planner_defaults

    names = typing.get_args(typing.get_type_hints(EvalConfig)["planner"])
    for name, knobs in sections.items():
        if name not in names or name not in REGISTRY:
            raise ConfigError(f"planners.{name}: unknown planner (expected one of: {', '.join(sorted(REGISTRY))})")
        if not isinstance(knobs, dict):
            raise ConfigError(f"planners.{name}: expected a mapping, got {type(knobs).__name__}")
        from ir2swarm.planners.base import check_params

        check_params(name, knobs, planner_defaults(name), prefix=f"planners.{name}")


def _check(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _check(arg, value, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{key}: bad value {value!r}")
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(f"{key}: {value!r} is not one of {', '.join(map(repr, choices))}")
        return value
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {type(value).__name__}")
        return dict(value)
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__}")
        (inner,) = typing.get_args(tp) or (Any,)
        return [_check(inner, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported schema type {tp}")


def from_dict(cls: type, data: Any, prefix: str = "") -> Any:
    """Build dataclass `cls` from a mapping, rejecting unknown keys and wrong types."""
    where = prefix or "config"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            raise ConfigError(f"{full}: unknown key (expected one of: {', '.join(sorted(names))})")
        kwargs[key] = _check(hints[key], value, full)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def to_dict(obj: Any) -> dict:
    return dataclasses.asdict(obj)


def read_yaml_mapping(path: str | Path) -> dict:
    """A YAML file's top-level mapping ({} for an empty file); every failure is a ConfigError."""
    p = Path(path)
    try:
        loaded = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config ({exc.strerror or exc})") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})") from exc
    if loaded is not None and not isinstance(loaded, dict):
        raise ConfigError(f"{p}: a config file must hold a mapping at the top level")
    return loaded or {}


def merged(base: dict, over: dict) -> dict:
    """`base` with `over` merged in, mapping by mapping (copies; neither is changed)."""
    out = {k: merged(v, {}) if isinstance(v, dict) else v for k, v in base.items()}
    for k, v in over.items():
        if isinstance(v, dict):
            out[k] = merged(out[k] if isinstance(out.get(k), dict) else {}, v)
        else:
            out[k] = v
    return out


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> Config:
    """The paper preset, updated by a YAML file and then by `overrides` (same nesting)."""
    # merged mapping by mapping: `--checkpoint` sets planners.ir2.checkpoint and keeps the
    # preset's other planners.ir2 knobs
    data = merged(read_yaml_mapping(path) if path is not None else {}, overrides or {})
    try:
        cfg = from_dict(Config, data)
        check_planners(cfg.planners)
        return cfg
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}" if path else str(exc)) from None
