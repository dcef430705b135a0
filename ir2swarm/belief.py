"""Per-robot occupancy belief: states, frontiers, merging and versioned deltas.

States are ordered so that merging is an element-wise maximum: OCCUPIED > FREE > UNKNOWN. A known
cell is therefore never lost, and merge is monotone, commutative and idempotent. UNKNOWN = 0 also
means "no information", which is what makes a delta a sparse patch: applying it is the same max.
"""

from __future__ import annotations

import bisect
import zlib
from dataclasses import dataclass

import cv2
import msgpack
import numpy as np

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
_KERNEL = np.ones((3, 3), dtype=np.uint8)
DELTA_FORMAT = 1
_DENSE_MERGE_CELLS = 20_000  # above this many gained cells a merge runs as whole-grid passes


class DeltaError(ValueError):
    """A belief delta that cannot be decoded or does not fit this belief."""


@dataclass(frozen=True)
class BeliefDelta:
    """The cells a belief changed between `base_version` (exclusive) and `version` (inclusive)."""

    shape: tuple[int, int]
    base_version: int
    version: int
    indices: np.ndarray  # flat cell indices, sorted, unique (int64)
    values: np.ndarray  # states at `version` (uint8)

    def __len__(self) -> int:
        return int(self.indices.size)

    def to_bytes(self) -> bytes:
        return encode_delta(self)


