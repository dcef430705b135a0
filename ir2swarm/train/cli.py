"""`ir2swarm train --config configs/train-stage1.yaml [--resume]`."""

from __future__ import annotations

import argparse

from ir2swarm.cliargs import (check_output_dir, existing_dir, existing_file, non_negative_int, output_dir,
                              output_file, positive_float)


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the IR2 policy (behaviour cloning warm start, then discrete SAC)",
                       description="Train the IR2 policy: DAgger from a teacher planner, then discrete SAC, "
                                   "rollouts on Ray actors. Checkpoints land in the config's `out` folder.")
    p.add_argument("--config", type=existing_file,
                   help="training YAML (configs/train-stage1.yaml, train-stage2.yaml); required unless --average or --ensemble")
    p.add_argument("--resume", action="store_true", help="continue OUT/checkpoint.pt (same curves, same streams)")
    p.add_argument("--workers", type=non_negative_int, default=None,
                   help="Ray rollout actors (default: the config's `workers`; 0 = in-process)")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: a local one, or $RAY_ADDRESS)")
    p.add_argument("--maps", default=None, type=existing_dir, metavar="DIR",
                   help="folder of map PNGs mixed into the training maps (default: the config's maps.folder)")
    p.add_argument("--out", default=None, type=output_dir, metavar="DIR",
                   help="checkpoint folder (default: the config's `out`)")
    p.add_argument("--minutes", type=positive_float, default=None,
                   help="stop (and checkpoint) after this many minutes (default: run the config's whole schedule)")
    p.add_argument("--export", default=None, metavar="FILE", type=output_file,
                   help="only write OUT's policy to FILE (e.g. models/ir2.pt) and exit (default: train)")
    p.add_argument("--average", nargs="+", default=None, metavar="MODEL", type=existing_file,
                   help="only write the uniform weight average of these model files of one lineage (snapshots "
                        "of a run and the model it started from) to --export FILE, and exit")
    p.add_argument("--ensemble", nargs="+", default=None, metavar="MODEL", type=existing_file,
                   help="only write an ensemble of these model files (the mean of their action distributions; "
                        "inputs and lineage may differ) to --export FILE, and exit")
    p.add_argument("--quiet", action="store_true", help="no live progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ir2swarm.config import ConfigError
    from ir2swarm.train.config import load_train_config

    if args.average and args.ensemble:
        raise ConfigError("train: --average and --ensemble are two ways to combine models; give one")
    if args.average:
        return average(args.average, args.export)
    if args.ensemble:
        return average(args.ensemble, args.export, ensemble=True)
    if not args.config:
        raise ConfigError("train: --config is required (or --average / --ensemble MODEL... --export FILE)")
    overrides = {}
    if args.workers is not None:
        overrides["workers"] = args.workers
    if args.out:
        overrides["out"] = args.out
    cfg = load_train_config(args.config, overrides)
    if args.maps:
        cfg.maps.folder = args.maps
    if args.export:
        return export(cfg, args.export)
    try:  # the config's own `out` too, before hours of training
        check_output_dir(cfg.out)
    except ValueError as exc:
        raise ConfigError(f"out: {exc}") from None
    from ir2swarm.train.trainer import Trainer

    summary = Trainer(cfg, resume=args.resume, ray_address=args.ray_address, progress=not args.quiet,
                      max_minutes=args.minutes).run()
    print(summary)
    return 0


def average(paths: list[str], path: str | None, ensemble: bool = False) -> int:
    """--average (weight average) or --ensemble (output average) of model files -> --export FILE."""
    from ir2swarm.config import ConfigError
    from ir2swarm.policy import ModelError, average_models, ensemble_models, save_model

    flag = "--ensemble" if ensemble else "--average"
    if not path:
        raise ConfigError(f"{flag}: say where the combined model goes with --export FILE")
    try:
        policy, meta = (ensemble_models if ensemble else average_models)(paths)
    except ModelError as exc:
        raise ConfigError(f"{flag}: {exc}") from None
    meta["command"] = " ".join([f"ir2swarm train {flag}", *map(str, paths), "--export", str(path)])
    try:
        save_model(path, policy, meta)
    except OSError as exc:
        raise ConfigError(f"--export: cannot write {path} ({exc.strerror or exc})") from None
    print(f"{'ensemble' if ensemble else 'average'} of {len(paths)} models -> {path}")
    return 0


def export(cfg, path: str) -> int:
    import shutil
    from pathlib import Path

    from ir2swarm.policy import load_model

    src = Path(cfg.out) / "model.pt"
    load_model(src)  # refuse to export something that does not load
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, path)
    except OSError as exc:
        from ir2swarm.config import ConfigError

        raise ConfigError(f"--export: cannot write {path} ({exc.strerror or exc})") from None
    print(f"{src} -> {path}")
    return 0
