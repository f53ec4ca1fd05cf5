"""Human-readable table and bar-chart of the metrics dict."""

from __future__ import annotations

from pathlib import Path

TABLE_KEYS = ("HOTA", "DetA", "AssA", "mAP", "AP50", "AP75", "MaskJ", "IDF1", "LocA")


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def format_table(metrics: dict) -> str:
    """Per-category rows then the GT-track-weighted overall row, fixed-width columns; identity persistence
    beside IDF1: predicted tracks per GT track (``pred/GT``, 1.00 = one track per object) and ID switches."""
    names = list(metrics["per_category"]) + ["overall"]
    width = max(12, *(len(n) for n in names)) + 2
    head = (f"{'category':<{width}}" + "".join(f"{k:>8}" for k in TABLE_KEYS)
            + f"{'GT':>7}{'pred':>7}{'pred/GT':>9}{'IDSW':>7}")
    lines = [head, "-" * len(head)]
    rows = list(metrics["per_category"].items()) + [("overall", metrics["overall"])]
    for i, (name, row) in enumerate(rows):
        if i == len(rows) - 1:
            lines.append("-" * len(head))
        empty = row["gt_tracks"] == 0 and row["pred_tracks"] == 0  # nothing to score: show "-" not 0
        cells = "".join(f"{_cell(None if empty else row.get(k)):>8}" for k in TABLE_KEYS)
        per_gt = row.get("tracks_per_gt")
        persist = f"{'-' if per_gt is None else f'{per_gt:.2f}':>9}{row.get('IDSW', '-'):>7}"
        lines.append(f"{name:<{width}}{cells}{row['gt_tracks']:>7}{row['pred_tracks']:>7}{persist}")
    return "\n".join(lines)


def plot_bars(metrics: dict, path: str | Path, keys: tuple[str, ...] = ("HOTA", "DetA", "AssA", "mAP", "MaskJ")) -> None:
    """Grouped bar chart (one group per category + overall) saved as PNG (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = list(metrics["per_category"].items()) + [("overall", metrics["overall"])]
    x = np.arange(len(rows))
    bar = 0.8 / len(keys)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(rows)), 4.0))
    for k, key in enumerate(keys):
        vals = [row.get(key) or 0.0 for _, row in rows]
        ax.bar(x + (k - (len(keys) - 1) / 2) * bar, vals, bar, label=key)
    ax.set_xticks(x, [f"{n}\n({r['gt_tracks']} GT)" for n, r in rows], fontsize=8)
    ax.set_ylabel("%")
    ax.set_ylim(0, 100)
    ax.legend(ncol=len(keys), fontsize=8, loc="upper right")
    ax.set_title("AeroVIS metrics per category (overall = GT-track weighted)")
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
