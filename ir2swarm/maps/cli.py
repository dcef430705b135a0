"""`ir2swarm maps ...`: generate map sets in the paper's encoding and preview map files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from ir2swarm.cliargs import existing_file, non_negative_int, output_dir, output_file, positive_int
from ir2swarm.maps.generate import KINDS, generate
from ir2swarm.maps.io import load_map, save_png
from ir2swarm.maps.types import MapError

# BGR preview colours
_OBSTACLE, _FREE, _START = (40, 40, 40), (225, 225, 225), (0, 90, 255)


def map_seed(seed: int, index: int) -> int:
    """Seed of map `index` of a set; SeedSequence mixing keeps nearby (seed, index) unrelated."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def register(subparsers: argparse._SubParsersAction) -> None:
    maps = subparsers.add_parser("maps", help="generate and inspect ground-truth maps")
    maps.set_defaults(func=lambda args: (maps.print_help(sys.stderr), 2)[1])
    sub = maps.add_subparsers(dest="maps_command")

    gen = sub.add_parser("generate", help="write img_1.png .. img_N.png in the paper's encoding")
    gen.add_argument("--kind", choices=KINDS, required=True, help="map generator; required")
    gen.add_argument("--count", type=positive_int, default=1, help="number of maps")
    gen.add_argument("--seed", type=non_negative_int, default=0, help="set seed; map i derives from (seed, i)")
    gen.add_argument("--out", type=output_dir, required=True, metavar="DIR",
                     help="output folder, created if missing (existing img_*.png are replaced); required")
    gen.set_defaults(func=_generate)

    show = sub.add_parser("show", help="write a colour preview of a map file")
    show.add_argument("file", type=existing_file, help="map file (PNG, ROS YAML, .npy)")
    show.add_argument("--out", type=output_file, required=True, metavar="IMAGE",
                      help="preview image (.png, or another suffix OpenCV writes); required")
    show.set_defaults(func=_show)


def _fail(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def _generate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    try:
        for i in range(1, args.count + 1):
            save_png(generate(args.kind, map_seed(args.seed, i)), out / f"img_{i}.png")
    except (MapError, OSError) as e:
        return _fail(str(e))
    print(f"wrote {args.count} {args.kind} maps to {args.out}")
    return 0


def _show(args: argparse.Namespace) -> int:
    out = Path(args.out)
    try:
        gt = load_map(args.file)
        img = np.empty((*gt.shape, 3), np.uint8)
        img[:] = _OBSTACLE
        img[gt.free] = _FREE
        x0, y0, x1, y1 = gt.start
        img[y0:y1, x0:x1][gt.free[y0:y1, x0:x1]] = _START
        ok, buf = cv2.imencode(out.suffix or ".png", img)
        if not ok:
            raise MapError(f"{out}: cannot encode a preview with suffix {out.suffix!r}")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(buf.tobytes())
    except cv2.error:
        return _fail(f"{out}: unsupported preview format {out.suffix!r}")
    except (MapError, OSError) as e:
        return _fail(str(e))
    print(f"{gt.name}: {gt.shape[1]}x{gt.shape[0]}, {gt.free_count} free cells, start {gt.start}")
    return 0
