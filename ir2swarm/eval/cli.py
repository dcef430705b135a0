"""`ir2swarm eval ...` and `ir2swarm eval compare ...`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ir2swarm.config import load_config

PLANNERS = ("nearest", "pursuit", "preplanned", "ir2")


def _overrides(args: argparse.Namespace) -> dict:
    sections: dict[str, dict] = {"sim": {}, "comms": {}, "eval": {}}
    pairs = [("sim", "n_robots", args.robots), ("sim", "max_steps", args.max_steps),
             ("comms", "model", args.comms), ("comms", "range", args.comms_range),
             ("eval", "planner", args.planner), ("eval", "episodes", args.episodes),
             ("eval", "seed", args.seed), ("eval", "workers", args.workers)]
    for section, key, value in pairs:
        if value is not None:
            sections[section][key] = value
    if args.maps is not None or args.kind is not None:
        sections["eval"]["maps"] = args.maps
        sections["eval"]["kind"] = args.kind
    if getattr(args, "checkpoint", None):
        sections["planners"] = {"ir2": {"checkpoint": args.checkpoint}}
    return {k: v for k, v in sections.items() if v}


def run_eval_command(args: argparse.Namespace) -> int:
    from ir2swarm.eval.harness import run_eval
    from ir2swarm.eval.compare import comparison_rows, format_table

    cfg = load_config(args.config, _overrides(args))
    result = run_eval(cfg, progress=not args.no_progress)
    if args.label:
        result["label"] = args.label
    print(format_table(comparison_rows([(args.label or cfg.eval.planner, result)])))
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1))
        print(f"wrote {out}")
    return 0


def run_compare_command(args: argparse.Namespace) -> int:
    from ir2swarm.eval.compare import comparison_rows, format_table, label_of, write_chart
    from ir2swarm.eval.harness import load_result

    results = [(label_of(load_result(p), p), load_result(p)) for p in args.files]
    print(format_table(comparison_rows(results)))
    png = args.png or str(Path(args.files[0]).with_name("compare.png"))
    write_chart(results, png)
    print(f"wrote {png}")
    return 0


def register(subparsers) -> None:
    ev = subparsers.add_parser("eval", help="evaluate a planner over many episodes; `eval compare` tabulates results")
    ev.add_argument("--planner", choices=PLANNERS)
    src = ev.add_mutually_exclusive_group()
    src.add_argument("--maps", metavar="DIR", help="folder of maps (PNG, ROS YAML, .npy)")
    src.add_argument("--kind", help="generate maps of this kind (simple, corridor, hybrid, complex)")
    ev.add_argument("--episodes", type=int)
    ev.add_argument("--robots", type=int)
    ev.add_argument("--max-steps", type=int)
    ev.add_argument("--comms", choices=["signal", "proximity"])
    ev.add_argument("--comms-range", type=float, help="proximity range in cells")
    ev.add_argument("--seed", type=int)
    ev.add_argument("--workers", type=int)
    ev.add_argument("--config", metavar="YAML", help="preset, e.g. configs/paper-hybrid.yaml; flags override it")
    ev.add_argument("--checkpoint", metavar="FILE", help="model for --planner ir2 (default: models/ir2.pt)")
    ev.add_argument("--json", metavar="OUT.json")
    ev.add_argument("--label", help="name of this run in comparison tables")
    ev.add_argument("--no-progress", action="store_true")
    ev.set_defaults(func=run_eval_command)
    sub = ev.add_subparsers(dest="eval_command", metavar="compare")
    cmp_ = sub.add_parser("compare", help="side-by-side table and PNG chart of evaluation JSONs")
    cmp_.add_argument("files", nargs="+")
    cmp_.add_argument("--png", metavar="OUT.png")
    cmp_.set_defaults(func=run_compare_command)


