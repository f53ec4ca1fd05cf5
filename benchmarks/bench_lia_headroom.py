"""Where camera-motion LIA can gain on a bag: the association headroom, the camera estimate, the lost tracks.

Per bag (``bench_association``'s bags, same names), in one process, the replay's pipeline (its defaults,
the bag's query and detections, inline Recognizer) is run with

- the flow Segmenter (``ours``) and the ideal one (``sim/oracle.OracleSegmenter``: exact GT masks for the
  prompts that match a GT object, ``oracle``), each with three associators:
  ``paper`` (``lia.profile: paper``), ``uav`` (``lia.profile: uav``) and ``id_oracle``: the paper's LIA
  whose matching step is replaced by the GT (a new local id takes the global id of the GT object its first
  box overlaps, box IoU >= 0.5, if that id is not held in the segment; nothing expires). ``id_oracle`` is
  the best any associator can do with these masks (it decides only what LIA decides: which global id a
  segment-local object gets), so ``id_oracle − paper`` is LIA's headroom on the bag, and the gap between
  the two segmenters' ``paper`` rows is the masks' share.
- for the static-camera renders with synthetic motion (``--pan/--zoom/--yaw``) the camera estimator's
  error per frame against the exact synthetic motion (mean displacement error over the image corners and
  centre, px), how many estimates there were, and how many the ``CameraGate`` let through.
- ``reid``: per GT object that reappears after a segment without any prediction (its lost segment), whether
  the paper's and the uav profile's LIA gave it its old id back.

Run: .venv/bin/python benchmarks/bench_lia_headroom.py [--data UAVDT_DIR] [--only cam_pan_fast,...] [--jobs 2]
→ one line per (bag, segmenter, associator) and benchmarks/results/lia_headroom.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_association as ba

from aerotrack_ros.bag import detections_from_msg, open_bag
from aerotrack_ros.bag.names import gt_beside
from aerotrack_ros.core import engine as engine_mod
from aerotrack_ros.core.boxes import box_iou_matrix
from aerotrack_ros.core.lia import LIA
from aerotrack_ros.eval import evaluate
from aerotrack_ros.frames import FrameOptions, FrameProcessor, InputFrame
from aerotrack_ros.params import resolve, resolve_topic
from aerotrack_ros.pipeline import build_pipeline
from aerotrack_ros.results import YtvisResults
from aerotrack_ros.sim.oracle import OracleSegmenter, load_gt
from aerotrack_ros.sim.uavdt import UavdtConfig, _synthetic_motion

PROFILES = {"paper": {"lia.profile": "paper"}, "uav": {"lia.profile": "uav"}, "id_oracle": {"lia.profile": "paper"}}


class IdOracle(LIA):
    """The paper's LIA bookkeeping with the matching step replaced by the GT (see the module doc)."""

    gt = None  # GtVideo
    frame = 0

    def __init__(self, config, image_size=(0, 0)) -> None:
        super().__init__(config.__class__(**{**config.__dict__, "t_lost": 10**9}), image_size)
        self.gid_of: dict[int, int] = {}  # GT track → global id
        self._tid: dict[int, int] = {}  # local id → GT track of its first box (this assign)

    def _gt_of(self, b: np.ndarray) -> list[int | None]:
        now = self.gt.masks[self.frame] if self.frame < self.gt.length else {}
        tids = list(now)
        if not tids or not len(b):
            return [None] * len(b)
        iou = box_iou_matrix(b, np.array([now[t].box for t in tids], dtype=np.float64))
        return [tids[int(j)] if iou[i, j] >= 0.5 else None for i, j in enumerate(iou.argmax(1))]

    def _match(self, unassigned, b, blocked):
        out = []
        for lo, tid in zip(unassigned, self._gt_of(b), strict=True):
            self._tid[lo] = tid
            g = self.gid_of.get(tid) if tid is not None else None
            if g is not None and g not in blocked and g in self._row:
                out.append((lo, g))
                blocked = blocked | {g}
        return out

    def assign(self, segment, boxes, same_frame=False):
        self._tid = {}
        out = super().assign(segment, boxes, same_frame)
        for lo, tid in self._tid.items():
            if tid is not None and out.get(lo, -1) in self.new_ids and tid not in self.gid_of:
                self.gid_of[tid] = out[lo]
        return out


