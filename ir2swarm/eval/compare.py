"""Side-by-side comparison of evaluation results, in the style of the paper's ablation table."""

from __future__ import annotations

from pathlib import Path


def _fmt(value, digits=1, std=None) -> str:
    if value is None:
        return "-"
    text = f"{value:.{digits}f}"
    return f"{text} (±{std:.0f})" if std is not None else text


def label_of(result: dict, path: str) -> str:
    return result.get("label") or result.get("planner") or Path(path).stem


def comparison_rows(results: list[tuple[str, dict]]) -> list[list[str]]:
    rows = [["Planner", "Episodes", "S(%)", "Steps", "D (cells)", "D success-only", "D/floor", "Map std (%)", "Connected", "Plan ms"]]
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