class Belief:
    """One robot's occupancy belief over a fixed-size grid."""

    def __init__(self, shape: tuple[int, int]):
        self.shape = (int(shape[0]), int(shape[1]))
        self.grid = np.zeros(self.shape, dtype=np.uint8)
        self.frontier = np.zeros(self.shape, dtype=bool)
        self.free_cells = 0
        self.version = 0
        self._log_versions: list[int] = []
        self._log_cells: list[np.ndarray] = []  # int32 flat indices, or a packed uint8 mask

    # -- updates -------------------------------------------------------------------------------
    def observe(self, rows: np.ndarray, cols: np.ndarray, occupied: np.ndarray) -> int:
        """Fold one scan (seen cells and whether each is an obstacle) in; returns cells changed."""
        flat = rows.astype(np.int64) * self.shape[1] + cols
        values = np.where(occupied, OCCUPIED, FREE).astype(np.uint8)
        return self._apply(flat, values)

    def apply_delta(self, delta: BeliefDelta) -> int:
        if tuple(delta.shape) != self.shape:
            raise DeltaError(f"delta for a {delta.shape} map cannot apply to a {self.shape} belief")
        return self._apply(delta.indices, delta.values)

    def merge(self, other: "Belief") -> int:
        """Full merge of another belief of the same map; returns cells changed."""
        if other.shape != self.shape:
            raise DeltaError(f"cannot merge a {other.shape} belief into a {self.shape} one")
        gained = other.grid > self.grid
        n = cv2.countNonZero(gained.view(np.uint8))
        if n <= _DENSE_MERGE_CELLS:
            flat = np.flatnonzero(gained) if n else np.zeros(0, np.int64)
            return self._apply(flat, other.grid.reshape(-1)[flat])
        # Large merges (first contact): whole-grid passes beat gathering ~1e5 scattered cells, and
        # the log keeps the change as a packed mask, unpacked only if a teammate asks for it.
        np.maximum(self.grid, other.grid, out=self.grid)
        self.free_cells = cv2.countNonZero(cv2.compare(self.grid, FREE, cv2.CMP_EQ))
        self.version += 1
        self._log_versions.append(self.version)
        self._log_cells.append(np.packbits(gained.reshape(-1)))
        self.frontier = frontier_of(self.grid)
        return n

    def _apply(self, flat: np.ndarray, values: np.ndarray) -> int:
        grid = self.grid.reshape(-1)
        old = grid[flat]
        new = np.maximum(old, values)
        changed = new != old
        if not changed.any():
            return 0
        flat, old, new = flat[changed], old[changed], new[changed]
        grid[flat] = new
        self.free_cells += int(np.count_nonzero(new == FREE)) - int(np.count_nonzero(old == FREE))
        self.version += 1
        self._log_versions.append(self.version)
        self._log_cells.append(flat.astype(np.int32))
        self._refresh_frontier(flat)
        return int(flat.size)

    def _refresh_frontier(self, flat: np.ndarray) -> None:
        """Recompute frontier cells only in the box around the changed cells (+1 for neighbours)."""
        h, w = self.shape
        rows, cols = np.divmod(flat, w)
        y0, y1 = max(int(rows.min()) - 1, 0), min(int(rows.max()) + 2, h)
        x0, x1 = max(int(cols.min()) - 1, 0), min(int(cols.max()) + 2, w)
        # one more ring of context so the dilation sees the neighbours of the box's edge cells
        cy0, cy1, cx0, cx1 = max(y0 - 1, 0), min(y1 + 1, h), max(x0 - 1, 0), min(x1 + 1, w)
        window = self.grid[cy0:cy1, cx0:cx1]
        near_unknown = cv2.dilate((window == UNKNOWN).view(np.uint8), _KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        frontier = (window == FREE) & near_unknown.astype(bool)
        self.frontier[y0:y1, x0:x1] = frontier[y0 - cy0 : y1 - cy0, x0 - cx0 : x1 - cx0]

    # -- queries -------------------------------------------------------------------------------
    def delta_since(self, version: int) -> BeliefDelta:
        """Cells changed after `version` with their current states (what a teammate needs)."""
        if version < 0 or version > self.version:
            raise DeltaError(f"no version {version} (belief is at {self.version})")
        start = bisect.bisect_right(self._log_versions, version)
        if start == len(self._log_cells):
            flat = np.zeros(0, dtype=np.int64)
        else:
            size = self.grid.size
            chunks = [c if c.dtype != np.uint8 else np.flatnonzero(np.unpackbits(c, count=size))
                      for c in self._log_cells[start:]]
            flat = np.unique(np.concatenate(chunks)).astype(np.int64)
        return BeliefDelta(self.shape, version, self.version, flat, self.grid.reshape(-1)[flat])

    def explored_fraction(self, total_free: int) -> float:
        return self.free_cells / total_free if total_free else 1.0

    def frontier_cells(self) -> np.ndarray:
        """Frontier cells as (x, y) int32 rows."""
        ys, xs = np.nonzero(self.frontier)
        return np.stack([xs, ys], axis=1).astype(np.int32)

    def copy(self) -> "Belief":
        twin = Belief(self.shape)
        twin.grid = self.grid.copy()
        twin.frontier = self.frontier.copy()
        twin.free_cells = self.free_cells
        twin.version = self.version
        twin._log_versions = list(self._log_versions)
        twin._log_cells = list(self._log_cells)
        return twin


def frontier_of(grid: np.ndarray) -> np.ndarray:
    """Frontier mask of a whole grid: free cells with an unknown 8-neighbour."""
    near_unknown = cv2.dilate(cv2.compare(grid, UNKNOWN, cv2.CMP_EQ), _KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.bitwise_and(cv2.compare(grid, FREE, cv2.CMP_EQ), near_unknown).astype(bool)


def merged_frontier(grids: list[np.ndarray]) -> np.ndarray:
    """Frontier mask of the merge of several belief grids (a team's map, e.g. for a privileged
    teacher or a team reward)."""
    merged = grids[0].copy()
    for g in grids[1:]:
        np.maximum(merged, g, out=merged)
    return frontier_of(merged)


def merge_grids(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The merged state of two belief grids (pure; for tests and one-off merges)."""
    return np.maximum(a, b)


# -- wire encoding -------------------------------------------------------------------------------
# A delta travels as the bounding box of its cells, unchanged cells set to UNKNOWN (a no-op under
# max), packed 4 cells per byte and deflated. Scans touch a compact region, so this is ~1 KB a step.

def encode_delta(delta: BeliefDelta) -> bytes:
    h, w = delta.shape
    if delta.indices.size:
        rows, cols = np.divmod(delta.indices, w)
        y0, x0 = int(rows.min()), int(cols.min())
        bh, bw = int(rows.max()) - y0 + 1, int(cols.max()) - x0 + 1
        patch = np.zeros(bh * bw + (-(bh * bw)) % 4, dtype=np.uint8)
        patch[(rows - y0) * bw + (cols - x0)] = delta.values
        q = patch.reshape(-1, 4)
        packed = (q[:, 0] | (q[:, 1] << 2) | (q[:, 2] << 4) | (q[:, 3] << 6)).astype(np.uint8)
        body = zlib.compress(packed.tobytes(), 6)
    else:
        y0 = x0 = bh = bw = 0
        body = b""
    return msgpack.packb(
        {"fmt": DELTA_FORMAT, "shape": [h, w], "base": delta.base_version, "version": delta.version,
         "box": [x0, y0, bw, bh], "cells": body},
        use_bin_type=True,
    )


def decode_delta(data: bytes, shape: tuple[int, int] | None = None) -> BeliefDelta:
    """Inverse of `encode_delta`; any malformed input raises DeltaError (never a partial delta).
    `shape`: the map it must be for (checked before inflating, so a hostile delta claiming a huge
    map cannot make us allocate it); the body never inflates beyond what its box needs."""
    try:
        msg = msgpack.unpackb(data, raw=False)
        if not isinstance(msg, dict) or msg.get("fmt") != DELTA_FORMAT:
            raise DeltaError(f"not a belief delta (format {msg.get('fmt') if isinstance(msg, dict) else '?'})")
        h, w = (int(v) for v in msg["shape"])
        x0, y0, bw, bh = (int(v) for v in msg["box"])
        base, version = int(msg["base"]), int(msg["version"])
        body = msg["cells"]
        if h <= 0 or w <= 0 or bw < 0 or bh < 0 or x0 < 0 or y0 < 0 or x0 + bw > w or y0 + bh > h:
            raise DeltaError(f"delta box {(x0, y0, bw, bh)} does not fit a {w}x{h} map")
        if shape is not None and (h, w) != tuple(shape):
            raise DeltaError(f"delta for a {(h, w)} map, this belief is {tuple(shape)}")
        if not 0 <= base <= version:
            raise DeltaError(f"delta versions out of order: {base} -> {version}")
        if bw * bh == 0:
            empty = np.zeros(0, dtype=np.int64)
            return BeliefDelta((h, w), base, version, empty, empty.astype(np.uint8))
        inflater = zlib.decompressobj()  # bounded: a zlib bomb stops one byte past the box's size
        packed = np.frombuffer(inflater.decompress(body, (bh * bw + 3) // 4 + 1), dtype=np.uint8)
    except DeltaError:
        raise
    except (ValueError, TypeError, KeyError, zlib.error, msgpack.UnpackException) as exc:
        raise DeltaError(f"malformed belief delta: {exc}") from exc
    n = bh * bw
    if packed.size != (n + 3) // 4:
        raise DeltaError(f"delta body holds {packed.size * 4} cells, box needs {n}")
    cells = np.stack([(packed >> s) & 3 for s in (0, 2, 4, 6)], axis=1).reshape(-1)[:n]
    if (cells > OCCUPIED).any():
        raise DeltaError("delta holds an invalid cell state")
    local = np.flatnonzero(cells)
    rows, cols = np.divmod(local, bw)
    flat = (rows + y0) * w + (cols + x0)
    return BeliefDelta((h, w), base, version, flat.astype(np.int64), cells[local].astype(np.uint8))
