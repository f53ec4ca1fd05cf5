"""``aerotrack-replay`` as users run it, against the decode + DIS floor measured in the same run.

Per bag, three commands as subprocesses, alternated over ``--repeats`` rounds (a shared host moves them alike):

- ``floor``: read the bag, deserialise and decode every image, gray + one DIS flow (ULTRAFAST) per frame:
  what no implementation of this design avoids (this file run with ``--floor BAG``);
- ``default``: ``aerotrack-replay BAG --output O.mcap --ytvis R.json`` (every output topic);
- ``ytvis``: ``aerotrack-replay BAG --ytvis R.json`` (the YouTube-VIS results only).

Each is timed in CPU seconds of the child process (``resource.getrusage(RUSAGE_CHILDREN)``: user + sys,
OpenCV's threads included; start-up included, as a user pays it) and wall seconds. ``ratio`` = least CPU of
the command over least CPU of the floor, over the rounds; ``ratio_per_round`` the same within each round.
``ratio_after_start``: the same per frame after start-up, i.e. with a run of each command on the first frame
only (``--max-frames 1``: imports, typestore, pipeline, the first frame) taken off both; on the short bundled
bags start-up is a large share of the floor's time.
Bags: the bundled ``light_pan`` (about 20 objects) and ``dense`` (about 60), and two ``aerotrack-generate-bag``
scenes with other seeds (``gen_light`` about 20 objects, ``gen_dense`` about 60).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_user_replay.py [--repeats 3] [--bags light_pan dense ...]
Prints JSON and writes benchmarks/results/user_replay.json and user_replay.png.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = Path(__file__).resolve().parent / "results"
BUNDLED = {"light_pan": ROOT / "bags" / "light_pan.mcap", "dense": ROOT / "bags" / "dense.mcap"}
GENERATED = {  # aerotrack-generate-bag scenes (seeds other than the bundled bags')
    "gen_light": ["--preset", "light_pan", "--seed", "11", "--frames", "150"],
    "gen_dense": ["--preset", "dense", "--seed", "12", "--frames", "120"],
}
MODES = ("floor", "default", "ytvis")
FIRST = 1  # frames of the start-up runs (``--max-frames``): start-up and the first frame


def generate(name: str, tmp: Path) -> Path:
    """The ``aerotrack-generate-bag`` scene ``name`` (JPEG q75, as the bundled bags) under ``tmp``."""
    bag = tmp / f"{name}.mcap"
    subprocess.run([sys.executable, "-m", "aerotrack_ros.sim.cli", *GENERATED[name], "--compressed", "jpeg",
                    "--jpeg-quality", "75", "--out", str(bag)], cwd=ROOT, check=True, capture_output=True)
    return bag


def bench_bags(names: list[str], tmp: Path) -> dict[str, Path]:
    """name -> bag: the bundled ones as they are, the generated ones made under ``tmp``."""
    return {b: BUNDLED[b] if b in BUNDLED else generate(b, tmp) for b in names}


def floor(bag: str, max_frames: int = 0) -> None:
    """The floor command: decode + gray + DIS on every image of ``bag``; prints its frames and loop CPU s."""
    import cv2

    from aerotrack_ros.bag import image_to_rgb, open_bag
    from aerotrack_ros.bag.names import IMAGE_TYPES
    from aerotrack_ros.messages import typestore

    store = typestore()
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)
    prev, n = None, 0
    t0 = time.process_time()
    with open_bag(bag) as r:
        image = next(t for t, ty in r.list_topics().items() if ty in IMAGE_TYPES)
        for m in r.messages([image], decode=False):
            if max_frames and n >= max_frames:
                break
            gray = cv2.cvtColor(image_to_rgb(store.deserialize_cdr(m.data, m.msgtype)), cv2.COLOR_RGB2GRAY)
            if prev is not None:
                dis.calc(gray, prev, None)
            prev, n = gray, n + 1
    print(json.dumps({"frames": n, "loop_cpu_s": time.process_time() - t0}))


def timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, subprocess.CompletedProcess]:
    """(CPU s, wall s, result) of one child process; ``env`` with PYTHONPATH: run in that tree (``-m`` puts the
    working directory first on sys.path)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cwd = env["PYTHONPATH"] if env else ROOT
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode not in (0, 4):
        raise SystemExit(f"{' '.join(cmd)}: rc {r.returncode}: {r.stderr.strip()[-500:]}")
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, wall, r


def command(mode: str, bag: Path, tmp: Path, max_frames: int = 0) -> list[str]:
    if mode == "floor":
        return [sys.executable, str(Path(__file__).resolve()), "--floor", str(bag), "--max-frames", str(max_frames)]
    out = ["--output", str(tmp / "o.mcap")] if mode.startswith("default") else []
    return [sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), *out, "--ytvis", str(tmp / "r.json"),
            "--no-progress", "--max-frames", str(max_frames)]


