"""Replay memory over a long bag: RSS of ``aerotrack-replay`` stays flat after warm-up (results are kept per
track, sparse, and written track by track; the MCAP is written in chunks).

A bundled bag is looped into a 30,000-frame bag (JPEG frames, its detections re-stamped) in a temporary
folder; replay runs on it as its own process while its RSS is read from /proc twice a second.

    .venv/bin/python benchmarks/bench_replay_memory.py [--frames 30000] [--bag bags/raw_short.mcap]
Prints JSON and writes benchmarks/results/replay_memory.json and replay_memory.png.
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

from scenes import check_params  # (this folder: the script's own)

from aerotrack_ros.bag import (
    BagWriter,
    detections_from_msg,
    image_to_rgb,
    make_compressed_msg,
    make_detections_msg,
    make_string_msg,
    open_bag,
    stamp_to_ns,
)
from aerotrack_ros.bag.names import COMPRESSED_TYPE, DETECTIONS_TYPE, IMAGE_TYPES, STRING_TYPE

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"


def looped_bag(src: Path, dst: Path, frames: int) -> int:
    with open_bag(src) as r:
        topics = r.list_topics()
        image = next(t for t, ty in topics.items() if ty in IMAGE_TYPES)
        imgs, dets, query = [], {}, None
        for m in r.messages():
            if m.topic == image:
                imgs.append((stamp_to_ns(m.msg.header.stamp), image_to_rgb(m.msg)))
            elif m.topic == "/detections":
                s, d = detections_from_msg(m.msg)
                dets[s] = d
            elif m.topic == "/aerotrack/query":
                query = str(m.msg.data)
    period = imgs[1][0] - imgs[0][0]
    span = imgs[-1][0] - imgs[0][0] + period
    with BagWriter(dst, chunk_size=4 * 2**20) as w:
        w.add_topic("/camera/image_raw/compressed", COMPRESSED_TYPE)
        w.add_topic("/detections", DETECTIONS_TYPE)
        w.add_topic("/aerotrack/query", STRING_TYPE)
        w.write("/aerotrack/query", imgs[0][0] - 1, make_string_msg(w.typestore, query or "car"))
        encoded = [make_compressed_msg(w.typestore, rgb, s, "camera") for s, rgb in imgs]
        for i in range(frames):
            loop, k = divmod(i, len(imgs))
            stamp = imgs[k][0] + loop * span
            msg = encoded[k]
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            w.write("/camera/image_raw/compressed", stamp, msg)
            if imgs[k][0] in dets:
                w.write("/detections", stamp + 1, make_detections_msg(w.typestore, dets[imgs[k][0]], stamp))
    return frames


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=30_000)
    ap.add_argument("--bag", default=str(ROOT / "bags" / "raw_short.mcap"))
    ap.add_argument("-p", dest="params", action="append", default=[], help="replay parameter name:=value")
    a = ap.parse_args()
    check_params(a.params)  # a bad -p: one line, before any run
    page = os.sysconf("SC_PAGE_SIZE")
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "long.mcap"
        t0 = time.monotonic()
        looped_bag(Path(a.bag), bag, a.frames)
        build_s = time.monotonic() - t0
        proc = subprocess.Popen([sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), "-o",
                                 str(Path(tmp) / "o.mcap"), "--ytvis", str(Path(tmp) / "r.json"), "--no-progress",
                                 *[x for p in a.params for x in ("-p", p)]],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        samples: list[tuple[float, float]] = []
        t0 = time.monotonic()
        while proc.poll() is None:
            try:
                with open(f"/proc/{proc.pid}/statm") as fh:
                    samples.append((round(time.monotonic() - t0, 1), int(fh.read().split()[1]) * page / 2**20))
            except (OSError, IndexError):
                break
            time.sleep(0.5)
        stdout, stderr = proc.communicate()
        out_mb = (Path(tmp) / "o.mcap").stat().st_size / 2**20 if (Path(tmp) / "o.mcap").exists() else 0
        json_mb = (Path(tmp) / "r.json").stat().st_size / 2**20 if (Path(tmp) / "r.json").exists() else 0
    wall = samples[-1][0] if samples else 0.0
    warm = [r for t, r in samples if t >= 0.2 * wall]
    # RSS saws up and down with each MCAP chunk and zstd frame: compare the median of the first fifth after
    # warm-up (20-36 % of the run) with the median of the last fifth (84-100 %)
    early = sorted(r for t, r in samples if 0.2 * wall <= t < 0.36 * wall)
    late = sorted(r for t, r in samples if t >= 0.84 * wall)
    growth = (late[len(late) // 2] - early[len(early) // 2]) / early[len(early) // 2] if early and late else 0.0
    res = {"frames": a.frames, "bag": Path(a.bag).name, "params": a.params, "replay_rc": proc.returncode,
           "replay_summary": stdout.strip().splitlines()[:1], "build_bag_s": round(build_s, 1),
           "replay_wall_s": wall, "rss_mb_start": round(samples[0][1], 1) if samples else None,
           "rss_mb_after_warmup": round(warm[0], 1) if warm else None,
           "rss_mb_median_early": early[len(early) // 2] if early else None,
           "rss_mb_median_late": late[len(late) // 2] if late else None,
           "rss_mb_max_after_warmup": round(max(warm), 1) if warm else None,
           "rss_growth_after_warmup": round(growth, 4), "flat": growth <= 0.05,
           "output_mcap_mb": round(out_mb, 1), "results_json_mb": round(json_mb, 1),
           "samples": [(t, round(r, 1)) for t, r in samples], "load_avg": os.getloadavg()}
    if proc.returncode not in (0, 4):
        res["stderr"] = stderr[-500:]
    print(json.dumps({k: v for k, v in res.items() if k != "samples"}, indent=1))
    OUT.mkdir(exist_ok=True)
    (OUT / "replay_memory.json").write_text(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot([t for t, _ in samples], [r for _, r in samples])
    ax.set_xlabel("replay wall time (s)")
    ax.set_ylabel("replay RSS (MB)")
    ax.set_ylim(bottom=0)
    ax.set_title(f"replay of a {a.frames}-frame bag: RSS median, last vs first fifth after warm-up {100 * growth:+.1f} %", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "replay_memory.png", dpi=120)


if __name__ == "__main__":
    main()
