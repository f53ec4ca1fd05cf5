"""The paper's Table 1 layout: per-category HOTA, then overall (GT-track weighted) mAP, DetA, AssA, Mask J, HOTA.

Written as Markdown, JSON and a PNG (matplotlib Agg) from a METRICS dict; a category with neither
GT nor predictions shows "-".
"""

from __future__ import annotations

import json
from pathlib import Path

from aerotrack_ros.outputs import atomic, write_text

OVERALL_KEYS = ("mAP", "DetA", "AssA", "MaskJ", "HOTA")
OVERALL_LABELS = {"MaskJ": "Mask J"}


def _empty(row: dict) -> bool:
    return row["gt_tracks"] == 0 and row["pred_tracks"] == 0


def table1(metrics: dict, model: str, **info: object) -> dict:
    """One Table 1 row (``model``) from METRICS (values in percent, None where undefined)."""
    per = {name: (None if _empty(row) else row["HOTA"]) for name, row in metrics["per_category"].items()}
    return {"model": model, **info,
            "per_category_HOTA": per,
            "overall": {k: metrics["overall"][k] for k in OVERALL_KEYS},
            "gt_tracks": {name: row["gt_tracks"] for name, row in metrics["per_category"].items()},
            "pred_tracks": {name: row["pred_tracks"] for name, row in metrics["per_category"].items()},
            "total_gt_tracks": metrics["overall"]["gt_tracks"]}


def _cell(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def to_markdown(t: dict) -> str:
    cats = list(t["per_category_HOTA"])
    head = ["Model", *cats, *(OVERALL_LABELS.get(k, k) for k in OVERALL_KEYS)]
    row = [t["model"], *(_cell(t["per_category_HOTA"][c]) for c in cats), *(_cell(t["overall"][k]) for k in OVERALL_KEYS)]
    gts = ["GT tracks", *(str(t["gt_tracks"][c]) for c in cats), *([""] * (len(OVERALL_KEYS) - 1)),
           str(t["total_gt_tracks"])]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|",
             "| " + " | ".join(row) + " |", "| " + " | ".join(gts) + " |", ""]
    notes = [f"{k}: {t[k]}" for k in ("dataset", "protocol", "videos", "runs") if k in t]
    lines.append("Per-category columns: HOTA. Overall: categories weighted by their non-crowd GT tracks; "
                 "'-' = neither GT nor predictions. " + "; ".join(notes))
    return "\n".join(lines) + "\n"


def plot(t: dict, path: str | Path) -> None:
    """The row as a table on top of a bar chart of the per-category HOTA and the overall metrics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cats = list(t["per_category_HOTA"])
    labels = cats + [f"overall {OVERALL_LABELS.get(k, k)}" for k in OVERALL_KEYS]
    vals = [t["per_category_HOTA"][c] for c in cats] + [t["overall"][k] for k in OVERALL_KEYS]
    fig, (ax_t, ax_b) = plt.subplots(2, 1, figsize=(max(7.0, 0.75 * len(labels)), 5.2),
                                     gridspec_kw={"height_ratios": [1, 3]})
    ax_t.axis("off")
    cols = cats + [OVERALL_LABELS.get(k, k) for k in OVERALL_KEYS]
    tab = ax_t.table(cellText=[[_cell(v) for v in vals]], colLabels=cols, rowLabels=[t["model"]],
                     loc="center", cellLoc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(7)
    colors = ["tab:blue"] * len(cats) + ["tab:orange"] * len(OVERALL_KEYS)
    ax_b.bar(range(len(labels)), [v or 0.0 for v in vals], color=colors)
    for i, v in enumerate(vals):
        ax_b.text(i, (v or 0.0) + 1, _cell(v), ha="center", fontsize=7)
    ax_b.set_xticks(range(len(labels)), labels, rotation=40, ha="right", fontsize=8)
    ax_b.set_ylim(0, 105)
    ax_b.set_ylabel("%")
    ax_b.set_title(f"{t['model']}: per-category HOTA (blue), overall GT-track weighted (orange)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def write(t: dict, stem: str | Path) -> list[Path]:
    """STEM.md, STEM.json, STEM.png."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    md, js, png = (stem.with_name(stem.name + s) for s in (".md", ".json", ".png"))
    write_text(md, to_markdown(t))
    write_text(js, json.dumps(t, indent=2))
    with atomic(png) as tmp:
        plot(t, tmp)
    return [md, js, png]
