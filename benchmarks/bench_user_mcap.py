"""MCAP chunk compression and chunk size for replay's output: CPU time to write and file size, per setting.

The messages are the ones ``aerotrack-replay`` writes with its default outputs for a bundled bag (every
output topic; the label image and rgb8 overlay are most of the bytes). Each setting rewrites all of them
through ``BagWriter``; settings alternate over ``--repeats`` rounds and the least CPU time counts.

    .venv/bin/python benchmarks/bench_user_mcap.py [--bag bags/light_pan.mcap] [--repeats 3]
Prints JSON and writes benchmarks/results/user_mcap.json and user_mcap.png.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from aerotrack_ros.bag import BagWriter, open_bag
from aerotrack_ros.messages import typestore

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"
SETTINGS = [("zstd", 256 << 10), ("zstd", 1 << 20), ("zstd", 4 << 20), ("lz4", 256 << 10), ("lz4", 1 << 20),
            ("lz4", 4 << 20), ("none", 1 << 20)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bag", default=str(ROOT / "bags" / "light_pan.mcap"))
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "replayed.mcap"
        subprocess.run([sys.executable, "-m", "aerotrack_ros.cli.replay", a.bag, "-o", str(src), "--no-progress"],
                       check=True, capture_output=True, cwd=ROOT)
        with open_bag(src) as r:
            topics = r.list_topics()
            msgs = [(m.topic, m.log_time_ns, bytes(m.data)) for m in r.messages(list(topics), decode=False)]
        store = typestore()
        cpu: dict[str, list[float]] = {}
        size: dict[str, int] = {}
        for _ in range(a.repeats):
            for comp, chunk in SETTINGS:
                key = f"{comp} {chunk >> 10} KiB"
                out = Path(tmp) / "o.mcap"
                t0 = time.process_time()
                with BagWriter(out, typestore=store, compression=comp, chunk_size=chunk, overwrite=True) as w:
                    for name, ty in topics.items():
                        w.add_topic(name, ty)
                    for name, t, data in msgs:
                        w.write(name, t, data)
                cpu.setdefault(key, []).append(time.process_time() - t0)
                size[key] = out.stat().st_size
    n_frames = sum(1 for name, _, _ in msgs if name.endswith("/instances"))
    res = {"bag": Path(a.bag).name, "frames": n_frames, "messages": len(msgs),
           "payload_mb": round(sum(len(d) for _, _, d in msgs) / 1e6, 1), "load_avg": os.getloadavg(),
           "settings": {k: {"cpu_ms_per_frame": round(1e3 * min(v) / n_frames, 3), "file_mb": round(size[k] / 1e6, 2)}
                        for k, v in cpu.items()}}
    print(json.dumps(res, indent=1))
    OUT.mkdir(exist_ok=True)
    (OUT / "user_mcap.json").write_text(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    keys = list(res["settings"])
    ax.bar(keys, [res["settings"][k]["cpu_ms_per_frame"] for k in keys])
    for i, k in enumerate(keys):
        ax.text(i, res["settings"][k]["cpu_ms_per_frame"], f"{res['settings'][k]['file_mb']:.0f} MB", ha="center",
                va="bottom", fontsize=8)
    ax.set_ylabel("CPU ms per frame to write")
    ax.set_title(f"replay output MCAP, {res['bag']} default outputs ({res['payload_mb']:.0f} MB of messages)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "user_mcap.png", dpi=110)


if __name__ == "__main__":
    main()
