"""The learning curve of a training log: return, success and D (training and validation) over wall time."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def _rolling(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) == 0:
        return values
    kernel = np.ones(min(window, len(values))) / min(window, len(values))
    return np.convolve(values, kernel, mode="valid")


def plot_log(log_csv: str | Path, out_png: str | Path, window: int = 20) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(log_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    train = [r for r in rows if r["phase"] in ("bc", "sac")]
    val = [r for r in rows if r["phase"] == "val"]
    t = np.array([float(r["wall_s"]) for r in train]) / 60
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, key, label in ((axes[0], "return", "episode return (mean per robot)"), (axes[1], "success", "success"),
                           (axes[2], "distance_max", "D (cells)")):
        y = np.array([float(r[key]) for r in train])
        if len(y):
            ax.plot(t, y, ".", alpha=0.2, color="tab:blue")
            tr = t[len(t) - len(_rolling(y, window)):]
            ax.plot(tr, _rolling(y, window), color="tab:blue", label=f"training ({window}-episode mean)")
        ax.set_title(label)
        ax.set_xlabel("wall time (min)")
    if val:
        tv = np.array([float(r["wall_s"]) for r in val]) / 60
        axes[1].plot(tv, [float(r["val_success"]) for r in val], "o-", color="tab:orange", label="validation (greedy)")
        axes[2].plot(tv, [float(r["val_distance"]) for r in val], "o-", color="tab:orange", label="validation (greedy)")
        ref = [float(r["teacher_val_distance"]) for r in val if r.get("teacher_val_distance")]
        if ref:
            axes[2].axhline(ref[-1], color="tab:green", ls="--", label="teacher on the validation maps")
    phases = [(float(r["wall_s"]) / 60, r["phase"]) for r in train]
    for (t0, p0), (t1, p1) in zip(phases, phases[1:]):
        if p0 != p1:
            for ax in axes:
                ax.axvline(t1, color="gray", lw=0.8, ls=":")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png, dpi=80)
    plt.close(fig)
    return Path(out_png)
