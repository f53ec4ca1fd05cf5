"""Geo error of the geo-referenced tracks on generated 100 m bags (issue 24's table), through the CLIs:
aerotrack-generate-bag (geo_nadir / geo_oblique, 150 frames 640x512, exact poses and 1° attitude noise)
→ aerotrack-replay with the geo.* parameters the GT names → aerotrack-eval --geo-bag.

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_geo_accuracy.py [--frames 150] [--out DIR]
→ prints the table, writes benchmarks/results/geo_accuracy.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.cli.replay import main as replay_main
from aerotrack_ros.eval.cli import main as eval_main
from aerotrack_ros.sim.cli import main as generate_main

CASES = {  # name: (preset, generator options, extra replay parameters)
    "nadir, exact poses": ("geo_nadir", [], []),
    "oblique 30°, exact poses": ("geo_oblique", [], []),
    "nadir, 1° attitude noise": ("geo_nadir", ["--attitude-noise", "1", "--seed", "1"], ["geo.attitude_sigma_deg:=1.0"]),
    "oblique 30°, 1° attitude noise": ("geo_oblique", ["--attitude-noise", "1", "--seed", "1"],
                                       ["geo.attitude_sigma_deg:=1.0"]),
}


def run_case(tmp: Path, name: str, preset: str, gen: list[str], extra: list[str], frames: int) -> dict:
    key = name.replace(" ", "_").replace(",", "").replace("°", "deg")
    bag = tmp / f"{key}.mcap"
    with redirect_stdout(StringIO()):
        assert generate_main(["--preset", preset, "--frames", str(frames), "--out", str(bag), "--force", *gen]) == 0
    gt = json.loads(gt_beside(bag).read_text())
    p = gt["info"]["geo"]["params"]
    params = [f"geo.fix_topic:={p['geo.fix_topic']}", f"geo.attitude_topic:={p['geo.attitude_topic']}",
              f"geo.mount_rpy:={p['geo.mount_rpy']}", f"geo.ground_altitude:={p['geo.ground_altitude']}", *extra]
    out, res, met = tmp / f"{key}.out.mcap", tmp / f"{key}.json", tmp / f"{key}.metrics.json"
    with redirect_stdout(StringIO()):
        assert replay_main([str(bag), "-o", str(out), "--ytvis", str(res), "--no-progress",
                            *[a for q in params for a in ("-p", q)]]) == 0
        assert eval_main(["--gt", str(gt_beside(bag)), "--results", str(res),
                          "--geo-bag", str(out), "--json", str(met)]) == 0
    m = json.loads(met.read_text())
    return {"params": params, "geo": m["geo"]["overall"], "HOTA": round(m["overall"]["HOTA"], 2)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--out", help="keep the bags here (default: a temporary directory)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(args.out or t)
        tmp.mkdir(parents=True, exist_ok=True)
        rows = {name: run_case(tmp, name, *case, args.frames) for name, case in CASES.items()}
    print(f"{'case':<34}{'tracks':>7}{'frames':>8}{'median m':>10}{'p95 m':>8}{'cov95 holds':>13}")
    for name, r in rows.items():
        g = r["geo"]
        print(f"{name:<34}{g['tracks']:>7}{g['frames']:>8}{g['median_m']:>10.2f}{g['p95_m']:>8.2f}"
              f"{100 * g['covariance95_contains']:>12.1f}%")
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "geo_accuracy.json").write_text(json.dumps({"frames": args.frames, "size": "640x512", "altitude_m": 100,
                                                       "cases": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
