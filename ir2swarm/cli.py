"""The `ir2swarm` command line: each command lives with its module and registers itself here."""

from __future__ import annotations

import argparse
import sys

from ir2swarm import __version__
from ir2swarm.cliargs import ArgumentParser, non_negative_int, output_file, positive_int


def _bench(args: argparse.Namespace) -> int:
    if args.suite == "core":
        from ir2swarm.bench.core import run_core_bench

        results = run_core_bench(args.json, seed=args.seed)
    elif args.suite == "policy":
        from ir2swarm.bench.policy import run_policy_bench

        results = run_policy_bench(args.json, seed=args.seed, use_ray=args.ray)
    elif args.suite == "impaired":
        from ir2swarm.bench.impaired import run_impaired_bench

        results = run_impaired_bench(args.json, runs=args.runs, seed=args.seed)
    elif args.suite == "runtime":
        from ir2swarm.bench.runtime import run_runtime_bench

        results = run_runtime_bench(args.json, robots=args.robots, seed=args.seed, steps=args.steps,
                                    planner=args.planner)
    else:
        from ir2swarm.bench.plan import run_plan_bench

        results = run_plan_bench(args.json)
    if args.json:
        print(f"wrote {args.json}")
    missed = [k for k, v in results.items() if isinstance(v, dict) and v.get("meets_target") is False]
    if missed:
        print(f"targets missed: {', '.join(missed)}", file=sys.stderr)
    return 0


def _view(args: argparse.Namespace) -> int:
    """Open RUN_DIR/recording.rrd in the Rerun viewer; print the command where there is no display."""
    import os
    import shlex
    import subprocess
    from pathlib import Path

    path = Path(args.run_dir)
    if path.is_dir():
        parts = sorted(p for p in path.glob("*.rrd") if p.name != "recording.rrd")
        path = path / "recording.rrd"
        if not path.is_file() and parts:  # an interrupted launch leaves them unmerged
            from ir2swarm.recording import merge_recordings

            try:
                merge_recordings(parts, path)
            except (RuntimeError, OSError) as exc:
                print(f"error: could not merge the recordings in {path.parent}: {exc}", file=sys.stderr)
                return 2
    if not path.is_file():
        print(f"error: no recording at {path}", file=sys.stderr)
        return 2
    from ir2swarm.recording import _rerun_cli

    try:
        command = [_rerun_cli(), str(path)]
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    has_display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or sys.platform in ("darwin", "win32")
    if not has_display:
        print(f"no display here; open the recording with (a rerun-sdk 0.46 viewer): {shlex.join(command)}")
        return 0
    return subprocess.run(command).returncode


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="ir2swarm", description="Multi-robot exploration under sparse, intermittent connectivity (IR2)."
    )
    parser.add_argument("--version", action="version", version=f"ir2swarm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    from ir2swarm.maps import cli as maps_cli

    maps_cli.register(sub)

    bench = sub.add_parser("bench", help="time the hot paths against naive references in the same run")
    bench.add_argument("suite", choices=["core", "plan", "policy", "runtime", "impaired"], help="which figures to measure")
    bench.add_argument("--json", metavar="FILE", type=output_file,
                       help="also write the figures as JSON; checked before the run (default: print only)")
    bench.add_argument("--seed", type=non_negative_int, default=0, help="seed of the generated maps and inputs")
    bench.add_argument("--ray", action="store_true", help="policy: also time rollouts on 1 and 2 Ray workers")
    bench.add_argument("--robots", type=positive_int, nargs="+", metavar="N", help="runtime: team sizes (default: 4 8 16)")
    bench.add_argument("--steps", type=positive_int, default=40, help="runtime: lockstep ticks per launch")
    bench.add_argument("--runs", type=positive_int, default=10,
                       help="impaired: seeds, each launched with clean and with impaired links (30%% loss, 2 ticks)")
    bench.add_argument("--planner", default="pursuit",
                       help="runtime: planner of the timed launches (memory with the policy: one more ir2 launch)")
    bench.set_defaults(func=_bench)

    view = sub.add_parser("view", help="open a run's recording (RUN_DIR/recording.rrd) in the Rerun viewer")
    view.add_argument("run_dir", metavar="RUN_DIR", help="a run directory (or an .rrd file)")
    view.set_defaults(func=_view)

    from ir2swarm.eval import cli as eval_cli

    eval_cli.register(sub)

    from ir2swarm.runtime import launch

    launch.register(sub)

    from ir2swarm.train import cli as train_cli

    train_cli.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from ir2swarm.config import ConfigError
    from ir2swarm.maps import MapError
    from ir2swarm.policy import ModelError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or bad flags (their one line is printed): a code to return
        return 0 if exc.code is None else exc.code if isinstance(exc.code, int) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ConfigError, MapError, ModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
