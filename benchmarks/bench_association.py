"""Identity persistence of the user's replay command on every bag set: HOTA, AssA, IDF1, ID switches, tracks per GT.

Sets: the bundled bags (light_pan, occlusion, dense), freshly generated synthetic bags (other seeds), and
renders of real UAVDT trajectories (``aerotrack-generate-bag --uavdt``; bench_quality's scenes, plus a
static, a fast-panning and a zooming camera on M0101 — the camera-motion robustness set — and fast pans
with 30 % keyframe misses, where tracks are lost for whole segments while the camera moves on). Every bag goes
through ``python -m aerotrack_ros.cli.replay BAG --ytvis R -p ...`` (the replay's defaults, the bag's
query) and ``aerotrack_ros.eval.evaluate``; overall numbers (GT-track weighted over categories) per bag.

``--tree DIR`` runs the replay of another checkout (e.g. ``git archive COMMIT | tar -x -C DIR``) so a
before/after pair is measured with the same bags and the same evaluator in one session.

Run: .venv/bin/python benchmarks/bench_association.py [--data UAVDT_GT_DIR] [--frames 150] [--jobs 2]
     [--sets bundled,generated,uavdt,camera,pan] [-p NAME:=VALUE ...] [--tree DIR] [--label NAME]
→ prints one line per bag and JSON; writes benchmarks/results/association_LABEL.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from scenes import JPEG, check_params, render_bag, uavdt_bag

from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.eval import evaluate_files

DEFAULT_DATA = os.environ.get("AEROTRACK_UAVDT_DIR", os.environ.get("UAVDT_GT_DIR", "data/uavdt"))
BUNDLED = {"light_pan": "light_pan.mcap", "occlusion": "occlusion", "dense": "dense.mcap"}
GENERATED = {  # name: aerotrack-generate-bag arguments
    "gen_light_pan_s21": ["--preset", "light_pan", "--seed", "21", "--frames", "150"],
    "gen_occlusion_s22": ["--preset", "occlusion", "--seed", "22", "--frames", "150"],
    "gen_dense_s23": ["--preset", "dense", "--seed", "23", "--frames", "60"],
    # the generator's camera-motion scenes (targets stay in view longer than on the UAVDT pans)
    "gen_fastpan_s24": ["--preset", "mech_fastpan", "--seed", "24"],
    "gen_fastpan_miss30_s25": ["--preset", "mech_fastpan", "--seed", "25", "--miss-rate", "0.3"],
    "gen_zoom_s26": ["--preset", "mech_zoom", "--seed", "26"],
}
UAVDT = {"uavdt_M0101": "M0101:0", "uavdt_M0206": "M0206:300", "uavdt_M0401": "M0401:0"}
CAMERA = {  # M0101's real trajectories under a static, a fast-panning and a zooming camera
    "cam_static": ["--camera", "static"],
    "cam_pan_fast": ["--camera", "static", "--pan", "12,4"],
    "cam_zoom": ["--camera", "static", "--zoom", "1.0,1.6"],
}
PAN = {  # fast pans with lost segments (30 % keyframe misses): where a motion-blind LIA breaks ids
    "pan8_miss30": ["--camera", "static", "--pan", "8,2", "--miss-rate", "0.3"],
    "pan12_miss30": ["--camera", "static", "--pan", "12,0", "--miss-rate", "0.3"],
    "yaw180_miss30": ["--camera", "static", "--yaw", "180", "--miss-rate", "0.3"],  # fast rotation, stays in view
    "yaw360_miss30": ["--camera", "static", "--yaw", "360", "--miss-rate", "0.3"],
}
KEYS = ("HOTA", "DetA", "AssA", "IDF1", "IDSW", "tracks_per_gt", "gt_tracks", "pred_tracks")


def generated_bag(name: str, args: list[str], workdir: Path, data: Path | None = None) -> Path:
    key = hashlib.sha1(json.dumps([args, str(data)]).encode()).hexdigest()[:10]
    bag = workdir / f"{name}_{key}.mcap"
    extra = ["--uavdt", str(data / "M0101_gt_whole.txt")] if data is not None else []
    return render_bag(bag, [*extra, *args, *JPEG])[0]


def run_one(job: tuple) -> dict:
    name, bag, params, tree, workdir = job
    env = dict(os.environ, PYTHONPATH=str(tree))
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        res = Path(tmp) / "results.json"
        cmd = [sys.executable, "-m", "aerotrack_ros.cli.replay", str(bag), "--output", str(Path(tmp) / "o.mcap"),
               "--ytvis", str(res), "--no-progress"] + [a for p in params for a in ("-p", p)]
        subprocess.run(cmd, check=True, cwd=tree, capture_output=True, text=True, env=env)
        m = evaluate_files(str(gt_beside(bag)), str(res))["overall"]
    row = {k: (round(m[k], 3) if isinstance(m[k], float) else m[k]) for k in KEYS}
    row["name"] = name
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help="UAVDT M####_gt_whole.txt folder (renders skipped without)")
    ap.add_argument("--frames", type=int, default=150, help="frames per UAVDT render")
    ap.add_argument("--sets", default="bundled,generated,uavdt,camera,pan")
    ap.add_argument("--only", default="", help="comma-separated bag names (default: every bag of --sets)")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE")
    ap.add_argument("--tree", type=Path, default=ROOT, help="checkout whose replay runs (default: this one)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "aerotrack_association")
    ap.add_argument("--label", default="after")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.tree.resolve() == ROOT:  # another checkout's replay checks its own names
        check_params(args.params)
    args.workdir.mkdir(parents=True, exist_ok=True)
    sets = set(args.sets.split(","))
    data = Path(args.data)
    have_data = (data / "M0101_gt_whole.txt").is_file()
    bags: list[tuple[str, Path]] = []
    if "bundled" in sets:
        bags += [(n, ROOT / "bags" / f) for n, f in BUNDLED.items()]
    if "generated" in sets:
        bags += [(n, generated_bag(n, a, args.workdir)) for n, a in GENERATED.items()]
    if have_data and "uavdt" in sets:
        bags += [(n, uavdt_bag(data, s, args.frames, 1, args.workdir)[0]) for n, s in UAVDT.items()]
    if have_data and "camera" in sets:
        bags += [(n, generated_bag(n, a + ["--frames", str(args.frames), "--seed", "1"], args.workdir, data))
                 for n, a in CAMERA.items()]
    if have_data and "pan" in sets:
        bags += [(n, generated_bag(n, a + ["--frames", str(args.frames), "--seed", "1"], args.workdir, data))
                 for n, a in PAN.items()]
    if args.only:
        bags = [(n, b) for n, b in bags if n in args.only.split(",")]
    jobs = [(n, b, args.params, args.tree.resolve(), args.workdir) for n, b in bags]
    with Pool(max(1, args.jobs)) as pool:
        rows = pool.map(run_one, jobs)
    for r in rows:
        print(f"{r['name']:<20} HOTA {r['HOTA']:6.2f}  AssA {r['AssA']:6.2f}  IDF1 {r['IDF1']:6.2f}  "
              f"IDSW {r['IDSW']:5d}  tracks/GT {r['tracks_per_gt']:.2f} ({r['pred_tracks']}/{r['gt_tracks']})")
    mean = {k: round(float(np.mean([r[k] for r in rows])), 3) for k in ("HOTA", "AssA", "IDF1", "tracks_per_gt")}
    report = {"label": args.label, "params": args.params, "tree": str(args.tree), "frames": args.frames,
              "uavdt": have_data, "bags": rows, "mean": mean}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"association_{args.label}.json").write_text(json.dumps(report, indent=2))
    print(json.dumps({"label": args.label, "mean": mean}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
