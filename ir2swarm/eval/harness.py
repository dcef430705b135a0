"""Evaluation harness: a batch of episodes, in parallel across processes, deterministic for a seed.

Each episode gets its own map and seed derived from (seed, episode index) alone, and results are
ordered by index, so the JSON is identical for any number of workers. Ctrl-C (or SIGTERM) stops the
batch at once and keeps the episodes that finished, marked `"interrupted": true`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import statistics
import sys
import threading
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from ir2swarm.config import Config, ConfigError, from_dict
from ir2swarm.eval.episode import run_episode
from ir2swarm.maps import KINDS, MapError, generate, load_map, load_map_folder


def episode_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def episode_specs(cfg: Config) -> list[dict]:
    ev = cfg.eval
    if (ev.maps is None) == (ev.kind is None):
        raise ConfigError("eval: give exactly one of --maps DIR or --kind K")
    if ev.episodes < 1:
        raise ConfigError(f"eval.episodes: must be >= 1, got {ev.episodes}")
    if ev.kind is not None and ev.kind not in KINDS:
        raise ConfigError(f"eval.kind: {ev.kind!r} is not one of {', '.join(KINDS)}")
    files = load_map_folder(ev.maps) if ev.maps is not None else None
    specs = []
    for i in range(ev.episodes):
        seed = episode_seed(ev.seed, i)
        if files is not None:
            specs.append({"index": i, "path": str(files[i % len(files)]), "seed": seed})
        else:
            specs.append({"index": i, "kind": ev.kind, "map_seed": seed, "seed": seed})
    return specs


def _run_spec(spec: dict, cfg_dict: dict) -> dict:
    cfg = from_dict(Config, cfg_dict)
    gt = load_map(spec["path"]) if "path" in spec else generate(spec["kind"], spec["map_seed"])
    result = run_episode(gt, cfg.eval.planner, cfg, spec["seed"])
    result["index"] = spec["index"]
    return result


def summarize(episodes: list[dict]) -> dict:
    if not episodes:
        return {"episodes": 0}
    ok = [e for e in episodes if e["success"]]
    dmax = [e["distance_max"] for e in episodes]
    d_ok = [e["distance_max"] for e in ok]
    return {
        "episodes": len(episodes),
        "success_rate": len(ok) / len(episodes),
        "steps_mean": statistics.fmean(e["steps"] for e in episodes),
        "distance_max_mean": statistics.fmean(dmax),
        "distance_max_std": statistics.pstdev(dmax),
        "distance_max_mean_success": statistics.fmean(d_ok) if d_ok else None,
        "distance_max_std_success": statistics.pstdev(d_ok) if d_ok else None,
        "distance_over_floor_mean": _over_floor(episodes),
        "map_area_std_mean": statistics.fmean(e["map_area_std"] for e in episodes),
        "connected_fraction_mean": statistics.fmean(e["connected_fraction"] for e in episodes),
        "alone_max_mean": _mean_of(episodes, "alone_max"),
        "plan_ms_median": statistics.median(e["plan_ms"] for e in episodes),
        "collisions": sum(e.get("collisions", 0) for e in episodes),
        **_failure_kinds(episodes),
    }


def _failure_kinds(episodes: list[dict]) -> dict:
    """Failed episodes by kind: "unshared" where some robot's map was complete (a teammate never
    got it in time), "unexplored" where none was. Older JSONs lack robots_done: None for both."""
    failed = [e for e in episodes if not e["success"]]
    if any("robots_done" not in e for e in failed):
        return {"failed_unshared": None, "failed_unexplored": None}
    unshared = sum(e["robots_done"] > 0 for e in failed)
    return {"failed_unshared": unshared, "failed_unexplored": len(failed) - unshared}


def _mean_of(episodes: list[dict], key: str) -> float | None:
    """Mean of a per-episode metric that older JSONs lack (None there)."""
    values = [e[key] for e in episodes if key in e]
    return statistics.fmean(values) if values else None


def _over_floor(episodes: list[dict]) -> float | None:
    """Mean of D / distance_floor over episodes that record a positive floor (older JSONs: None)."""
    ratios = [e["distance_max"] / e["distance_floor"] for e in episodes if e.get("distance_floor")]
    return statistics.fmean(ratios) if ratios else None


def check_planner_ready(cfg: Config) -> None:
    """Fail before any episode runs when the planner cannot start (e.g. ir2 without its model file)."""
    if cfg.eval.planner == "ir2":
        from ir2swarm.config import planner_params
        from ir2swarm.policy import load_model

        load_model(planner_params(cfg, "ir2").get("checkpoint") or None)


def check_eval_config(cfg: Config) -> None:
    """Range checks of the values an evaluation reads, whether they came from flags or a YAML."""
    s, c, ev = cfg.sim, cfg.comms, cfg.eval
    for key, value, ok, rule in [("sim.n_robots", s.n_robots, s.n_robots >= 1, ">= 1"),
                                 ("sim.max_steps", s.max_steps, s.max_steps >= 1, ">= 1"),
                                 ("comms.range", c.range, c.range > 0, "> 0"),
                                 ("eval.seed", ev.seed, ev.seed >= 0, ">= 0"),
                                 ("eval.workers", ev.workers, ev.workers >= 1, ">= 1")]:
        if not ok:
            raise ConfigError(f"{key}: must be {rule}, got {value}")


def run_eval(cfg: Config, progress: bool = True) -> dict:
    """Run every episode; on Ctrl-C (or SIGTERM) stop at once and return the finished ones,
    marked `"interrupted": true` (queued episodes are dropped, running workers terminated)."""
    check_eval_config(cfg)
    specs = episode_specs(cfg)
    check_planner_ready(cfg)
    cfg_dict = dataclasses.asdict(cfg)
    workers = min(cfg.eval.workers, len(specs))
    results: list[dict] = []
    bar = _progress(len(specs), f"{cfg.eval.planner}", progress)
    interrupted = False
    try:
        with _sigterm_interrupts():
            if workers == 1:
                for spec in specs:
                    results.append(_run_spec(spec, cfg_dict))
                    bar.update(1)
            else:
                _run_in_pool(specs, cfg_dict, workers, results, bar)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    results.sort(key=lambda e: e["index"])
    return {"planner": cfg.eval.planner, "config": cfg_dict, "interrupted": interrupted,
            "episodes_planned": len(specs), "summary": summarize(results), "episodes": results}


def _run_spec_args(args: tuple[dict, dict]) -> dict:
    return _run_spec(*args)


def _worker_init() -> None:
    # the terminal's Ctrl-C reaches the whole process group: only the parent acts on it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _run_in_pool(specs: list[dict], cfg_dict: dict, workers: int, results: list[dict], bar) -> None:
    """Episodes on `workers` spawned processes (no inherited locks or threads from torch or OpenCV).
    SIGINT is blocked while the pool starts, so a worker never sees it before it ignores it; the
    parent terminates the pool on any exit but the normal one."""
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        pool = get_context("spawn").Pool(workers, initializer=_worker_init)
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        raise
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)  # a Ctrl-C that came meanwhile lands here
        for result in pool.imap_unordered(_run_spec_args, [(spec, cfg_dict) for spec in specs]):
            results.append(result)
            bar.update(1)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM (a scheduler's stop) ends the run like Ctrl-C: the finished episodes are kept."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(*_args):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", file=sys.stderr, dynamic_ncols=True)


def load_result(path: str | Path) -> dict:
    import json

    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from exc
    except ValueError as exc:
        raise ConfigError(f"{p}: not an evaluation JSON ({exc})") from exc
    if not isinstance(data, dict) or "summary" not in data or "episodes" not in data:
        raise ConfigError(f"{p}: not an evaluation JSON (needs 'summary' and 'episodes')")
    return data


__all__ = ["run_eval", "summarize", "episode_specs", "load_result", "MapError"]
