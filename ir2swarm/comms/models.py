"""Link models: who can talk to whom, given the ground-truth map and the robot positions.

Two models, both with ``links(free, positions) -> bool[n, n]`` (symmetric, False diagonal):

* :class:`ProximityModel` -- linked iff the euclidean distance is ``<= range_cells`` (walls ignored).
* :class:`PathLossModel` -- the modified log-distance path loss (LDPL) model of the IR2 paper: the
  straight segment between two robots is split into the length that runs through obstacle cells
  (``d_obs``) and the length through free space (``d_free``), and

      PL  = PL0 + [10*gamma_obs*log10(max(d_obs, 1)) + K   if d_obs > 0]
                + [10*gamma*log10(d_free / d0) + X_g         if d_free >= d0]
      P_R = P_T - PL,      linked iff P_R >= threshold.

  ``X_g`` (shadowing) and ``K`` (wall attenuation) are drawn uniformly in [0, 13] dB once per episode
  by :meth:`PathLossModel.resample` unless fixed at construction.

  The obstacle term clamps ``d_obs`` at 1 cell: ``log10`` of a sub-cell obstacle length is negative,
  and without the clamp a segment that merely grazes a wall corner (one sample of a long segment
  in an obstacle, d_obs = 0.5) would get a *smaller* path loss than the same segment in open space.
  For ``d_obs >= 1`` this is exactly the paper formula.

Segment sampling (shared by the vectorised and the naive implementation, bit for bit): a segment of
euclidean length ``L`` between the cell centres is cut into ``m = max(1, ceil(2 L))`` equal pieces
(so one sample per <= 0.5 cell) and sampled at the piece midpoints ``t = (k + 0.5) / m``; a sample at
``(x, y)`` lies in cell ``(floor(y + 0.5), floor(x + 0.5))`` (row, col).  The end points are not
samples, so a robot standing in an obstacle cell does not by itself count as a wall.  Then ``d_obs = L * (#samples in
obstacle cells) / m`` and ``d_free = L - d_obs``.

Distances are in cells, powers in dBm, losses in dB.  Pure numpy, no I/O; randomness only through
the ``numpy.random.Generator`` passed to :meth:`PathLossModel.resample`.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

#: X_g and K are drawn uniformly in [0, SHADOW_MAX_DB] dB once per episode (IR2 paper preset).
SHADOW_MAX_DB = 13.0
#: At most this many cells between two consecutive samples of a segment.
SAMPLE_SPACING = 0.5

__all__ = [
    "SAMPLE_SPACING",
    "SHADOW_MAX_DB",
    "LinkModel",
    "PathLossModel",
    "ProximityModel",
    "make_model",
    "segment_obstacle_split",
    "segment_obstacle_split_naive",
]


class LinkModel(Protocol):
    """What the simulator needs from a communication model."""

    def links(self, free: np.ndarray, positions: np.ndarray) -> np.ndarray: ...

    def resample(self, rng: np.random.Generator) -> None: ...


# ----------------------------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------------------------


def _as_positions(positions: Any) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim == 1 and pos.size == 0:
        pos = pos.reshape(0, 2)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must have shape (n, 2) of (x, y), got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite")
    return pos


def _as_free(free: Any) -> np.ndarray:
    grid = np.asarray(free)
    if grid.ndim != 2:
        raise ValueError(f"free must be a 2-D bool grid, got shape {grid.shape}")
    if grid.dtype != np.bool_:
        grid = grid.astype(bool)
    return grid


def _check_inside(free: np.ndarray, pos: np.ndarray) -> None:
    if pos.shape[0] == 0:
        return
    h, w = free.shape
    cols = np.floor(pos[:, 0] + 0.5)
    rows = np.floor(pos[:, 1] + 0.5)
    bad = (cols < 0) | (cols >= w) | (rows < 0) | (rows >= h)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"robot {i} at (x, y) = {tuple(pos[i])} lies outside the {w}x{h} map")


def _finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


# ----------------------------------------------------------------------------------------------
# segment sampling
# ----------------------------------------------------------------------------------------------


_ARANGE = np.arange(1 << 16, dtype=np.float64)


def _arange(total: int) -> np.ndarray:
    """A cached read-only float64 ``arange(total)`` (saves one pass over the samples per call)."""
    global _ARANGE
    if _ARANGE.shape[0] < total:
        grown = np.arange(max(total, 2 * _ARANGE.shape[0]), dtype=np.float64)
        grown.flags.writeable = False
        _ARANGE = grown
    return _ARANGE[:total]


_ARANGE.flags.writeable = False


def _segment_params(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-segment length, sample count m, sample step and first-sample position (+0.5 for rounding).

    Sample k of a segment lies at ``x0 + (k + 0.5) * dx / m`` and is computed as
    ``(x0 + 0.5 + 0.5 * sx) + k * sx`` with ``sx = dx / m``; adding 0.5 up front turns the
    round-half-up ``floor(x + 0.5)`` into a truncation (all values are >= 0 inside the map).
    """
    dx = b[:, 0] - a[:, 0]
    dy = b[:, 1] - a[:, 1]
    length = np.sqrt(dx * dx + dy * dy)
    m = np.maximum(1.0, np.ceil(length / SAMPLE_SPACING))
    sx = dx / m
    sy = dy / m
    cx = (a[:, 0] + 0.5) + 0.5 * sx
    cy = (a[:, 1] + 0.5) + 0.5 * sy
    return length, m.astype(np.int64), sx, sy, cx, cy