class EstimateLog:
    def __init__(self, inner) -> None:
        self.inner, self.frame, self.out = inner, 0, {}

    def __call__(self, prev, image, masks=None):
        h = self.inner(prev, image, masks)
        self.out[self.frame] = h
        return h


def _disp_err(h: np.ndarray | None, t: np.ndarray, pts: np.ndarray) -> float | None:
    if h is None:
        return None

    def app(m: np.ndarray) -> np.ndarray:
        q = np.c_[pts, np.ones(len(pts))] @ m.T
        return q[:, :2] / q[:, 2:]
    return float(np.linalg.norm(app(h) - app(t), axis=1).mean())


def run(bag: Path, profile: str, seg: str, gt_path: Path, associator=None) -> tuple[dict, dict]:
    """One replay of ``bag``; ``associator``: an LIA factory ``(config, image_size)`` to use instead of the
    profile's (``profile`` still picks the parameters; it can read ``IdOracle.gt`` / ``IdOracle.frame``)."""
    gt = load_gt(gt_path)
    params = dict(PROFILES.get(profile, {"lia.profile": profile}))
    reader = open_bag(bag)
    topics = reader.list_topics()
    settings0 = resolve(params)
    image_topic = resolve_topic(settings0.node["image_topic"])
    if image_topic not in topics:
        image_topic += "/compressed"
    det_topic = resolve_topic(str(settings0.recognizer_params.get("detections_topic", "/detections")))
    query_topic = resolve_topic(settings0.node["query_topic"])
    query, dets, frames = "", [], []
    for m in reader.messages([t for t in (image_topic, det_topic, query_topic) if t in topics],
                             decode={det_topic, query_topic}):
        if m.topic == det_topic:
            dets.append(detections_from_msg(m.msg))
        elif m.topic == query_topic:
            query = query or str(m.msg.data)
        else:
            frames.append(InputFrame(m.data, m.msgtype, log_time_ns=m.log_time_ns, index=len(frames)))
    params.update({"query": query, "recognizer.wait_s": 0.0})
    settings = resolve(params)
    oracle_seg = OracleSegmenter(gt) if seg == "oracle" else None
    IdOracle.gt = gt
    saved = engine_mod.make_associator
    if profile == "id_oracle":
        engine_mod.make_associator = lambda cfg, size: IdOracle(cfg, size)
    elif associator is not None:
        engine_mod.make_associator = associator
    try:
        pipe = build_pipeline(settings, threaded=False, segmenter=oracle_seg)
        for stamp, d in dets:
            pipe.recognizer.add(stamp, d)  # type: ignore[attr-defined]
        log = None
        if pipe.engine.motion_estimator is not None:
            log = pipe.engine.motion_estimator = EstimateLog(pipe.engine.motion_estimator)
        results = YtvisResults(pipe.engine.phrases)
        proc = FrameProcessor(pipe, None, FrameOptions())  # type: ignore[arg-type]
        for f in frames:
            IdOracle.frame = f.index
            if oracle_seg is not None:
                oracle_seg.frame = f.index
            if log is not None:
                log.frame = f.index
            img, stamp, fid = proc.decode(f)
            results.add(f.index, pipe.engine.push(img, stamp, fid))
        pipe.engine.finish()
    finally:
        engine_mod.make_associator = saved
    gt_doc = json.loads(gt_path.read_text())
    res = results.to_json()
    m = evaluate(gt_doc, res)["overall"]
    row = {k: round(float(m[k]), 2) if isinstance(m[k], float) else m[k] for k in ba.KEYS}
    extra: dict = {}
    cam = getattr(pipe.engine.lia, "_camera", None)
    if cam is not None:
        extra["gate_applied"], extra["gate_rejected"] = cam.applied, cam.rejected
    if log is not None:
        extra["estimates"] = sum(h is not None for h in log.out.values())
        extra["estimate_calls"] = len(log.out)
        extra["_log"] = log.out
    return row, extra


