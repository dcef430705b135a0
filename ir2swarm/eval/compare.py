"""Side-by-side comparison of evaluation results, in the style of the paper's ablation table."""

from __future__ import annotations

import math
from pathlib import Path


def _fmt(value, digits=1, std=None) -> str:
    if value is None:
        return "-"
    text = f"{value:.{digits}f}"
    return f"{text} (±{std:.0f})" if std is not None else text


def label_of(result: dict, path: str) -> str:
    return result.get("label") or result.get("planner") or Path(path).stem


def comparison_rows(results: list[tuple[str, dict]]) -> list[list[str]]:
    rows = [["Planner", "Episodes", "S(%)", "Steps", "D (cells)", "D success-only", "D/floor", "Map std (%)", "Connected", "Alone max", "Failed unshared/unexplored", "Plan ms"]]
    for label, res in results:
        s = res["summary"]
        rows.append([
            label,
            str(s["episodes"]),
            _fmt(100 * s["success_rate"]),
            _fmt(s["steps_mean"]),
            _fmt(s["distance_max_mean"], 0, s["distance_max_std"]),
            _fmt(s.get("distance_max_mean_success"), 0, s.get("distance_max_std_success")),
            _fmt(s.get("distance_over_floor_mean"), 2),
            _fmt(s.get("map_area_std_mean"), 2),
            _fmt(s.get("connected_fraction_mean"), 2),
            _fmt(s.get("alone_max_mean"), 1),
            "-" if s.get("failed_unshared") is None else f"{s['failed_unshared']}/{s['failed_unexplored']}",
            _fmt(s["plan_ms_median"], 2),
        ])
    return rows


def format_table(rows: list[list[str]]) -> str:
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = []
    for i, row in enumerate(rows):
        lines.append("  ".join(cell.ljust(w) if c == 0 else cell.rjust(w) for c, (cell, w) in enumerate(zip(row, widths))))
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def write_chart(results: list[tuple[str, dict]], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [label for label, _ in results]
    summaries = [res["summary"] for _, res in results]
    panels = [
        ("Success rate (%)", [100 * s["success_rate"] for s in summaries], None),
        ("Steps", [s["steps_mean"] for s in summaries], None),
        ("Max distance D (cells)", [s["distance_max_mean"] for s in summaries], [s["distance_max_std"] for s in summaries]),
        ("Planning ms / decision", [s["plan_ms_median"] for s in summaries], None),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6))
    for ax, (title, values, err) in zip(axes, panels):
        ax.bar(labels, values, yerr=err, capsize=4, color=[f"C{i}" for i in range(len(labels))])
        ax.set_title(title)
        ax.tick_params(axis="x", rotation=20)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pooled_by_label(results: list[tuple[str, dict]]) -> list[tuple[str, list[dict]]]:
    """Episodes of the results that share a label, together (e.g. one planner's runs over several
    eval seeds), labels in first-seen order."""
    groups: dict[str, list[dict]] = {}
    for label, res in results:
        groups.setdefault(label, []).extend(res.get("episodes", []))
    return list(groups.items())


def _episode_key(ep: dict) -> tuple:
    return (ep.get("map"), ep.get("seed"))


def mcnemar_p(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value: how likely so uneven a split of the discordant episodes
    (one side succeeded, the other failed) is if both sides succeed equally often (a fair coin)."""
    n, k = only_a + only_b, min(only_a, only_b)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n)


def paired_rows(groups: list[tuple[str, list[dict]]]) -> list[list[str]]:
    """Each group against the first on the episodes both ran (same map and seed): the mean of the
    per-episode difference in D (distance_max, failures included, as in distance_max_mean) with
    its standard error and a normal 95 % interval, the relative difference of the means, on how
    many episodes each was shorter, both success counts, the episodes only one side finished
    ("Only ok": this one's, then the first's) and their exact McNemar p-value. Two planners' D on
    one map set differ far less than D across maps, so pairing shows whether a gap in the means is
    more than noise; the McNemar test does the same for success."""
    import numpy as np

    ref_label, ref_eps = groups[0]
    ref = {_episode_key(e): e for e in ref_eps}
    rows = [["Planner", "vs", "Paired", "dD mean", "SE", "95% interval", "dD/D", "Shorter", "Longer",
             "Successes", "Only ok", "McNemar p"]]
    for label, eps in groups[1:]:
        pairs = [(ref[k], e) for e in eps if (k := _episode_key(e)) in ref]
        if not pairs:
            rows.append([label, ref_label, "0", "-", "-", "-", "-", "-", "-", "-", "-", "-"])
            continue
        a = np.array([p[0]["distance_max"] for p in pairs], float)
        b = np.array([p[1]["distance_max"] for p in pairs], float)
        d = b - a
        se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan")
        only_new = sum(bool(e["success"]) and not bool(r["success"]) for r, e in pairs)
        only_ref = sum(bool(r["success"]) and not bool(e["success"]) for r, e in pairs)
        rows.append([
            label, ref_label, str(len(d)), f"{d.mean():+.1f}", f"{se:.1f}",
            f"[{d.mean() - 1.96 * se:+.0f}, {d.mean() + 1.96 * se:+.0f}]",
            f"{100 * (b.mean() / a.mean() - 1):+.1f} %", str(int((d < 0).sum())), str(int((d > 0).sum())),
            f"{sum(bool(p[1]['success']) for p in pairs)} vs {sum(bool(p[0]['success']) for p in pairs)}",
            f"{only_new} vs {only_ref}", f"{mcnemar_p(only_new, only_ref):.3f}",
        ])
    return rows