def _split_inputs(free: Any, a: Any, b: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    grid = _as_free(free)
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if a.shape != b.shape:
        raise ValueError(f"segment ends differ in shape: {a.shape} vs {b.shape}")
    for ends in (a, b):
        if ends.size and not np.all(np.isfinite(ends)):
            raise ValueError("segment ends must be finite")
        _check_inside(grid, ends)
    return grid, a, b


def segment_obstacle_split(
    free: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised (d_obs, d_free) for the segments ``a[p] -> b[p]`` (float (P, 2) arrays of (x, y)).

    All samples of all segments go into one concatenated array (np.repeat / cumsum offsets) and are
    looked up with a single gather into ``free``; no Python loop over samples or pairs.  Ends must
    lie inside the map (ValueError otherwise).
    """
    grid, a, b = _split_inputs(free, a, b)
    if a.shape[0] == 0:
        return np.zeros(0), np.zeros(0)
    h, w = grid.shape
    length, m, sx, sy, cx, cy = _segment_params(a, b)
    starts = np.cumsum(m) - m
    total = int(starts[-1] + m[-1])
    k = _arange(total) - np.repeat(starts.astype(np.float64), m)  # sample index within its segment
    xs = np.repeat(sx, m)
    xs *= k
    xs += np.repeat(cx, m)
    ys = np.repeat(sy, m)
    ys *= k
    ys += np.repeat(cy, m)
    # truncation == floor for the values >= 0 here; a value in (-1, 0) can only come from rounding
    # at the map edge and truncates to the edge cell (= clipping), mode="clip" guards the far edges
    flat = ys.astype(np.int64)
    flat *= w
    flat += xs.astype(np.int64)
    free_at = np.take(grid.ravel(), flat, mode="clip")
    n_free = np.add.reduceat(free_at.view(np.uint8), starts, dtype=np.int64)
    d_obs = length * ((m - n_free) / m)
    return d_obs, length - d_obs


def segment_obstacle_split_naive(
    free: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Reference implementation of :func:`segment_obstacle_split`: a Python loop over samples.

    Same per-sample arithmetic, so the two agree bit for bit (samples that land exactly on a cell
    boundary are common for integer positions, so any other rounding order would differ there).
    """
    grid, a, b = _split_inputs(free, a, b)
    h, w = grid.shape
    length, m, sx, sy, cx, cy = _segment_params(a, b)
    d_obs = np.zeros(a.shape[0])
    for p in range(a.shape[0]):
        blocked = 0
        for k in range(int(m[p])):
            col = min(max(math.floor(cx[p] + k * sx[p]), 0), w - 1)
            row = min(max(math.floor(cy[p] + k * sy[p]), 0), h - 1)
            if not grid[row, col]:
                blocked += 1
        d_obs[p] = length[p] * (blocked / int(m[p]))
    return d_obs, length - d_obs


def _symmetric_from_pairs(n: int, values: np.ndarray, diag: Any) -> np.ndarray:
    iu, ju = np.triu_indices(n, 1)
    out = np.empty((n, n), dtype=np.asarray(values).dtype)
    out[iu, ju] = values
    out[ju, iu] = values
    np.fill_diagonal(out, diag)
    return out


# ----------------------------------------------------------------------------------------------
# models
# ----------------------------------------------------------------------------------------------


class ProximityModel:
    """Linked iff the euclidean distance between the robots is ``<= range_cells`` (inclusive)."""

    kind = "proximity"

    def __init__(self, range_cells: float) -> None:
        r = _finite("range_cells", range_cells)
        if r < 0:
            raise ValueError(f"range_cells must be >= 0, got {range_cells!r}")
        self.range_cells = r

    def __repr__(self) -> str:
        return f"ProximityModel(range_cells={self.range_cells})"

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> ProximityModel:
        return make_model("proximity", **cfg)  # type: ignore[return-value]

    def resample(self, rng: np.random.Generator) -> None:
        """Nothing to draw; present so both models share one interface."""

    def links(self, free: np.ndarray | None, positions: np.ndarray) -> np.ndarray:
        """bool[n, n], symmetric, False diagonal.  ``free`` is only used to check the bounds."""
        pos = _as_positions(positions)
        if free is not None:
            _check_inside(_as_free(free), pos)
        d = pos[:, None, :] - pos[None, :, :]
        dist = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
        out = dist <= self.range_cells
        np.fill_diagonal(out, False)
        return out

    naive_links = links  # nothing to vectorise


class PathLossModel:
    """Modified LDPL signal model (see the module docstring); paper preset by default.

    p_t: transmit power [dBm]; threshold: minimum received power for a link [dBm];
    pl0: path loss at the reference distance [dB]; d0: free-space reference distance [cells];
    gamma / gamma_obs: path-loss exponents in free space / through obstacles;
    x_g / k: fixed shadowing / wall attenuation [dB], or None to draw them uniformly in
    [0, SHADOW_MAX_DB] on every :meth:`resample` (once per episode).
    """

    kind = "signal"

    def __init__(
        self,
        p_t: float = -20.0,
        threshold: float = -70.0,
        pl0: float = 31.0,
        d0: float = 35.0,
        gamma: float = 2.0,
        gamma_obs: float = 4.0,
        x_g: float | None = None,
        k: float | None = None,
    ) -> None:
        self.p_t = _finite("p_t", p_t)
        self.threshold = _finite("threshold", threshold)
        self.pl0 = _finite("pl0", pl0)
        self.d0 = _finite("d0", d0)
        if self.d0 <= 0:
            raise ValueError(f"d0 must be > 0, got {d0!r}")
        self.gamma = _finite("gamma", gamma)
        self.gamma_obs = _finite("gamma_obs", gamma_obs)
        if self.gamma < 0 or self.gamma_obs < 0:
            raise ValueError("gamma and gamma_obs must be >= 0")
        self.fixed_x_g = None if x_g is None else _finite("x_g", x_g)
        self.fixed_k = None if k is None else _finite("k", k)
        #: the values in use this episode (None until resample() for a random parameter)
        self.x_g: float | None = self.fixed_x_g
        self.k: float | None = self.fixed_k

    def __repr__(self) -> str:
        return (
            f"PathLossModel(p_t={self.p_t}, threshold={self.threshold}, pl0={self.pl0}, "
            f"d0={self.d0}, gamma={self.gamma}, gamma_obs={self.gamma_obs}, "
            f"x_g={self.fixed_x_g}, k={self.fixed_k})"
        )

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> PathLossModel:
        return make_model("signal", **cfg)  # type: ignore[return-value]

    def resample(self, rng: np.random.Generator) -> None:
        """Draw this episode's X_g and K uniformly in [0, 13] dB (fixed ones are kept).

        Always draws two numbers (X_g first), so the rng stream does not depend on what is fixed.
        """
        xg, kk = rng.uniform(0.0, SHADOW_MAX_DB, size=2)
        self.x_g = float(xg) if self.fixed_x_g is None else self.fixed_x_g
        self.k = float(kk) if self.fixed_k is None else self.fixed_k

    def _shadowing(self, x_g: float | None, k: float | None) -> tuple[float, float]:
        xg = self.x_g if x_g is None else float(x_g)
        kk = self.k if k is None else float(k)
        if xg is None or kk is None:
            raise RuntimeError(
                "PathLossModel: X_g / K are drawn per episode; call resample(rng) first "
                "(or construct the model with x_g=..., k=...)"
            )
        return xg, kk

    def path_loss(
        self,
        d_obs: float | np.ndarray,
        d_free: float | np.ndarray,
        x_g: float | None = None,
        k: float | None = None,
    ) -> float | np.ndarray:
        """PL [dB] for the given obstacle / free-space lengths (scalars or arrays, broadcast).

        ``x_g`` / ``k`` override this episode's values (handy for hand checks).
        """
        xg, kk = self._shadowing(x_g, k)
        scalar = np.ndim(d_obs) == 0 and np.ndim(d_free) == 0
        d_obs_a = np.asarray(d_obs, dtype=np.float64)
        d_free_a = np.asarray(d_free, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            obs = np.where(
                d_obs_a > 0, 10.0 * self.gamma_obs * np.log10(np.maximum(d_obs_a, 1.0)) + kk, 0.0
            )
            fsp = np.where(
                d_free_a >= self.d0,
                10.0 * self.gamma * np.log10(np.maximum(d_free_a, self.d0) / self.d0) + xg,
                0.0,
            )
        pl = self.pl0 + obs + fsp
        return float(pl) if scalar else pl

    def _power_from_split(self, n: int, d_obs: np.ndarray, d_free: np.ndarray) -> np.ndarray:
        pr = self.p_t - np.asarray(self.path_loss(d_obs, d_free), dtype=np.float64).reshape(-1)
        return _symmetric_from_pairs(n, pr, self.p_t)

    def _pairs(self, free: Any, positions: Any) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
        grid = _as_free(free)
        pos = _as_positions(positions)
        _check_inside(grid, pos)
        n = pos.shape[0]
        iu, ju = np.triu_indices(n, 1)
        return grid, n, pos[iu], pos[ju]

    def received_power(self, free: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """float[n, n] received power P_R [dBm], symmetric; the diagonal holds p_t (zero distance)."""
        self._shadowing(None, None)
        grid, n, a, b = self._pairs(free, positions)
        d_obs, d_free = segment_obstacle_split(grid, a, b)
        return self._power_from_split(n, d_obs, d_free)

    def links(self, free: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """bool[n, n]: P_R >= threshold; symmetric, False diagonal."""
        out = self.received_power(free, positions) >= self.threshold
        np.fill_diagonal(out, False)
        return out

    def naive_received_power(self, free: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Reference for :meth:`received_power` (per-pair Python loop over the samples)."""
        self._shadowing(None, None)
        grid, n, a, b = self._pairs(free, positions)
        d_obs, d_free = segment_obstacle_split_naive(grid, a, b)
        return self._power_from_split(n, d_obs, d_free)

    def naive_links(self, free: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Reference for :meth:`links`, for tests and the benchmark."""
        out = self.naive_received_power(free, positions) >= self.threshold
        np.fill_diagonal(out, False)
        return out


_MODEL_PARAMS: dict[str, tuple[str, ...]] = {
    "proximity": ("range_cells",),
    "signal": ("p_t", "threshold", "pl0", "d0", "gamma", "gamma_obs", "x_g", "k"),
}
_ALIASES = {"range": "range_cells"}


def make_model(kind: str, **params: Any) -> ProximityModel | PathLossModel:
    """Build a link model from config values.

    ``make_model("proximity", range=...)`` (or ``range_cells=...``) and
    ``make_model("signal", p_t=..., threshold=..., pl0=..., d0=..., gamma=..., gamma_obs=...,
    x_g=..., k=...)`` (all optional: paper preset).  Raises ValueError naming an unknown kind, an
    unknown or missing key, or a bad value.
    """
    if kind not in _MODEL_PARAMS:
        raise ValueError(f"unknown comms model kind {kind!r}; expected one of {sorted(_MODEL_PARAMS)}")
    allowed = _MODEL_PARAMS[kind]
    clean: dict[str, Any] = {}
    for key, value in params.items():
        name = _ALIASES.get(key, key) if kind == "proximity" else key
        if name not in allowed:
            raise ValueError(
                f"unknown parameter {key!r} for comms model {kind!r}; allowed: {list(allowed)}"
            )
        if name in clean:
            raise ValueError(f"parameter {name!r} given twice for comms model {kind!r}")
        clean[name] = value
    if kind == "proximity":
        if "range_cells" not in clean:
            raise ValueError("comms model 'proximity' needs parameter 'range' (range_cells)")
        return ProximityModel(**clean)
    return PathLossModel(**clean)
