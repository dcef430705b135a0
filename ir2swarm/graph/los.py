"""Line-of-sight queries of the graph: the segment test lives in ir2swarm.geometry (motion uses it too)."""

from __future__ import annotations

import numpy as np

from ir2swarm.geometry import segments_clear

__all__ = ["segments_clear", "visible_knn"]


def visible_knn(free: np.ndarray, src: np.ndarray, dst: np.ndarray, k: int, max_len: float) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) index pairs: dst[j] is one of the k nearest points to src[i] (itself excluded,
    at most max_len away) and the segment between them is clear."""
    src, dst = np.asarray(src, np.int64).reshape(-1, 2), np.asarray(dst, np.int64).reshape(-1, 2)
    if len(src) == 0 or len(dst) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d2 = ((src[:, None, :] - dst[None, :, :]) ** 2).sum(-1).astype(float)
    d2[(d2 == 0) | (d2 > max_len**2)] = np.inf
    kk = min(k, len(dst))
    nearest = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
    rows, cols = np.repeat(np.arange(len(src)), kk), nearest.ravel()
    ok = np.isfinite(d2[rows, cols])
    rows, cols = rows[ok], cols[ok]
    seen = segments_clear(free, src[rows], dst[cols])
    return rows[seen], cols[seen]
