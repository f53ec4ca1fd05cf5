"""Every model back-end by name through ``aerotrack-replay`` on CUDA, fp32 and fp16: fps and peak GPU memory.

Each run is one replay of a generated bag with ``-p recognizer.backend:=X -p segmenter.backend:=Y``
and the back-ends' ``device`` / ``half`` parameters, exactly as a user runs it. Models are tiny random
ones built here (no weights needed) unless ``--weights NAME=DIR`` points a back-end at a real
checkpoint (e.g. ``--weights grounding_dino=/ckpt/grounding-dino-tiny --weights sam2=/ckpt/sam2.1-hiera-large``).
Prints one JSON document: per run fps (frames / replay seconds, model loading excluded), peak GPU
memory (MiB, ``torch.cuda.max_memory_allocated``), tracks, recognizer errors, exit code. Exits 1 if
an available back-end failed. Without a CUDA GPU it says so and exits 0 (``--device cpu`` runs on
the CPU; ``--dry-run`` only lists the runs).

    python scripts/gpu_check.py [--frames 60] [--delta 20] [--only NAME ...] [--weights NAME=DIR ...]
    python scripts/gpu_check.py --dry-run
    python scripts/gpu_check.py --only sam3+sam3_video native_sam3 -p recognizer.budget:=7   # memory vs N
    python scripts/gpu_check.py --device cpu --only grounding_dino+sam2/fp32 --frames 4 --delta 2
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

# (name, recognizer, segmenter, extra parameters): the paper's five variants, Native SAM3 and OWLv2.
# Thresholds are lowered so that tiny random models produce boxes (real weights: pass --keep-thresholds).
VARIANTS: list[tuple[str, str, str, dict[str, Any]]] = [
    ("grounding_dino+sam2", "grounding_dino", "sam2", {"recognizer.text_threshold": 0.0}),
    ("grounding_dino+sam3_video", "grounding_dino", "sam3_video", {"recognizer.text_threshold": 0.0}),
    ("yolo_world+sam2", "yolo_world", "sam2", {}),
    ("yolo_world+sam3_video", "yolo_world", "sam3_video", {}),
    ("sam3+sam3_video", "sam3", "sam3_video", {}),
    # Native SAM3: every object is SAM3's own; until the engine outputs a segmenter's own objects
    # (``extra_prompts``) its replay writes no track, so a run without tracks is not counted as a failure.
    ("native_sam3", "sam3", "sam3_video", {"segmenter.reset_per_segment": False, "segmenter.box_prompts": False}),
    ("owlv2+sam3", "owlv2", "sam3", {}),
]
TINY_THRESHOLDS = {"recognizer.score_threshold": 0.0, "segmenter.new_det_threshold": 0.2,
                   "segmenter.detection_threshold": 0.2, "lia.max_mask_area_ratio": 1.0}
# back-end → the tiny checkpoint it loads (one SAM3 video checkpoint serves the three SAM3 back-ends)
TINY_OF = {"grounding_dino": "gdino", "owlv2": "owl", "sam3": "sam3v", "sam2": "sam2", "sam3_video": "sam3v",
           "yolo_world": None}


@dataclass
class Run:
    name: str
    recognizer: str
    segmenter: str
    half: bool
    params: dict[str, Any] = field(default_factory=dict)
    status: str = "pending"  # ok | failed | unavailable | skipped
    exit_code: int | None = None
    fps: float | None = None
    peak_gpu_mib: float | None = None
    tracks: int | None = None
    recognizer_errors: int | None = None
    error: str = ""


def plan(device: str, delta: int, only: list[str], keep_thresholds: bool,
         extra_params: dict[str, Any] | None = None) -> list[Run]:
    runs = []
    for name, rec, seg, extra in VARIANTS:
        for half in (False, True):
            tag = f"{name}/{'fp16' if half else 'fp32'}"
            if only and tag not in only and name not in only:
                continue
            params = {"query": "car", "keyframe_interval": delta, "recognizer.backend": rec, "segmenter.backend": seg,
                      "recognizer.device": device, "segmenter.device": device, "recognizer.half": half,
                      "segmenter.half": half, **({} if keep_thresholds else TINY_THRESHOLDS), **extra,
                      **(extra_params or {})}
            if seg != "sam3_video":
                params = {k: v for k, v in params.items() if not k.startswith("segmenter.") or k in (
                    "segmenter.backend", "segmenter.device", "segmenter.half")}
            run = Run(tag, rec, seg, half, params)
            if half and not device.startswith("cuda"):
                run.status, run.error = "skipped", "fp16 is used on CUDA only"
            runs.append(run)
    return runs


def _arg(v: Any) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


def _models(runs: list[Run], weights: dict[str, str], root: Path) -> dict[str, str]:
    """Back-end → model path: --weights, else a tiny model built here (yolo_world: none exists)."""
    import tiny_models as tm

    builders = {"gdino": tm.build_grounding_dino, "owl": tm.build_owlv2, "sam2": tm.build_sam2_video,
                "sam3v": tm.build_sam3_video}
    built: dict[str, str] = {}
    out: dict[str, str] = {}
    for backend in sorted({b for r in runs if r.status == "pending" for b in (r.recognizer, r.segmenter)}):
        if backend in weights:
            out[backend] = weights[backend]
        elif TINY_OF.get(backend):
            key = TINY_OF[backend]
            if key not in built:
                built[key] = str(builders[key](root / key))
            out[backend] = built[key]
        else:
            out[backend] = str(root / f"{backend}-weights-not-given")
    return out


def write_bag(path: Path, n: int) -> Path:
    from test_embedded_pair import make_clip

    from aerotrack_ros.bag import BagWriter, make_image_msg

    frames = make_clip()[0]
    with BagWriter(path, fmt="mcap") as w:
        w.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        for i in range(n):
            stamp = 1_000_000_000 + i * 33_333_333
            w.write("/camera/image_raw", stamp, make_image_msg(w.typestore, frames[i % len(frames)], stamp, "cam"))
    return path


def execute(run: Run, bag: Path, models: dict[str, str], work: Path, cuda: bool) -> None:
    import torch

    from aerotrack_ros.bag import open_bag
    from aerotrack_ros.cli.replay import main as replay_main

    params = {**run.params, "recognizer.model": models[run.recognizer], "segmenter.model": models[run.segmenter]}
    argv = [str(bag), "--output", str(work / "out.mcap"), "--ytvis", str(work / "r.json"), "--no-progress"]
    for k, v in params.items():
        argv += ["-p", f"{k}:={_arg(v)}"]
    if cuda:
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        run.exit_code = replay_main(argv)
    if cuda:
        run.peak_gpu_mib = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    text = out.getvalue()
    m = re.search(r"= ([0-9.]+) fps", text)
    run.fps = float(m.group(1)) if m else None
    last_err = (err.getvalue().strip().splitlines() or [""])[-1]
    if run.exit_code != 0:
        run.status = "unavailable" if "is unavailable" in last_err else "failed"
        run.error = last_err[:300]
        return
    run.tracks = len(json.loads((work / "r.json").read_text()))
    with open_bag(work / "out.mcap") as r:
        diags = [m.msg for m in r.messages(["/diagnostics"])]
    run.recognizer_errors = max((int(kv.value) for d in diags for kv in d.status[0].values
                                 if kv.key == "recognizer_errors"), default=0)
    own_objects_only = run.params.get("segmenter.box_prompts") is False
    ok = run.recognizer_errors == 0 and ((run.tracks or 0) >= 1 or own_objects_only)
    run.status = "ok" if ok else "failed"
    if not ok:
        run.error = f"{run.recognizer_errors} recognizer errors, {run.tracks} tracks"
    elif not run.tracks:
        run.error = "no track: the engine does not output the segmenter's own objects yet"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda", help="cuda, cuda:N or cpu")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--delta", type=int, default=20, help="keyframe_interval")
    ap.add_argument("--only", nargs="*", default=[], metavar="NAME", help="runs to do, e.g. owlv2+sam3/fp32")
    ap.add_argument("--weights", action="append", default=[], metavar="BACKEND=DIR",
                    help="a real checkpoint for a back-end (recognizer or segmenter name)")
    ap.add_argument("--keep-thresholds", action="store_true",
                    help="keep the back-ends' own thresholds (for real weights); default: lowered for tiny models")
    ap.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                    help="a parameter for every run, e.g. -p recognizer.budget:=60 (the paper's N)")
    ap.add_argument("--dry-run", action="store_true", help="list the runs as JSON, run nothing")
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    a = ap.parse_args(argv)
    try:
        weights = dict(w.split("=", 1) for w in a.weights)
    except ValueError:
        print(f"gpu_check: error: --weights takes BACKEND=DIR, got {a.weights!r}", file=sys.stderr)
        return 2
    from aerotrack_ros.params import parse_overrides

    try:
        extra = parse_overrides(a.params)
    except ValueError as exc:
        print(f"gpu_check: error: {exc}", file=sys.stderr)
        return 2
    runs = plan(a.device, a.delta, a.only, a.keep_thresholds, extra)
    if not runs:
        print(f"gpu_check: error: --only {a.only} matches no run; runs: {[v[0] for v in VARIANTS]}", file=sys.stderr)
        return 2
    cuda = a.device.startswith("cuda")
    report: dict[str, Any] = {"device": a.device, "frames": a.frames, "keyframe_interval": a.delta}
    if a.dry_run:
        report["runs"] = [asdict(r) for r in runs]
        print(json.dumps(report, indent=1))
        return 0
    import torch

    if cuda and not torch.cuda.is_available():
        print("gpu_check: no CUDA GPU here (torch.cuda.is_available() is False); nothing run. "
              "Use --device cpu for a CPU run or --dry-run to list the runs.")
        return 0
    report["gpu"] = torch.cuda.get_device_name(torch.device(a.device)) if cuda else None
    report["torch"] = torch.__version__
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        models = _models(runs, weights, root)
        report["models"] = {k: (v if k in weights else "tiny random") for k, v in models.items()}
        bag = write_bag(root / "in.mcap", a.frames)
        for run in runs:
            if run.status != "pending":
                continue
            work = root / run.name.replace("/", "_")
            work.mkdir()
            try:
                execute(run, bag, models, work, cuda)
            except Exception as exc:  # noqa: BLE001 - a check script reports every failure and goes on
                run.status, run.error = "failed", f"{type(exc).__name__}: {str(exc)[:300]}"
            print(f"{run.status:11s} {run.name}: fps {run.fps}, peak GPU {run.peak_gpu_mib} MiB, tracks {run.tracks}"
                  f"{', ' + run.error if run.error else ''}", file=sys.stderr)
    report["seconds"] = round(time.perf_counter() - t0, 1)
    report["runs"] = [{k: v for k, v in asdict(r).items() if k != "params"} for r in runs]
    text = json.dumps(report, indent=1)
    print(text)
    if a.out:
        a.out.write_text(text)
    return 1 if any(r.status == "failed" for r in runs) else 0


if __name__ == "__main__":
    sys.exit(main())
