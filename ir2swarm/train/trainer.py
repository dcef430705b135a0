"""The training loop: rollouts on Ray actors, the learner in the driver, checkpoints that span sessions.

Phases of one stage: `bc` (behaviour cloning from the teacher with DAgger relabelling, beta falling
from beta_start to beta_end) for `bc.episodes`, then `sac` for `sac.episodes`. Episode i of a stage
draws its map, robot count and seed from (seed, stage, i) alone, so a resumed run continues the
same stream. Every `checkpoint_minutes` the learner writes `OUT/checkpoint.pt` (networks,
optimisers, entropy temperature, counters, RNG states, config, code version, buffer sizes) and
`OUT/model.pt` (the policy alone, the format `--planner ir2` loads); every finished episode appends
a row to `OUT/log.csv`; `OUT/curve.png` is redrawn at each checkpoint. The buffers themselves are
not saved (they would not fit the repository): a resumed run refills them from fresh rollouts.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ir2swarm.config import ConfigError
from ir2swarm.eval.harness import episode_seed
from ir2swarm.maps import load_map_folder
from ir2swarm.policy import PolicyNet, load_model, net_config, save_model
from ir2swarm.train.buffers import BufferFileError, load_buffers, save_buffers
from ir2swarm.train.config import TrainConfig
from ir2swarm.train.rollout import Rollouts
from ir2swarm.train.sac import BCLearner, SACLearner, SampleBuffer

CHECKPOINT_FORMAT = 1
LOG_FIELDS = ["wall_s", "stage", "phase", "episode", "updates", "map", "n_robots", "return", "success", "steps",
              "distance_max", "beta", "teacher_agreement", "bc_loss", "bc_acc", "q_loss", "pi_loss", "alpha",
              "entropy", "val_success", "val_distance", "teacher_val_distance", "winner",
              "relabelled", "cql_gap", "split_samples"]
_TRAIN_TAG = 0x1C2  # first word of every training seed: a stream of its own


def widen_inputs(source: dict, target: dict) -> dict:
    """`source` weights for a network that reads more input columns than they were trained on: the
    new columns of the input embedding start at zero, so the widened network scores every state
    exactly as the source did until training moves them (other shapes must match)."""
    out = dict(source)
    for key, w in source.items():
        want = target[key].shape if key in target else w.shape  # unknown keys: load_state_dict names them
        if w.shape != want and key.endswith("embed.weight") and w.shape[0] == want[0] and w.shape[1] < want[1]:
            out[key] = torch.cat([w, torch.zeros(want[0], want[1] - w.shape[1], dtype=w.dtype)], dim=1)
    return out


def code_version() -> str:
    try:
        root = Path(__file__).resolve().parents[2]
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return (rev or "unknown") + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


_EVAL_SEEDS: set[int] | None = None


def evaluation_seeds() -> set[int]:
    """Seeds `ir2swarm eval --seed S` gives its first 1000 episodes, for S in 0..9 (the tables')."""
    global _EVAL_SEEDS
    if _EVAL_SEEDS is None:
        _EVAL_SEEDS = {episode_seed(s, i) for s in range(10) for i in range(1000)}
    return _EVAL_SEEDS


def episode_spec(cfg: TrainConfig, index: int, folder_files: list[Path] | None) -> dict:
    """Map, robot count and seed of training episode `index` of this stage (never an eval seed)."""
    ss = np.random.SeedSequence([_TRAIN_TAG, cfg.stage, cfg.seed, index])
    rng = np.random.default_rng(ss)
    seed = int(ss.generate_state(1)[0])
    while seed in evaluation_seeds():
        seed = int(rng.integers(2**32))
    lo, hi = cfg.maps.robots
    spec = {"index": index, "seed": seed, "n_robots": int(rng.integers(lo, hi + 1)), "max_steps": cfg.maps.max_steps}
    if folder_files and rng.random() < cfg.maps.folder_share:
        spec["path"] = str(folder_files[int(rng.integers(len(folder_files)))])
    else:
        spec["kind"] = cfg.maps.kinds[int(rng.integers(len(cfg.maps.kinds)))]
        spec["map_seed"] = seed
    return spec


def validation_specs(cfg: TrainConfig) -> list[dict]:
    v = cfg.validation
    return [{"index": i, "mode": "greedy", "kind": v.kind, "map_seed": episode_seed(v.seed, i),
             "seed": episode_seed(v.seed, i), "n_robots": v.robots, "max_steps": v.max_steps} for i in range(v.episodes)]


class RolloutPool:
    """`workers` Ray actors (or the driver itself when workers == 0), one episode in flight each."""

    def __init__(self, cfg: TrainConfig, ray_address: str | None):
        self.cfg_dict = dataclasses.asdict(cfg)
        self.ray = None
        if cfg.workers > 0:
            import ray

            if not ray.is_initialized():
                ray.init(address=ray_address, num_cpus=None if ray_address else cfg.workers + 1,
                         include_dashboard=False, log_to_driver=False, configure_logging=False)
            self.ray = ray
            actor = ray.remote(num_cpus=1)(Rollouts)
            self.actors = [actor.remote(self.cfg_dict, i) for i in range(cfg.workers)]
            self.idle = list(self.actors)
            self.inflight: dict = {}
        else:
            self.local = Rollouts(self.cfg_dict, 0)
            self.queue: list = []
        self.weights = None

    def set_weights(self, policy: PolicyNet) -> None:
        state = {k: v.detach().clone() for k, v in policy.state_dict().items()}
        self.weights = self.ray.put(state) if self.ray else state  # one put per sync, shared by every actor

    @property
    def free(self) -> bool:
        return bool(self.idle) if self.ray else not self.queue

    def submit(self, spec: dict) -> None:
        if self.ray:
            actor = self.idle.pop()
            self.inflight[actor.run.remote(spec, self.weights)] = actor
        else:
            self.queue.append((spec, self.weights))

    def wait(self, timeout: float | None = None) -> list[dict]:
        if not self.ray:
            done = [self.local.run(s, w) for s, w in self.queue]
            self.queue = []
            return done
        if not self.inflight:
            return []
        ready, _ = self.ray.wait(list(self.inflight), num_returns=1, timeout=timeout)
        out = []
        for ref in ready:
            self.idle.append(self.inflight.pop(ref))
            out.append(self.ray.get(ref))
        return out

    def run_all(self, specs: list[dict]) -> list[dict]:
        results = []
        pending = list(specs)
        while pending or (self.ray and self.inflight) or (not self.ray and self.queue):
            while pending and self.free:
                self.submit(pending.pop(0))
            results.extend(self.wait())
        return sorted(results, key=lambda r: r["spec"]["index"])

    def close(self) -> None:
        if self.ray:
            for a in self.actors:
                self.ray.kill(a)


class Trainer:
    def __init__(self, cfg: TrainConfig, resume: bool = False, ray_address: str | None = None,
                 progress: bool = True, max_minutes: float | None = None):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.progress = progress
        self.max_minutes = max_minutes
        self.ray_address = ray_address or os.environ.get("RAY_ADDRESS")
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng([_TRAIN_TAG, cfg.stage, cfg.seed])
        self.policy = PolicyNet(net_config(cfg.network))
        try:
            self.bc = BCLearner(self.policy, cfg.bc)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.sac = SACLearner(self.policy, cfg.sac, self.policy_slots())
        self.dataset = SampleBuffer(cfg.bc.dataset)
        self.replay = SampleBuffer(cfg.sac.replay)
        self.episode = 0
        self.updates = 0
        self.wall_offset = 0.0
        self.val_reference: dict | None = None
        self.last_val: dict = {}
        self.folder_files = load_map_folder(cfg.maps.folder) if cfg.maps.folder else None
        ckpt = self.out / "checkpoint.pt"
        if resume:
            self.load(ckpt)
        else:
            if ckpt.exists():
                raise ConfigError(f"{ckpt} exists: pass --resume to continue it, or choose another `out`")
            if cfg.init_from:
                self.init_weights(cfg.init_from)
            if cfg.init_critics_from:
                self.init_critics(cfg.init_critics_from)
            with open(self.out / "log.csv", "w", newline="") as f:
                csv.writer(f).writerow(LOG_FIELDS)

    def policy_slots(self) -> int:
        from ir2swarm.graph import GraphParams

        return GraphParams().k_neighbors

    # -- weights -------------------------------------------------------------------------------
    def init_weights(self, path: str) -> None:
        data = torch.load(path, map_location="cpu", weights_only=False)
        if isinstance(data, dict) and "ensemble" in data:
            raise ConfigError(f"init_from: {path} is an ensemble (inference only); start from one of its members")
        if "policy" in data and "format" in data and "critic" not in data.get("sac", {}):
            policy, _ = load_model(path)
            self.policy.load_state_dict(widen_inputs(policy.state_dict(), self.policy.state_dict()))
        else:
            self.policy.load_state_dict(widen_inputs(data["policy"], self.policy.state_dict()))
            if "sac" in data and "critic" in data["sac"]:
                self.load_critics(data["sac"])

    def init_critics(self, path: str) -> None:
        data = torch.load(path, map_location="cpu", weights_only=False)
        critics = data.get("sac", {}) if isinstance(data, dict) else {}
        if "critic" not in critics or "target" not in critics:
            raise ConfigError(f"init_critics_from: {path} holds no SAC critics (a training checkpoint.pt does)")
        self.load_critics(critics)

    def load_critics(self, sac_state: dict) -> None:
        """The twin critics and their targets from a checkpoint's `sac` entry (widened as the policy)."""
        critic = self.sac.critic.state_dict()
        self.sac.critic.load_state_dict(widen_inputs(sac_state["critic"], critic))
        self.sac.target.load_state_dict(widen_inputs(sac_state["target"], critic))

    def state(self) -> dict:
        return {"format": CHECKPOINT_FORMAT, "config": dataclasses.asdict(self.cfg), "code_version": code_version(),
                "policy": self.policy.state_dict(), "net": self.policy.cfg.to_dict(), "bc": self.bc.state_dict(),
                "sac": self.sac.state_dict(), "episode": self.episode, "updates": self.updates,
                "wall_s": self.wall(), "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                "buffers": {"dataset": {"size": len(self.dataset), "added": self.dataset.added},
                            "replay": {"size": len(self.replay), "added": self.replay.added}},
                "val_reference": self.val_reference, "last_val": self.last_val}

    def buffer_stamp(self) -> dict[str, int]:
        return {"episode": self.episode, "updates": self.updates, "dataset": self.dataset.added,
                "replay": self.replay.added}

    def save(self) -> None:
        if self.cfg.checkpoint_buffers:  # first, so a checkpoint never names buffers not yet written
            try:
                save_buffers(self.out / "buffers.npz", {"dataset": self.dataset, "replay": self.replay},
                             self.buffer_stamp())
            except OSError as exc:  # e.g. a full disk: keep the checkpoint; a resume refills the buffers
                sys.stderr.write(f"\n(training buffers not saved: {exc})\n")
        ckpt = self.out / "checkpoint.pt"
        tmp = ckpt.with_suffix(".tmp")
        torch.save(self.state(), tmp)
        os.replace(tmp, ckpt)
        save_model(self.out / "model.pt", self.policy, self.model_meta())
        self.plot()

    def model_meta(self) -> dict:
        return {"stage": self.cfg.stage, "episodes": self.episode, "updates": self.updates,
                "wall_s": round(self.wall(), 1), "code_version": code_version(), "network": self.cfg.network,
                "map_surplus": self.cfg.map_surplus, "out": str(self.out)}

    def load(self, ckpt: Path) -> None:
        if not ckpt.exists():
            raise ConfigError(f"{ckpt}: no checkpoint to resume")
        data = torch.load(ckpt, map_location="cpu", weights_only=False)
        if data.get("format") != CHECKPOINT_FORMAT:
            raise ConfigError(f"{ckpt}: checkpoint format {data.get('format')} (this code reads {CHECKPOINT_FORMAT})")
        if data["net"] != self.policy.cfg.to_dict():
            raise ConfigError(f"{ckpt}: network {data['net']} differs from the config's {self.cfg.network!r}")
        self.policy.load_state_dict(data["policy"])
        self.bc.load_state_dict(data["bc"])
        self.sac.load_state_dict(data["sac"])
        self.episode, self.updates = int(data["episode"]), int(data["updates"])
        self.wall_offset = float(data["wall_s"])
        self.rng.bit_generator.state = data["rng"]
        torch.set_rng_state(data["torch_rng"])
        self.dataset.added = data["buffers"]["dataset"]["added"]
        self.replay.added = data["buffers"]["replay"]["added"]
        self.val_reference = data.get("val_reference")
        self.last_val = data.get("last_val") or {}
        if self.cfg.checkpoint_buffers:
            self.load_buffers()
        self.trim_log()

    def load_buffers(self) -> None:
        try:
            why = load_buffers(self.out / "buffers.npz", {"dataset": self.dataset, "replay": self.replay},
                               self.buffer_stamp())
        except BufferFileError as exc:
            why = str(exc)
        if why is not None:
            sys.stderr.write(f"resume: training buffers start empty ({why})\n")

    def trim_log(self) -> None:
        """Drop log rows written after the checkpoint (a run stopped between two checkpoints
        repeats those episodes when resumed; the log must not count them twice)."""
        path = self.out / "log.csv"
        if not path.exists():
            with open(path, "w", newline="") as f:
                csv.writer(f).writerow(LOG_FIELDS)
            return
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        kept = [r for r in rows if int(r["episode"]) <= self.episode]
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, LOG_FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(kept)

    # -- loop ------------------------------------------------------------------------------------
    def wall(self) -> float:
        return self.wall_offset + (time.monotonic() - self._t0 if hasattr(self, "_t0") else 0.0)

    @property
    def total_episodes(self) -> int:
        return self.cfg.bc.episodes + self.cfg.sac.episodes

    def phase(self, index: int) -> str:
        return "bc" if index < self.cfg.bc.episodes else "sac"

    def beta(self, index: int) -> float:
        b = self.cfg.bc
        frac = index / max(1, b.episodes - 1)
        return b.beta_start + (b.beta_end - b.beta_start) * min(1.0, frac)

    def run(self) -> dict:
        self._t0 = time.monotonic()
        pool = RolloutPool(self.cfg, self.ray_address)
        if self.cfg.workers > 0 and not self.ray_address:
            torch.set_num_threads(1)  # the other cores belong to the rollout actors
        next_index = self.episode
        last_ckpt = last_val = time.monotonic()
        stop_at = time.monotonic() + 60 * self.max_minutes if self.max_minutes else math.inf
        self.stop_requested = False
        previous = {sig: signal.signal(sig, self._request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            pool.set_weights(self.policy)
            if self.val_reference is None and self.cfg.validation.episodes > 0 and self.cfg.bc.teacher:
                self.val_reference = self.teacher_reference()
            if not self.last_val and self.cfg.validation.episodes > 0:
                self.validate(pool)
            while self.episode < self.total_episodes and time.monotonic() < stop_at and not self.stop_requested:
                while pool.free and next_index < self.total_episodes:
                    pool.submit(self.rollout_spec(next_index))
                    next_index += 1
                for result in pool.wait(timeout=1.0):  # wakes up to notice a stop request
                    # the actor gets its next episode before the learner trains on this one, so
                    # rollouts and updates overlap (the actor's weights lag by one episode)
                    while pool.ray and pool.free and next_index < self.total_episodes and time.monotonic() < stop_at:
                        pool.submit(self.rollout_spec(next_index))
                        next_index += 1
                    self.ingest(result)
                    pool.set_weights(self.policy)
                if time.monotonic() - last_val >= 60 * self.cfg.validation.every_minutes and self.cfg.validation.episodes:
                    # finish the episodes in flight first, so validation sees one set of weights
                    for result in pool.run_all([]):
                        self.ingest(result)
                    self.validate(pool)
                    pool.set_weights(self.policy)
                    last_val = time.monotonic()
                if time.monotonic() - last_ckpt >= 60 * self.cfg.checkpoint_minutes:
                    self.save()
                    last_ckpt = time.monotonic()
            if not self.stop_requested:
                for result in pool.run_all([]):  # drain the episodes in flight (a stop request drops them)
                    self.ingest(result)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.save()
            pool.close()
            if self.progress:
                sys.stderr.write("\n")
        return {"episodes": self.episode, "updates": self.updates, "wall_s": self.wall(), **self.last_val}

    def _request_stop(self, signum, frame) -> None:
        """Ctrl-C / SIGTERM: finish the update in progress, checkpoint and stop (a second one kills)."""
        if self.stop_requested:
            raise KeyboardInterrupt
        self.stop_requested = True
        if self.progress:  # os.write: the buffered stream may be mid-write (the progress bar) in this thread
            os.write(2, b"\nstopping: checkpointing after the current update (again to abort)\n")

    def rollout_spec(self, index: int) -> dict:
        spec = episode_spec(self.cfg, index, self.folder_files)
        if self.phase(index) == "bc":
            spec["mode"] = "select" if self.cfg.bc.select else "branch" if self.cfg.bc.branch_states > 0 else "dagger"
        else:
            spec["mode"] = "sac"
        if spec["mode"] == "dagger":  # the only mode where the teacher takes the wheel
            spec["beta"] = self.beta(index)
        return spec

    def ingest(self, result: dict) -> None:
        m, spec = result["metrics"], result["spec"]
        phase = "sac" if spec["mode"] == "sac" else "bc"
        stats: dict = {}
        if phase == "bc":
            self.dataset.extend(result["samples"])
            for _ in range(self.cfg.bc.updates_per_episode):
                stats = self.bc.update(self.dataset.sample(self.rng, min(self.cfg.bc.batch, len(self.dataset))))
                self.updates += 1
        else:
            self.replay.extend(result["transitions"])
            if len(self.replay) >= min(self.cfg.sac.learning_starts, self.cfg.sac.replay):
                for _ in range(self.cfg.sac.updates_per_episode):
                    stats = self.sac.update(self.replay.sample(self.rng, self.cfg.sac.batch))
                    self.updates += 1
        self.episode += 1
        row = {"wall_s": round(self.wall(), 1), "stage": self.cfg.stage, "phase": phase, "episode": self.episode,
               "updates": self.updates, "map": m["map"], "n_robots": m["n_robots"], "return": round(m["return"], 3),
               "success": int(m["success"]), "steps": m["steps"], "distance_max": m["distance_max"],
               "beta": round(spec.get("beta", 0.0), 3), "teacher_agreement": m.get("teacher_agreement"),
               "winner": m.get("winner"), "relabelled": m.get("relabelled"),
               "split_samples": m.get("split_samples"),
               **{k: round(v, 5) for k, v in stats.items()}}
        self.log(row)
        self.show(row)

    def teacher_reference(self) -> dict:
        """The teacher planner on the validation maps (the line the policy should cross)."""
        from ir2swarm.eval.episode import run_episode
        from ir2swarm.train.rollout import load_episode_map

        out = []
        for spec in validation_specs(self.cfg):
            cfg = self.cfg.env_config(spec["max_steps"], spec.get("kind"))
            cfg.sim.n_robots = spec["n_robots"]
            r = run_episode(load_episode_map(spec), self.cfg.bc.teacher, cfg, spec["seed"])
            out.append(r)
        return {"planner": self.cfg.bc.teacher, "success": float(np.mean([r["success"] for r in out])),
                "distance": float(np.mean([r["distance_max"] for r in out]))}

    def validate(self, pool: RolloutPool) -> None:
        results = pool.run_all(validation_specs(self.cfg))
        ms = [r["metrics"] for r in results]
        self.last_val = {"val_success": float(np.mean([m["success"] for m in ms])),
                         "val_distance": float(np.mean([m["distance_max"] for m in ms]))}
        ref = (self.val_reference or {}).get("distance")
        self.log({"wall_s": round(self.wall(), 1), "stage": self.cfg.stage, "phase": "val", "episode": self.episode,
                  "updates": self.updates, **{k: round(v, 2) for k, v in self.last_val.items()},
                  "teacher_val_distance": round(ref, 2) if ref else None})
        if self.cfg.validation.snapshots:
            save_model(self.out / f"model-ep{self.episode}.pt", self.policy, self.model_meta())

    # -- output ----------------------------------------------------------------------------------
    def log(self, row: dict) -> None:
        with open(self.out / "log.csv", "a", newline="") as f:
            csv.DictWriter(f, LOG_FIELDS, extrasaction="ignore").writerow(row)

    def show(self, row: dict) -> None:
        if not self.progress:
            return
        val = self.last_val
        ref = (self.val_reference or {}).get("distance")
        extra = f" acc {row['bc_acc']:.2f}" if "bc_acc" in row else (f" q {row['q_loss']:.3g}" if "q_loss" in row else "")
        line = (f"\r[stage {self.cfg.stage} {row['phase']}] ep {self.episode}/{self.total_episodes} upd {self.updates} "
                f"ret {row['return']:.2f} ok {row['success']} D {row['distance_max']:.0f}{extra}"
                + (f" | val S {val['val_success']:.2f} D {val['val_distance']:.0f}" if val else "")
                + (f" ({self.cfg.bc.teacher} {ref:.0f})" if ref else "") + f" | {self.wall() / 60:.1f} min")
        sys.stderr.write(line.ljust(110))
        sys.stderr.flush()

    def plot(self) -> None:
        from ir2swarm.train.curves import plot_log

        try:
            plot_log(self.out / "log.csv", self.out / "curve.png")
        except Exception as exc:  # a plotting problem must never lose a checkpoint
            sys.stderr.write(f"\n(curve not drawn: {exc})\n")