def objects_per_frame(results: Path) -> float:
    """Median over frames of the instances in a YouTube-VIS results file."""
    tracks = json.loads(results.read_text())
    if not tracks:
        return 0.0
    per = [sum(t["segmentations"][f] is not None for t in tracks) for f in range(len(tracks[0]["segmentations"]))]
    return float(sorted(per)[len(per) // 2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--floor", metavar="BAG", help=argparse.SUPPRESS)
    ap.add_argument("--max-frames", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bags", nargs="*", default=[*BUNDLED, *GENERATED], choices=[*BUNDLED, *GENERATED])
    ap.add_argument("--label", default="", help="stored in the JSON (e.g. the commit)")
    ap.add_argument("--baseline-label", default="", help="the baseline's name in the JSON and plot")
    ap.add_argument("--baseline", metavar="DIR",
                    help="also time the default command of another source tree (e.g. `git archive` of an earlier "
                         "commit), PYTHONPATH=DIR, alternating with this one: mode default_base")
    ap.add_argument("--out", default=str(OUT / "user_replay"), help="output path without extension")
    a = ap.parse_args()
    if a.floor:
        floor(a.floor, a.max_frames)
        return
    res: dict = {"label": a.label, "cpus": os.cpu_count(), "repeats": a.repeats, "baseline_label": a.baseline_label,
                 "bags": {}}
    modes_all = (*MODES, "default_base") if a.baseline else MODES
    envs = {"default_base": {**os.environ, "PYTHONPATH": str(Path(a.baseline).resolve())}} if a.baseline else {}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        bags = bench_bags(a.bags, tmp)
        cpu = {b: {m: [] for m in (*modes_all, *(f"{m}_start" for m in modes_all))} for b in bags}
        wall = {b: {m: [] for m in modes_all} for b in bags}
        frames, objects = {}, {}
        for k in range(a.repeats):
            for name, bag in bags.items():
                modes = modes_all if k % 2 == 0 else modes_all[::-1]  # alternate the order too
                for mode in modes:
                    c, w, r = timed(command(mode, bag, tmp), envs.get(mode))
                    cpu[name][mode].append(c)
                    wall[name][mode].append(w)
                    if mode == "floor":
                        frames[name] = json.loads(r.stdout)["frames"]
                    elif mode == "ytvis":
                        objects[name] = objects_per_frame(tmp / "r.json")
                    cpu[name][f"{mode}_start"].append(timed(command(mode, bag, tmp, FIRST), envs.get(mode))[0])
        for name in bags:
            best = {m: min(v) for m, v in cpu[name].items()}
            per_frame = {m: (best[m] - best[f"{m}_start"]) / (frames[name] - FIRST) for m in modes_all}
            res["bags"][name] = {
                "frames": frames[name], "objects_median": objects[name],
                "cpu_s": {m: [round(x, 3) for x in v] for m, v in cpu[name].items()},
                "wall_s": {m: [round(x, 3) for x in v] for m, v in wall[name].items()},
                "cpu_ms_per_frame": {m: round(1e3 * best[m] / frames[name], 2) for m in modes_all},
                "start_cpu_s": {m: round(best[f"{m}_start"], 3) for m in modes_all},
                **{f"ratio_{m}": round(best[m] / best["floor"], 3) for m in modes_all[1:]},
                **{f"ratio_{m}_after_start": round(per_frame[m] / per_frame["floor"], 3) for m in modes_all[1:]},
                **{f"ratio_{m}_per_round": [round(x / f, 3) for x, f in zip(cpu[name][m], cpu[name]["floor"],
                                                                             strict=True)] for m in modes_all[1:]},
            }
    res["load_avg"] = os.getloadavg()
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))
    plot(res, out.with_suffix(".png"))


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res["bags"])
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    shown = [("default_base", "#bbbbbb"), ("default", "#4477aa"), ("ytvis", "#66ccee")]
    shown = [(m, c) for m, c in shown if f"ratio_{m}" in res["bags"][names[0]]]
    width = 0.8 / len(shown)
    labels = {"default": "--output + --ytvis (every topic)", "ytvis": "--ytvis only",
              "default_base": f"before: {res.get('baseline_label') or 'baseline'}, every topic"}
    for j, (mode, colour) in enumerate(shown):
        vals = [res["bags"][n][f"ratio_{mode}"] for n in names]
        xs = [i + (j - (len(shown) - 1) / 2) * width for i in range(len(names))]
        ax.bar(xs, vals, width, label=labels[mode], color=colour)
        for x, v in zip(xs, vals, strict=True):
            ax.text(x, v, f"{v:.2f}", ha="center", va="bottom", fontsize=8)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(len(names)), [f"{n}\n~{res['bags'][n]['objects_median']:.0f} objects" for n in names])
    ax.set_ylabel("CPU time / floor (decode + DIS)")
    ax.set_title(f"aerotrack-replay end to end, ratio to the floor in the same run {res['label']}".strip(), fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
