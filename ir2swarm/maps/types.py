"""The ground-truth map type shared by every part of the core."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class MapError(ValueError):
    """A map file or array that cannot be used as a ground-truth map."""


@dataclass(frozen=True)
class GroundTruth:
    """A static ground-truth occupancy map.

    free: bool array [H, W], True where the robot can drive.
    start: half-open box (x0, y0, x1, y1) in cells inside which all robots start.
    resolution: metres per cell (1.0 for the paper's maps).
    """

    free: np.ndarray
    start: tuple[int, int, int, int]
    name: str = "map"
    resolution: float = 1.0
    free_count: int = field(init=False)

    def __post_init__(self) -> None:
        free = np.ascontiguousarray(self.free, dtype=bool)
        if free.ndim != 2 or min(free.shape) < 2:
            raise MapError(f"{self.name}: a map must be a 2-D grid, got shape {free.shape}")
        object.__setattr__(self, "free", free)
        x0, y0, x1, y1 = (int(v) for v in self.start)
        h, w = free.shape
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            raise MapError(f"{self.name}: start box {self.start} lies outside the {w}x{h} map")
        if not free[y0:y1, x0:x1].any():
            raise MapError(f"{self.name}: start box {self.start} holds no free cell")
        object.__setattr__(self, "start", (x0, y0, x1, y1))
        object.__setattr__(self, "free_count", int(free.sum()))

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape  # type: ignore[return-value]

    def start_cells(self) -> np.ndarray:
        """Free cells of the start box as (x, y) int32 rows."""
        x0, y0, x1, y1 = self.start
        ys, xs = np.nonzero(self.free[y0:y1, x0:x1])
        return np.stack([xs + x0, ys + y0], axis=1).astype(np.int32)


def default_start_block(free: np.ndarray, size: int = 8) -> tuple[int, int, int, int]:
    """A start box for maps that carry none: centred on the free cell farthest from any obstacle."""
    import cv2

    free_u8 = np.ascontiguousarray(free, dtype=np.uint8)
    if not free_u8.any():
        raise MapError("map has no free cell")
    dist = cv2.distanceTransform(free_u8, cv2.DIST_L2, 3)
    y, x = np.unravel_index(int(np.argmax(dist)), dist.shape)
    half = max(1, min(size // 2, int(dist[y, x])))
    h, w = free.shape
    return (max(0, x - half + 1), max(0, y - half + 1), min(w, x + half), min(h, y + half))
