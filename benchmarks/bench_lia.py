"""LIA cost per frame: association frames (all local ids new) and refresh frames, local × bank sizes.

Run: .venv/bin/python benchmarks/bench_lia.py   → prints JSON, writes benchmarks/results/lia.{json,png}
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from aerotrack_ros.core.lia import LIA, LIAConfig

SIZE = (2160, 3840)


def boxes(rng: np.random.Generator, n: int) -> dict[int, tuple[float, float, float, float]]:
    xy = rng.uniform([0, 0], [SIZE[1] - 40, SIZE[0] - 40], size=(n, 2))
    wh = rng.uniform(6, 40, size=(n, 2))
    return {i + 1: (x, y, x + w, y + h) for i, ((x, y), (w, h)) in enumerate(zip(xy, wh, strict=True))}


def measure(n_local: int, n_bank: int, repeats: int = 5) -> dict:
    rng = np.random.default_rng(0)
    assoc, refresh = [], []
    for _ in range(repeats):
        lia = LIA(LIAConfig(t_lost=5), SIZE)
        bank = boxes(rng, n_bank)
        lia.assign(0, bank)
        lia.end_segment(0)
        # jitter half of the bank into the new segment's local ids, the rest are new objects
        cur = boxes(rng, n_local)
        keys = list(bank)[: n_local // 2]
        for j, k in enumerate(keys):
            x1, y1, x2, y2 = bank[k]
            d = rng.normal(0, 2, 2)
            cur[j + 1] = (x1 + d[0], y1 + d[1], x2 + d[0], y2 + d[1])
        t0 = time.perf_counter()
        lia.assign(1, cur)
        assoc.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        lia.assign(1, cur)
        refresh.append(time.perf_counter() - t0)
    return {
        "local_ids": n_local,
        "bank_tracks": n_bank,
        "association_frame_ms": 1e3 * float(np.median(assoc)),
        "refresh_frame_ms": 1e3 * float(np.median(refresh)),
    }


def main() -> int:
    rows = [measure(n, b) for n, b in [(10, 20), (50, 100), (200, 400), (500, 1000), (1000, 2000)]]
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "lia.json").write_text(json.dumps(rows, indent=2))
    print(json.dumps(rows, indent=2))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        x = [r["local_ids"] * r["bank_tracks"] for r in rows]
        ax.loglog(x, [r["association_frame_ms"] for r in rows], "o-", label="association frame")
        ax.loglog(x, [r["refresh_frame_ms"] for r in rows], "s-", label="refresh frame")
        ax.set_xlabel("local ids × bank tracks")
        ax.set_ylabel("ms / frame")
        ax.set_title("LIA cost per frame")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "lia.png", dpi=120)
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
