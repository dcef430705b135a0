"""Training configuration (`configs/train-*.yaml`), loaded strictly like every other config.

Defaults are the authors' SAC figures where the paper or their code gives one; what the CPU budget
made us change is set in the YAML presets, with the reason beside it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from ir2swarm.config import Config, ConfigError, from_dict, merged, read_yaml_mapping
from ir2swarm.maps.generate import KINDS
from ir2swarm.train.reward import RewardConfig


@dataclass
class MapsConfig:
    kinds: list[str] = field(default_factory=lambda: ["simple", "corridor"])
    folder: Optional[str] = None  # --maps DIR: PNGs mixed in (e.g. ../shared/maps/ir2-train/corridor)
    folder_share: float = 0.5  # share of episodes drawn from the folder when one is given
    robots: list[int] = field(default_factory=lambda: [3, 5])  # inclusive range
    max_steps: int = 196


@dataclass
class BCConfig:
    """Warm start: behaviour cloning from a teacher planner, DAgger-style (Ross et al. 2011)."""

    teacher: str = "pursuit"
    episodes: int = 200  # episodes of this phase (0 = skip it)
    beta_start: float = 1.0  # chance the teacher drives a robot's step (first episode) ...
    beta_end: float = 0.0  # ... falling linearly to this at the end of the phase
    lr: float = 3e-4
    batch: int = 64
    micro_batch: int = 16  # as SACConfig.micro_batch
    updates_per_episode: int = 40
    dataset: int = 60000  # most recent (observation, teacher slot) pairs kept
    # Best-of-N episodes instead of DAgger (see ir2swarm.train.rollout, mode "select"): the
    # candidates played on each map, e.g. [teacher, greedy, "sample:0.5"]; [] = DAgger
    select: list[str] = field(default_factory=list)
    # "best": clone the best candidate's episode (the teacher's own where it won: no relabelling);
    # "improve": DAgger on the greedy candidate's episode (teacher labels), plus the moves of a
    # sampled candidate that beat both the teacher and the greedy student (needs both candidates)
    select_rule: str = "best"
    # Train only the input layer's columns from this index on, the rest of the network frozen
    # (None = everything): fits a new input (claim_lower, 11) to a model trained without it and
    # moves nothing that model learnt (whole-network DAgger from the soup drifted, session 18)
    train_inputs_from: Optional[int] = None
    # Policy improvement by branch rollouts instead of DAgger (mode "branch", on when
    # branch_states > 0; no teacher needed): in the student's greedy episode, `branch_states`
    # decisions drawn at random are re-played from a copy of the simulator with each of the
    # `branch_slots` next most likely slots, everyone greedy after; the slot whose episode scores
    # best (success, then the least D) is that decision's label. The greedy slot keeps it unless an
    # alternative saves more than `branch_margin` cells of D.
    branch_states: int = 0
    branch_alone: int = 0  # draw only decisions of a robot out of contact for >= this many steps
    branch_slots: int = 1
    branch_margin: float = 0.0
    branch_anchor: int = 0  # other decisions of the greedy episode kept with the greedy slot as label
    # DAgger weighted toward the decisions that start a long split (session 31): each of the
    # `split_window` decisions before a robot loses its last link for `split_long`+ steps (found
    # after the episode) enters the dataset `split_weight` times (0 = off). `label_elsewhere:
    # student` labels the other decisions with the student's own greedy slot, so that only the
    # split states pull the policy. Tried in stage 2-splits and not kept: the whole network drifted,
    # and pursuit's moves there shorten those episodes no more than random moves do
    # (`scripts/split_override.py --random`; "Session 31" in models/HISTORY.md)
    split_long: int = 100
    split_window: int = 10
    split_weight: int = 0
    label_elsewhere: str = "teacher"  # or "student"


@dataclass
class SACConfig:
    """Discrete SAC (Christodoulou 2019) with twin Q and automatic entropy tuning."""

    episodes: int = 0  # episodes of this phase after BC (0 = skip it)
    gamma: float = 0.995
    replay: int = 10000
    learning_starts: int = 2000
    batch: int = 128
    lr: float = 1e-5
    # the critics' own rate (None = lr): critics that start from scratch under a warm-started
    # policy need to fit faster than the policy may move
    critic_lr: Optional[float] = None
    alpha_lr: float = 1e-4
    target_entropy_scale: float = 0.05  # target entropy = scale * ln(K)
    init_log_alpha: float = -2.0  # stage 1; the authors use -6 in stage 2
    updates_per_episode: int = 8
    target_copy_every: int = 64  # hard target update, in gradient steps
    policy_clip: float = 5.0
    critic_clip: float = 2000.0
    critic_warmup: int = 0  # gradient steps that train only the critics (after a BC warm start)
    bc_weight: float = 0.0  # keeps the policy near the teacher's choice while the critics are young
    # what the critics regress onto during `critic_warmup`: "td" (the soft TD target, bootstrapped
    # from young target critics) or "mc" (each transition's discounted return to the end of its
    # robot's episode, stored by the rollout): critics that predict the warm-started policy's
    # returns before it moves, instead of chasing their own targets (session 19: the q loss swung
    # 0.6-145 after 300 TD warm-up steps)
    warmup_target: str = "td"
    # weight of KL(policy || anchor) in the policy loss, the anchor being the policy as it was when
    # its first SAC step came (the warm start): lets the critics improve on the warm start without
    # pulling it toward the teacher as `bc_weight` does
    kl_weight: float = 0.0
    # conservative critics (CQL(H), Kumar et al. 2020, discrete form): adds this weight times
    # logsumexp_a' Q(s, a') - Q(s, a) to each critic's loss, pressing down the slots the replay
    # never took. Session 24: the plain critics' own argmax agreed with the warm-started policy on
    # 8 % of decisions and, followed greedily, failed 3 of 6 hybrid episodes (extrapolation to
    # untried slots), so a policy step toward them moved it the wrong way
    cql_weight: float = 0.0
    # the policy (and alpha) step on every policy_every-th update past the warm-up, the critics on
    # every one (delayed policy updates, as TD3): the critics keep ahead of the policy they steer.
    # Session 24: the critics of a run whose policy moved from its 200th update, followed
    # greedily, failed 3 of 6 probe maps; critics trained under a fixed policy failed 0 of 6 after
    # 840 updates, 2 of 6 after 1032 and 4 of 12 after 1480 (`scripts/critic_probe.py`)
    policy_every: int = 1
    # an update runs the batch in pieces of this many transitions of similar node counts (0 = one
    # piece): the same gradient, but each piece padded to its own largest graph, not the batch's
    micro_batch: int = 16


@dataclass
class ValidationConfig:
    kind: str = "hybrid"
    episodes: int = 6
    seed: int = 900001  # its own stream: disjoint from training and evaluation seeds
    robots: int = 4
    max_steps: int = 196
    every_minutes: float = 10.0
    # keep the model of every validation as OUT/model-epN.pt (N = episodes trained), so a snapshot
    # can be chosen afterwards on held-out maps: the validation set is too small to choose by
    snapshots: bool = False


@dataclass
class TrainConfig:
    stage: int = 1
    network: str = "small"
    init_from: Optional[str] = None  # stage 2: stage 1's checkpoint (weights only)
    # SAC critics (and their targets) from another run's checkpoint, e.g. critics already fitted to
    # the returns of the policy `init_from` names, so a new run need not warm them up from scratch
    init_critics_from: Optional[str] = None
    out: str = "models/train/stage1"  # checkpoint.pt, log.csv, curve.png (commit them)
    seed: int = 1
    workers: Optional[int] = None  # Ray rollout actors; None = one per core; 0 = roll out in the driver process
    map_surplus: bool = True  # False = the ablation: feature zeroed and no r_s reward
    checkpoint_minutes: float = 3.0
    # also keep the BC dataset and SAC replay (OUT/buffers.npz, git-ignored), so --resume samples
    # from what the stopped run held; without the file a resumed run starts them empty
    checkpoint_buffers: bool = True
    maps: MapsConfig = field(default_factory=MapsConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    env: dict[str, Any] = field(default_factory=dict)  # the usual Config (sim/comms/graph/planner)
    # per generated map kind, Config sections over `env` for that kind's episodes, so each kind
    # trains as its preset evaluates it (e.g. corridor: {planner: {split_radius: 70}})
    env_by_kind: dict[str, dict[str, Any]] = field(default_factory=dict)

    def env_config(self, max_steps: int | None = None, kind: str | None = None) -> Config:
        data = merged(self.env, self.env_by_kind.get(kind, {}) if kind is not None else {})
        data.setdefault("sim", {})
        if max_steps is not None:
            data["sim"]["max_steps"] = max_steps
        return from_dict(Config, data, "env")


def load_train_config(path: str | Path | None, overrides: dict | None = None) -> TrainConfig:
    """The YAML file updated by `overrides`, mapping by mapping as `load_config` does ({"bc": {"lr":
    1e-3}} changes that key and keeps the file's other bc keys)."""
    data = merged(read_yaml_mapping(path) if path is not None else {}, overrides or {})
    try:
        cfg = from_dict(TrainConfig, data)
        # the nested simulator configs are checked now, not an hour into training
        _check_planners(cfg, cfg.env_config())
        for how in cfg.bc.select:
            if parse_candidate(how)[0] == "teacher" and not cfg.bc.teacher:
                raise ConfigError("bc.select: a teacher candidate needs bc.teacher")
        b = cfg.bc
        if b.episodes > 0 and not b.teacher and b.branch_states <= 0:
            raise ConfigError("bc.episodes: behaviour cloning needs bc.teacher (or bc.branch_states > 0)")
        if b.branch_states < 0 or b.branch_alone < 0 or b.branch_anchor < 0 or b.branch_margin < 0:
            raise ConfigError("bc.branch_states, branch_alone, branch_anchor, branch_margin: must be >= 0")
        if b.branch_states > 0 and b.branch_slots < 1:
            raise ConfigError(f"bc.branch_slots: must be >= 1, got {b.branch_slots}")
        if b.branch_states > 0 and b.select:
            raise ConfigError("bc.branch_states and bc.select: choose one way of labelling")
        if b.split_weight < 0 or b.split_long < 1 or b.split_window < 1:
            raise ConfigError("bc.split_weight must be >= 0; bc.split_long, split_window >= 1")
        if b.label_elsewhere not in ("teacher", "student"):
            raise ConfigError(f"bc.label_elsewhere: expected teacher or student, got {b.label_elsewhere!r}")
        if b.label_elsewhere == "student" and b.split_weight == 0:
            raise ConfigError("bc.label_elsewhere student: needs bc.split_weight > 0 (else no label is the teacher's)")
        if cfg.sac.warmup_target not in ("td", "mc"):
            raise ConfigError(f"sac.warmup_target: expected td or mc, got {cfg.sac.warmup_target!r}")
        if cfg.sac.kl_weight < 0:
            raise ConfigError(f"sac.kl_weight: must be >= 0, got {cfg.sac.kl_weight}")
        if cfg.sac.policy_every < 1:
            raise ConfigError(f"sac.policy_every: must be >= 1, got {cfg.sac.policy_every}")
        if cfg.sac.cql_weight < 0:
            raise ConfigError(f"sac.cql_weight: must be >= 0, got {cfg.sac.cql_weight}")
        if cfg.bc.select_rule not in ("best", "improve"):
            raise ConfigError(f"bc.select_rule: expected best or improve, got {cfg.bc.select_rule!r}")
        if cfg.bc.select_rule == "improve" and not {"teacher", "greedy"} <= set(cfg.bc.select):
            raise ConfigError("bc.select_rule improve: bc.select needs a teacher and a greedy candidate")
        for kind, section in cfg.env_by_kind.items():
            if kind not in KINDS:
                raise ConfigError(f"env_by_kind.{kind}: unknown map kind (expected one of: {', '.join(KINDS)})")
            if not isinstance(section, dict):
                raise ConfigError(f"env_by_kind.{kind}: expected a mapping, got {type(section).__name__}")
            try:
                _check_planners(cfg, cfg.env_config(kind=kind))
            except ConfigError as exc:
                raise ConfigError(f"env_by_kind.{kind}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}" if path else str(exc)) from None
    if cfg.workers is None:
        cfg.workers = os.cpu_count() or 1
    if cfg.workers < 0:
        raise ConfigError(f"workers: must be >= 0, got {cfg.workers}")
    lo, hi = cfg.maps.robots if len(cfg.maps.robots) == 2 else (0, -1)
    if not 1 <= lo <= hi:
        raise ConfigError(f"maps.robots: need [min, max] with 1 <= min <= max, got {cfg.maps.robots}")
    return cfg


def parse_candidate(how: str) -> tuple[str, float]:
    """"teacher" / "greedy" / "sample:T" -> (driver, temperature)."""
    if how in ("teacher", "greedy"):
        return how, 0.0
    name, _, t = how.partition(":")
    try:
        temperature = float(t)
    except ValueError:
        temperature = -1.0
    if name != "sample" or not temperature > 0:
        raise ConfigError(f"bc.select: {how!r} is not teacher, greedy or sample:T with T > 0")
    return "student", temperature


def _check_planners(cfg: TrainConfig, env: Config) -> None:
    """The `planners:` sections, and the knobs the students (ir2) and the teacher would be built
    with: a ConfigError naming a bad key."""
    from ir2swarm.config import check_planners, planner_params
    from ir2swarm.planners import planner_defaults
    from ir2swarm.planners.base import check_params

    check_planners(env.planners)  # as load_config does for an eval config
    for name in {"ir2", cfg.bc.teacher} - {None, ""}:
        check_params(name, planner_params(env, name), planner_defaults(name), prefix="env.planner")
