"""Frame-path threads: replay fps with ``threads`` 1 (serial) vs 2 and 3 (decode / engine / encode pipelined,
OpenCV threads), on the bundled bags, alternating runs in one session; plus output equality.

    .venv/bin/python benchmarks/bench_threads.py [--repeats 2]
Prints JSON and writes benchmarks/results/threads.json and threads.png.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"
BAGS = ["light_pan.mcap", "dense.mcap"]


def run(bag: str, threads: int, out: Path) -> tuple[float, bytes]:
    cmd = [sys.executable, "-m", "aerotrack_ros.cli.replay", str(ROOT / "bags" / bag), "-o", str(out / "o.mcap"),
           "--ytvis", str(out / "r.json"), "--no-progress", "-p", f"threads:={threads}"]
    r = subprocess.run(cmd, cwd=ROOT, check=False, capture_output=True, text=True)
    if r.returncode not in (0, 4):
        raise SystemExit(r.stderr)
    fps = float(re.search(r"= ([0-9.]+) fps", r.stdout).group(1))  # type: ignore[union-attr]
    return fps, (out / "o.mcap").read_bytes()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    res: dict = {"cpus": os.cpu_count(), "bags": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for bag in BAGS:
            fps: dict[int, list[float]] = {1: [], 2: [], 3: []}
            outputs: dict[int, bytes] = {}
            for _ in range(a.repeats):
                for t, runs in fps.items():  # alternate, so load changes hit every setting alike
                    f, data = run(bag, t, Path(tmp))
                    runs.append(f)
                    outputs[t] = data
            best = {t: max(v) for t, v in fps.items()}
            res["bags"][bag] = {"fps": fps, "best_fps": best,
                                "ratio_2_vs_1": round(best[2] / best[1], 3), "ratio_3_vs_1": round(best[3] / best[1], 3),
                                "outputs_identical": outputs[1] == outputs[2] == outputs[3]}
    res["load_avg"] = os.getloadavg()
    print(json.dumps(res, indent=1))
    OUT.mkdir(exist_ok=True)
    (OUT / "threads.json").write_text(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    width = 0.25
    for k, t in enumerate((1, 2, 3)):
        vals = [res["bags"][b]["best_fps"][t] for b in BAGS]
        ax.bar([i + (k - 1) * width for i in range(len(BAGS))], vals, width, label=f"threads {t}")
    ax.set_xticks(range(len(BAGS)), BAGS)
    ax.set_ylabel("replay frames/s (best of runs)")
    ax.set_title("frame path threads: " + ", ".join(f"{b} x{res['bags'][b]['ratio_2_vs_1']:.2f} (2 vs 1)"
                                                     for b in BAGS), fontsize=8)
    ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "threads.png", dpi=120)


if __name__ == "__main__":
    main()
