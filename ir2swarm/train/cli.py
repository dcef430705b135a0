"""`ir2swarm train --config configs/train-stage1.yaml [--resume]`."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the IR2 policy (behaviour cloning warm start, then discrete SAC)",
                       description="Train the IR2 policy: DAgger from a teacher planner, then discrete SAC, "
                                   "rollouts on Ray actors. Checkpoints land in the config's `out` folder.")
    p.add_argument("--config", required=True, help="training YAML (configs/train-stage1.yaml, train-stage2.yaml)")
    p.add_argument("--resume", action="store_true", help="continue OUT/checkpoint.pt (same curves, same streams)")
    p.add_argument("--workers", type=int, default=None, help="Ray rollout actors (default: the config's `workers`; 0 = in-process)")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: a local one, or $RAY_ADDRESS)")
    p.add_argument("--maps", default=None, help="folder of map PNGs mixed into the training maps (maps.folder)")
    p.add_argument("--out", default=None, help="checkpoint folder (default: the config's `out`)")
    p.add_argument("--minutes", type=float, default=None, help="stop (and checkpoint) after this many minutes")
    p.add_argument("--export", default=None, metavar="FILE", help="only write OUT's policy to FILE (e.g. models/ir2.pt) and exit")
    p.add_argument("--quiet", action="store_true", help="no live progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ir2swarm.config import ConfigError
    from ir2swarm.train.config import load_train_config

    overrides = {}
    if args.workers is not None:
        if args.workers < 0:
            raise ConfigError(f"--workers: must be >= 0, got {args.workers}")
        overrides["workers"] = args.workers
    if args.out:
        overrides["out"] = args.out
    cfg = load_train_config(args.config, overrides)
    if args.maps:
        cfg.maps.folder = args.maps
    if args.minutes is not None and args.minutes <= 0:
        raise ConfigError(f"--minutes: must be > 0, got {args.minutes}")
    if args.export:
        return export(cfg, args.export)
    from ir2swarm.train.trainer import Trainer

    summary = Trainer(cfg, resume=args.resume, ray_address=args.ray_address, progress=not args.quiet,
                      max_minutes=args.minutes).run()
    print(summary)
    return 0


def export(cfg, path: str) -> int:
    import shutil
    from pathlib import Path

    from ir2swarm.policy import load_model

    src = Path(cfg.out) / "model.pt"
    load_model(src)  # refuse to export something that does not load
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, path)
    print(f"{src} -> {path}")
    return 0
