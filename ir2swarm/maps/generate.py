"""Procedural ground-truth maps in the style of the paper's training sets.

All maps are drawn on a coarse block grid (as the real ones are: 32 px corridor blocks, 25 px
hybrid/complex blocks, 16 px simple units) and upscaled, so a generator costs milliseconds.
"""

from __future__ import annotations

import cv2
import numpy as np

from ir2swarm.maps.types import GroundTruth, MapError, default_start_block

KINDS = ("simple", "corridor", "hybrid", "complex")

# Sizes measured on the shared training maps (see tests/test_maps.py for the real-map check).
_PARAMS: dict[str, dict] = {
    # caves: a few overlapping rooms on 16 px units, 32 px corridors, 16x16 start
    "simple": dict(width=640, height=480, block=16, start_size=16, margin=2, rooms=(5, 8),
                   room_size=(2, 8), corridor=2, overlap=True, loops=1, long=(0, 2),
                   long_len=(6, 16)),
    # perfect maze: 32 px passages and 32 px walls (64 px maze cells), 16x16 start
    "corridor": dict(width=640, height=480, block=32, start_size=16),
    # rooms of 2-3 blocks joined by 1-block corridors on a 25 px grid, 25x25 start
    "hybrid": dict(width=500, height=500, block=25, start_size=25, margin=1, rooms=(14, 20),
                   room_size=(2, 3), corridor=1, overlap=False, loops=5, long=(4, 8),
                   long_len=(3, 8)),
    # the same on a 40x40 grid with bigger rooms and long corridors
    "complex": dict(width=1000, height=1000, block=25, start_size=25, margin=1, rooms=(26, 34),
                    room_size=(2, 7), corridor=1, overlap=False, loops=5, long=(5, 9),
                    long_len=(10, 30)),
}


def generate(kind: str, seed: int, **overrides) -> GroundTruth:
    """A deterministic map of the given kind; overrides replace entries of its parameter table."""
    if kind not in _PARAMS:
        raise ValueError(f"unknown map kind {kind!r}; expected one of {', '.join(KINDS)}")
    params = dict(_PARAMS[kind])
    unknown = set(overrides) - set(params)
    if unknown:
        raise ValueError(f"{kind}: unknown override(s) {sorted(unknown)}; valid: {sorted(params)}")
    params.update(overrides)
    rng = np.random.default_rng(seed)
    w, h, b = params["width"], params["height"], params["block"]
    gh, gw = h // b, w // b
    if gh < 3 or gw < 3:
        raise ValueError(f"{kind}: {w}x{h} px is too small for {b} px blocks")
    grid = _maze(gh, gw, rng) if kind == "corridor" else _rooms(gh, gw, rng, params)
    free = np.zeros((h, w), bool)
    free[: gh * b, : gw * b] = np.repeat(np.repeat(grid, b, axis=0), b, axis=1)
    free[[0, -1], :] = False  # the outside border is always obstacle
    free[:, [0, -1]] = False
    free = _largest_component(free)
    start = _place_start(free, params["start_size"], rng)
    return GroundTruth(free, start, name=f"{kind}-{seed}")


def _maze(gh: int, gw: int, rng: np.random.Generator) -> np.ndarray:
    """Perfect maze (randomised depth-first backtracker): cells on odd blocks, walls between."""
    ch, cw = (gh - 1) // 2, (gw - 1) // 2
    grid = np.zeros((gh, gw), bool)
    seen = np.zeros((ch, cw), bool)
    r, c = int(rng.integers(ch)), int(rng.integers(cw))
    seen[r, c] = grid[2 * r + 1, 2 * c + 1] = True
    stack = [(r, c)]
    while stack:
        r, c = stack[-1]
        nbrs = [(r + dr, c + dc) for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
                if 0 <= r + dr < ch and 0 <= c + dc < cw and not seen[r + dr, c + dc]]
        if not nbrs:
            stack.pop()
            continue
        nr, nc = nbrs[int(rng.integers(len(nbrs)))]
        grid[r + nr + 1, c + nc + 1] = True  # the wall block between the two cells
        seen[nr, nc] = grid[2 * nr + 1, 2 * nc + 1] = True
        stack.append((nr, nc))
    return grid


