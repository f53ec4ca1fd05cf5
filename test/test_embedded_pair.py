"""The embedded default pair (detections Recognizer + flow Segmenter) through the engine.

A generated clip of textured objects moving over a textured ground; the detector is emulated from
the true boxes with jitter (what an onboard detector gives); the Segmenter never sees the truth.
Each object must keep its global id across at least 10 segments.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from aerotrack_ros.core.types import Detection
from aerotrack_ros.pipeline import build_pipeline

H, W, N_FRAMES, DELTA = 240, 320, 276, 25


def make_clip(seed: int = 3):
    rng = np.random.default_rng(seed)
    ground = cv2.GaussianBlur(rng.integers(60, 200, (H, W, 3), dtype=np.uint8), (0, 0), 3)
    ground = cv2.addWeighted(ground, 0.7, rng.integers(0, 255, (H, W, 3), dtype=np.uint8), 0.3, 0)
    objs = []
    for k in range(6):
        w, h = int(rng.integers(14, 30)), int(rng.integers(10, 22))
        tex = np.clip(rng.normal(rng.integers(30, 225, 3), 25, (h, w, 3)), 0, 255).astype(np.uint8)
        tex[h // 3 : h // 3 + 2] = 255 - tex[h // 3 : h // 3 + 2]  # a stripe, like a windscreen
        objs.append({"tex": tex, "x": 20.0 + 48 * k, "y": float(rng.uniform(20, H - 40)),
                     "vx": float(rng.uniform(-0.8, 0.8)), "vy": float(rng.uniform(-0.6, 0.6))})
    frames, boxes = [], []
    for _ in range(N_FRAMES):
        img = ground.copy()
        fb = []
        for o in objs:
            o["x"] += o["vx"]
            o["y"] += o["vy"]
            h, w = o["tex"].shape[:2]
            if not 2 <= o["x"] <= W - w - 2:
                o["vx"] *= -1
            if not 2 <= o["y"] <= H - h - 2:
                o["vy"] *= -1
            x, y = round(o["x"]), round(o["y"])
            img[y : y + h, x : x + w] = o["tex"]
            fb.append((x, y, x + w, y + h))
        frames.append(img)
        boxes.append(fb)
    return frames, boxes


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


@pytest.mark.parametrize("lia_enabled", [True, False])
def test_embedded_pair_keeps_ids_across_segments(lia_enabled: bool) -> None:
    frames, truth = make_clip()
    pipe = build_pipeline({"query": "car", "keyframe_interval": DELTA, "lia.enabled": lia_enabled})
    rng = np.random.default_rng(0)
    ids_per_object: list[list[int]] = [[] for _ in truth[0]]
    ious = []
    for i, (img, boxes) in enumerate(zip(frames, truth, strict=True)):
        stamp = 1_000_000_000 + i * 33_333_333
        dets = [Detection(tuple(v + rng.normal(0, 0.7) for v in b), "car", 0.9) for b in boxes]
        pipe.recognizer.add(stamp, dets)
        r = pipe.engine.push(img, stamp, "camera")
        for k, b in enumerate(boxes):
            best = max(r.instances, key=lambda inst, b=b: iou(inst.box, b), default=None)
            if best is not None and iou(best.box, b) > 0.3:
                ious.append(iou(best.box, b))
                if i % DELTA == DELTA - 1:  # last frame of each segment
                    ids_per_object[k].append(best.global_id)
    segments = N_FRAMES // DELTA
    assert pipe.engine.stats.segments == segments + 1 and segments >= 10
    assert np.mean(ious) > 0.6  # the masks follow the objects
    assert all(len(ids) >= 10 for ids in ids_per_object)
    distinct = [len(set(ids)) for ids in ids_per_object]
    if lia_enabled:
        assert distinct == [1] * len(truth[0])  # one global id per object over all segments
    else:
        assert min(distinct) >= 10  # the w/o-LIA ablation: a fresh id every segment