def camera_truth(args: list[str], n: int, size: tuple[int, int]) -> list[np.ndarray] | None:
    """Exact frame-to-frame image motion of a static-camera render with synthetic motion (else None)."""
    if "--camera" not in args or args[args.index("--camera") + 1] != "static":
        return None
    kw: dict = {}
    if "--pan" in args:
        kw["pan_px"] = tuple(float(v) for v in args[args.index("--pan") + 1].split(","))
    if "--zoom" in args:
        kw["zoom"] = tuple(float(v) for v in args[args.index("--zoom") + 1].split(","))
    if "--yaw" in args:
        kw["rotation_deg"] = float(args[args.index("--yaw") + 1])
    cfg = UavdtConfig(path="", camera="static", **kw)
    h, w = size
    ms = [_synthetic_motion(cfg, k, n, w, h) for k in range(n)]
    return [np.eye(3)] + [ms[k] @ np.linalg.inv(ms[k - 1]) for k in range(1, n)]


def job(item: tuple) -> tuple[str, str, dict]:
    """One run, in a fresh process (the flow Segmenter's GrabCut draws from OpenCV's per-process RNG, so
    every run starts where aerotrack-replay's does)."""
    name, bag, cam_args, seg, prof = item
    gt_path = gt_beside(bag)
    row, extra = run(bag, prof, seg, gt_path)
    log = extra.pop("_log", None)
    truth = None
    if log is not None and cam_args is not None:
        gt = load_gt(gt_path)
        truth = camera_truth(cam_args, gt.length, gt.size)
    if truth is not None:
        hh, ww = gt.size
        pts = np.array([[0, 0], [ww, 0], [0, hh], [ww, hh], [ww / 2, hh / 2]], float)
        ok = [e for e in (_disp_err(log[k], truth[k], pts) for k in sorted(log)) if e is not None]
        extra["true_motion_px"] = round(float(np.mean([_disp_err(np.eye(3), t, pts) for t in truth[1:]])), 2)
        if ok:
            extra["estimate_err_px_median"] = round(float(np.median(ok)), 2)
            extra["estimate_err_px_p90"] = round(float(np.percentile(ok, 90)), 2)
    print(name, seg, prof, json.dumps({**row, **extra}), flush=True)
    return name, f"{seg}/{prof}", {**row, **extra}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=ba.DEFAULT_DATA)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--only", default="cam_pan_fast,pan8_miss30,pan12_miss30,cam_static,cam_zoom")
    ap.add_argument("--segmenters", default="ours,oracle", help="ours (the flow Segmenter) and/or oracle")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "aerotrack_association")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "lia_headroom.json")
    args = ap.parse_args(argv)
    data = Path(args.data)
    want = args.only.split(",")
    items = []
    for name in want:
        if name in ba.BUNDLED:
            items.append((name, ROOT / "bags" / ba.BUNDLED[name], None))
        elif name in ba.GENERATED:
            items.append((name, ba.generated_bag(name, ba.GENERATED[name], args.workdir), None))
        elif name in ba.UAVDT:
            items.append((name, ba.uavdt_bag(data, ba.UAVDT[name], args.frames, 1, args.workdir)[0], None))
        else:
            a = {**ba.CAMERA, **ba.PAN}[name] + ["--frames", str(args.frames), "--seed", "1"]
            items.append((name, ba.generated_bag(name, a, args.workdir, data), a))
    tasks = [(*it, seg, prof) for it in items for seg in args.segmenters.split(",") for prof in PROFILES]
    with Pool(max(1, args.jobs), maxtasksperchild=1) as pool:
        done = pool.map(job, tasks, chunksize=1)
    rows = [{"name": it[0], "runs": {k: v for n, k, v in done if n == it[0]}} for it in items]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=2))
    for r in rows:
        for k, v in r["runs"].items():
            print(f"{r['name']:<14} {k:<18} HOTA {v['HOTA']:6.2f} AssA {v['AssA']:6.2f} IDF1 {v['IDF1']:6.2f} "
                  f"tracks/GT {v['tracks_per_gt']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
