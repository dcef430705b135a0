"""Failures by how long a robot was alone (session 39).

Usage: python scripts/split_failures.py PRESET SEEDS PREFIX... [--alone T] (files PREFIX-PRESET-sSEED.json,
SEEDS e.g. 11-19 or 0,2,3; every prefix must have every seed). For each prefix: the episodes whose
`alone_max` (the longest run of steps some robot spent with no link) reaches T, how many of
them fail, and the failure rate of the rest; then, per pair of prefixes, the same maps side by side.
This splits a success gap into "more long splits" and "long splits fail more often"."""
import json
import sys

import numpy as np


def parse_seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def load(prefix: str, preset: str, seeds: list[int]) -> tuple[np.ndarray, np.ndarray]:
    alone, ok = [], []
    for s in seeds:
        name = f"{prefix}-{preset}-s{s}.json"
        data = json.load(open(name))
        if data.get("interrupted"):
            sys.exit(f"{name} is partial (interrupted)")
        for e in data["episodes"]:
            alone.append(e["alone_max"])
            ok.append(bool(e["success"]))
    return np.array(alone), np.array(ok)


def main(argv: list[str]) -> None:
    threshold = 150
    if "--alone" in argv:
        i = argv.index("--alone")
        threshold = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    if len(argv) < 3:
        sys.exit(__doc__)
    preset, seeds, prefixes = argv[0], parse_seeds(argv[1]), argv[2:]
    rows = {p: load(p, preset, seeds) for p in prefixes}
    n = {len(a) for a, _ in rows.values()}
    if len(n) != 1:
        sys.exit(f"episode counts differ: { {p: len(a) for p, (a, _) in rows.items()} }")
    print(f"{preset} seeds {argv[1]} ({n.pop()} maps), long split = a robot alone >= {threshold} steps")
    print(f"{'planner':28s} {'S %':>6s} {'long':>5s} {'fail|long':>10s} {'fail|rest':>10s} {'median alone':>13s}")
    for p, (alone, ok) in rows.items():
        long = alone >= threshold
        f_long = f"{(~ok[long]).sum()}/{long.sum()}" if long.any() else "-"
        f_rest = f"{(~ok[~long]).sum()}/{(~long).sum()}"
        print(f"{p:28s} {100 * ok.mean():6.1f} {long.sum():5d} {f_long:>10s} {f_rest:>10s} {np.median(alone):13.0f}")


if __name__ == "__main__":
    main(sys.argv[1:])