def _rooms(gh: int, gw: int, rng: np.random.Generator, p: dict) -> np.ndarray:
    """Rectangular rooms, a nearest-room spanning tree of L corridors, loops, long corridors."""
    m, cw = p["margin"], p["corridor"]
    lo_y, hi_y, lo_x, hi_x = m, gh - m, m, gw - m  # interior block range, half-open
    grid = np.zeros((gh, gw), bool)
    taken = np.zeros((gh, gw), bool)  # rooms grown by a block: non-overlapping rooms keep a wall
    rmin, rmax = p["room_size"]
    rooms: list[tuple[int, int, int, int]] = []
    want = int(rng.integers(p["rooms"][0], p["rooms"][1] + 1))
    for _ in range(want * 10):
        if len(rooms) == want:
            break
        rh, rw = (int(v) for v in rng.integers(rmin, rmax + 1, size=2))
        if rh > hi_y - lo_y or rw > hi_x - lo_x:
            continue
        y, x = int(rng.integers(lo_y, hi_y - rh + 1)), int(rng.integers(lo_x, hi_x - rw + 1))
        if not p["overlap"] and taken[y:y + rh, x:x + rw].any():
            continue
        grid[y:y + rh, x:x + rw] = True
        taken[max(0, y - 1):y + rh + 1, max(0, x - 1):x + rw + 1] = True
        rooms.append((y, x, rh, rw))
    if not rooms:
        raise MapError(f"no room fits a {gw}x{gh} block grid with rooms of {rmin}-{rmax} blocks")

    def point(room):  # a corridor anchor inside the room, leaving room for the corridor width
        y, x, rh, rw = room
        return (int(rng.integers(y, y + max(1, rh - cw + 1))),
                int(rng.integers(x, x + max(1, rw - cw + 1))))

    def carve(y0, x0, y1, x1):  # an axis-aligned corridor cw blocks wide, clipped to the interior
        ya, yb = sorted((y0, y1))
        xa, xb = sorted((x0, x1))
        grid[max(ya, lo_y):min(yb + cw, hi_y), max(xa, lo_x):min(xb + cw, hi_x)] = True

    def connect(a, b):
        (ya, xa), (yb, xb) = point(a), point(b)
        if rng.random() < 0.5:
            carve(ya, xa, ya, xb), carve(ya, xb, yb, xb)
        else:
            carve(ya, xa, yb, xa), carve(yb, xa, yb, xb)

    centres = np.array([(y + rh / 2, x + rw / 2) for y, x, rh, rw in rooms])
    for i in range(1, len(rooms)):  # each room joins its nearest earlier room: a spanning tree
        d = np.abs(centres[:i] - centres[i]).sum(axis=1)
        connect(rooms[i], rooms[int(np.argmin(d))])
    for _ in range(p["loops"] if len(rooms) > 2 else 0):  # extra links: cycles, like the paper's
        i = int(rng.integers(len(rooms)))
        d = np.abs(centres - centres[i]).sum(axis=1)
        connect(rooms[i], rooms[int(np.argsort(d)[int(rng.integers(1, min(4, len(rooms))))])])
    for _ in range(int(rng.integers(p["long"][0], p["long"][1] + 1))):  # long straight corridors
        ys, xs = np.nonzero(grid)
        k = int(rng.integers(len(ys)))
        length = int(rng.integers(p["long_len"][0], p["long_len"][1] + 1))
        dy, dx = ((0, 1), (1, 0), (0, -1), (-1, 0))[int(rng.integers(4))]
        carve(int(ys[k]), int(xs[k]), int(ys[k]) + dy * length, int(xs[k]) + dx * length)
    return grid


def _largest_component(free: np.ndarray) -> np.ndarray:
    """Keep only the largest 8-connected free region, so every free cell is reachable."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(free.astype(np.uint8), connectivity=8)
    if n <= 1:
        raise MapError("generated map has no free cell")
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def _place_start(free: np.ndarray, size: int, rng: np.random.Generator) -> tuple[int, ...]:
    """A size x size box entirely in free space, at a random position (integral-image box sums)."""
    h, w = free.shape
    if size <= min(h, w):
        ii = np.zeros((h + 1, w + 1), np.int32)
        ii[1:, 1:] = free.cumsum(0, dtype=np.int32).cumsum(1, dtype=np.int32)
        sums = ii[size:, size:] - ii[:-size, size:] - ii[size:, :-size] + ii[:-size, :-size]
        ys, xs = np.nonzero(sums == size * size)  # top-left corners of fully free boxes
        if len(ys):
            k = int(rng.integers(len(ys)))
            return (int(xs[k]), int(ys[k]), int(xs[k]) + size, int(ys[k]) + size)
    return default_start_block(free, size)  # only for tiny overridden maps
