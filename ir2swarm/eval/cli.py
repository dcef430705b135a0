"""`ir2swarm eval ...` and `ir2swarm eval compare ...`."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import typing
from pathlib import Path

from ir2swarm.cliargs import (existing_dir, existing_file, non_negative_int, output_file, png_file,
                              positive_float, positive_int)
from ir2swarm.config import Config, EvalConfig, load_config
from ir2swarm.maps import KINDS

# eval.planner's choices (pursuit-oracle is privileged: a reference, not a baseline)
PLANNERS = typing.get_args(typing.get_type_hints(EvalConfig)["planner"])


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
    if result["episodes"]:
        print(format_table(comparison_rows([(args.label or cfg.eval.planner, result)])))
    code = 0
    if result["interrupted"]:
        print(f"interrupted: {len(result['episodes'])} of {result['episodes_planned']} episodes finished",
              file=sys.stderr)
        code = 130
    if args.json:
        code = _write_result(result, Path(args.json)) or code
    return code


def _write_result(result: dict, out: Path) -> int:
    """Write atomically; where that fails after the run, keep the results in a temporary file."""
    text = json.dumps(result, indent=1)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(out)
    except OSError as exc:
        fd, rescue = tempfile.mkstemp(prefix="ir2swarm-eval-", suffix=".json")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        print(f"error: cannot write {out} ({exc.strerror or exc}); results saved to {rescue}", file=sys.stderr)
        return 1
    print(f"wrote {out}" + (" (partial: interrupted)" if result.get("interrupted") else ""))
    return 0


def run_compare_command(args: argparse.Namespace) -> int:
    from ir2swarm.eval.compare import comparison_rows, format_table, label_of, paired_rows, pooled_by_label, write_chart
    from ir2swarm.eval.harness import load_result

    loaded = [(p, load_result(p)) for p in args.files]
    results = [(label_of(res, p), res) for p, res in loaded]
    print(format_table(comparison_rows(results)))
    if args.paired:
        groups = pooled_by_label(results)
        if len(groups) < 2:
            print("error: --paired needs results of at least two labels", file=sys.stderr)
            return 2
        print(f"\nPaired on the same episodes against {groups[0][0]} (dD = D - D of {groups[0][0]}; "
              "results with one label pooled):")
        print(format_table(paired_rows(groups)))
    if args.png:
        write_chart(results, args.png)
        print(f"wrote {args.png}")
    return 0


def register(subparsers) -> None:
    ev = subparsers.add_parser(
        "eval", help="evaluate a planner over many episodes; `eval compare` tabulates results",
        description="Evaluate a planner over many episodes. Unset flags take the --config preset's value, "
                    "else the built-in default (configs/default.yaml). Ctrl-C stops at once: the finished "
                    "episodes are written to --json marked \"interrupted\": true, exit code 130.")
    d = Config()
    ev.add_argument("--planner", choices=PLANNERS, help=f"planner of every robot (default: {d.eval.planner})")
    src = ev.add_mutually_exclusive_group()
    src.add_argument("--maps", metavar="DIR", type=existing_dir,
                     help="folder of maps (PNG, ROS YAML, .npy); this or --kind is required")
    src.add_argument("--kind", choices=KINDS, help="generate one map of this kind per episode; this or --maps is required")
    ev.add_argument("--episodes", type=positive_int, help=f"number of episodes (default: {d.eval.episodes})")
    ev.add_argument("--robots", type=positive_int, help=f"team size (default: {d.sim.n_robots})")
    ev.add_argument("--max-steps", type=positive_int, help=f"step budget per episode (default: {d.sim.max_steps})")
    ev.add_argument("--comms", choices=["signal", "proximity"],
                    help=f"communication model (default: {d.comms.model})")
    ev.add_argument("--comms-range", type=positive_float, metavar="CELLS",
                    help=f"proximity model's link range in cells (default: {d.comms.range:g})")
    ev.add_argument("--seed", type=non_negative_int,
                    help=f"base seed; episode i's map and seed derive from (seed, i) (default: {d.eval.seed})")
    ev.add_argument("--workers", type=positive_int,
                    help=f"parallel worker processes; results do not depend on it (default: {d.eval.workers})")
    ev.add_argument("--config", metavar="YAML", type=existing_file,
                    help="preset, e.g. configs/paper-hybrid.yaml; flags override it (default: none, built-in values)")
    ev.add_argument("--checkpoint", metavar="FILE",
                    help="model for --planner ir2 (default: models/ir2.pt)")
    ev.add_argument("--json", metavar="OUT.json", type=output_file,
                    help="write the summary and every episode here; checked before the run (default: table only)")
    ev.add_argument("--label", help="name of this run in comparison tables (default: the planner's name)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    ev.set_defaults(func=run_eval_command)
    sub = ev.add_subparsers(dest="eval_command", metavar="compare")
    cmp_ = sub.add_parser("compare", help="side-by-side table (and with --png a chart) of evaluation JSONs",
                          description="Print a side-by-side table of evaluation JSONs. A chart is drawn only "
                                      "when --png names its file; nothing else is written.")
    cmp_.add_argument("files", nargs="+", metavar="RESULT.json", help="outputs of `ir2swarm eval --json`")
    cmp_.add_argument("--png", metavar="OUT.png", type=png_file,
                      help="also draw a bar chart into this file, replacing it if it exists (default: no chart)")
    cmp_.add_argument("--paired", action="store_true",
                      help="also compare each label with the first one episode by episode (same map and seed): "
                           "mean D difference, its standard error and 95%% interval; the files of one label "
                           "(--label of `eval`, else the planner) are pooled, e.g. one planner over several seeds")
    cmp_.set_defaults(func=run_compare_command)
