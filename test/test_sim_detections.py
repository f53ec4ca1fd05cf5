"""Emulated onboard detector statistics and the YouTube-VIS GT export."""

from __future__ import annotations

import numpy as np
import pytest

from aerotrack_ros import rle
from aerotrack_ros.sim import CATEGORIES, QUERY, generate, scenario_presets
from aerotrack_ros.sim.detections import DetectorConfig, DetectorEmulator
from aerotrack_ros.sim.gt import YtvisGT


@pytest.fixture(scope="module")
def dense_frames() -> list:
    return list(generate(scenario_presets["dense"].with_(frames=10)))


def test_miss_rate_vehicle_label_rate_and_false_positives(dense_frames: list) -> None:
    cfg = DetectorConfig(miss_rate=0.3, jitter=0.0, fp_rate=0.1, vehicle_label_rate=0.4, seed=3)
    emu = DetectorEmulator(cfg)
    n_gt = n_det_true = n_fp = n_coarse = n_coarse_cand = 0
    for f in dense_frames:
        dets = emu(f)
        gts = [o for o in f.objects if o.visible_px >= cfg.min_visible_px]
        boxes = {tuple(float(v) for v in o.visible_box): o for o in gts}
        n_gt += len(gts)
        for d in dets:
            o = boxes.get(d.box)
            if o is None:
                n_fp += 1
                continue
            n_det_true += 1
            assert 0.05 <= d.score <= 0.99
            if o.category in ("car", "truck", "bus"):
                n_coarse_cand += 1
                n_coarse += d.label == "vehicle"
                assert d.label in (o.category, "vehicle")
            else:
                assert d.label == o.category
    assert n_gt > 800
    assert abs((1 - n_det_true / n_gt) - 0.3) < 0.05
    assert abs(n_coarse / n_coarse_cand - 0.4) < 0.06
    assert abs(n_fp / n_gt - 0.1) < 0.04


def test_jitter_has_configured_spread(dense_frames: list) -> None:
    emu = DetectorEmulator(DetectorConfig(miss_rate=0.0, jitter=1.5, fp_rate=0.0, seed=1))
    errs = []
    for f in dense_frames[:4]:
        dets = emu(f)
        gts = [o for o in f.objects if o.visible_px >= 6]
        assert len(dets) == len(gts)
        for d, o in zip(dets, gts, strict=True):
            e = np.array(d.box) - np.array(o.visible_box)
            if all(0 < v < lim for v, lim in zip(o.visible_box, (640, 512, 640, 512), strict=True)):
                errs.extend(e.tolist())
    assert abs(np.std(errs) - 1.5) < 0.2


def test_bad_detector_config() -> None:
    with pytest.raises(ValueError, match="miss_rate"):
        DetectorConfig(miss_rate=1.5).validate()


def test_ytvis_gt_matches_frames() -> None:
    cfg = scenario_presets["occlusion"].with_(frames=8, width=320, height=256)
    frames = list(generate(cfg))
    gt = YtvisGT(cfg)
    for f in frames:
        gt.add(f)
    d = gt.to_dict()
    assert d["info"]["query"] == QUERY
    assert [c["name"] for c in d["categories"]] == list(CATEGORIES)
    assert [c["id"] for c in d["categories"]] == list(range(1, len(CATEGORIES) + 1))
    v = d["videos"][0]
    assert (v["id"], v["length"], v["width"], v["height"], len(v["file_names"])) == (1, 8, 320, 256, 8)
    by_id = {a["id"]: a for a in d["annotations"]}
    assert set(by_id) == {o.track_id for f in frames for o in f.objects}
    for k, f in enumerate(frames):
        present = {o.track_id: o for o in f.objects}
        for tid, a in by_id.items():
            assert len(a["segmentations"]) == len(a["bboxes"]) == len(a["areas"]) == 8
            if tid not in present:
                assert a["segmentations"][k] is None and a["bboxes"][k] is None
                continue
            o = present[tid]
            m = rle.decode(a["segmentations"][k])
            assert np.array_equal(m, f.instance_ids == tid)
            assert a["areas"][k] == o.visible_px
            x1, y1, x2, y2 = o.visible_box
            assert a["bboxes"][k] == [x1, y1, x2 - x1, y2 - y1]
            assert CATEGORIES[a["category_id"] - 1] == o.category
