"""Keyframe masks of the flow segmenter (flow_keyframe.py): the box → mask path.

- the margin candidate (``flow_keyframe.FIXES["margin"]``, off by default: docs/quality.md): with it, a
  detector box that cuts the object by a pixel gets the cut edge back, never more; without it the mask is
  clipped to the box;
- through the user's commands: aerotrack-generate-bag renders objects under trees (mech_occluders),
  aerotrack-replay publishes masks; the share of each keyframe mask's pixels on its object (exact GT):
  high for objects in the open; for objects partly under a canopy a guard at today's level plus a strict
  xfail at the target (the canopy mechanism is not fixed yet, docs/quality.md).
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from aerotrack_ros import rle
from aerotrack_ros.backends import flow_keyframe
from aerotrack_ros.backends.flow_segmenter import FlowSegmenter
from aerotrack_ros.cli.replay import main as replay
from aerotrack_ros.core.types import Detection
from aerotrack_ros.sim.cli import main as generate


def _scene() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    img = np.clip(rng.normal(110, 6, (120, 160, 3)), 0, 255).astype(np.uint8)  # grey road with noise
    obj = np.zeros((120, 160), bool)
    obj[40:64, 50:100] = True  # a 50 x 24 px vehicle
    img[obj] = (200, 40, 30)
    return img, obj


def test_box_cut_by_a_pixel_gets_its_edge_back_and_nothing_past_it() -> None:
    img, obj = _scene()
    box = (51.0, 41.0, 99.0, 63.0)  # the detector's box misses one row/column on every side
    masks = {}
    for on in (False, True):
        flow_keyframe.FIXES["margin"] = on
        try:
            masks[on] = FlowSegmenter().start(img, [Detection(box, "car", 0.9)])[1].full()
        finally:
            flow_keyframe.FIXES.update(flow_keyframe.FIX_DEFAULTS)
    off, on = masks[False], masks[True]
    inter = lambda m: np.count_nonzero(m & obj)
    assert inter(off) <= 48 * 22 < inter(on)  # clipped to the box without the margin, beyond it with it
    assert np.count_nonzero(on & obj) / obj.sum() > 0.97
    ys, xs = np.nonzero(on)
    assert xs.min() >= 50 and xs.max() <= 99 and ys.min() >= 40 and ys.max() <= 63  # at most 1 px past the box
    assert np.count_nonzero(on & ~obj) <= 0.03 * obj.sum()  # and not onto the road


def _masks_by_frame(results: list[dict], frames: list[int]) -> dict[int, list[np.ndarray]]:
    out: dict[int, list[np.ndarray]] = {f: [] for f in frames}
    for tr in results:
        for f in frames:
            seg = tr["segmentations"][f]
            if seg is not None:
                m = rle.decode(seg)
                if m.any():
                    out[f].append(m)
    return out


@pytest.fixture(scope="module")
def shares(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[float]]:
    """Share of each keyframe mask's pixels on its object (the GT object it overlaps most), split by
    whether the object is partly under a canopy (visible area < 80 % of its largest in the clip)."""
    tmp = tmp_path_factory.mktemp("trees")
    bag = tmp / "trees.mcap"
    assert generate(["--preset", "mech_occluders", "--pan", "0,0", "--seed", "2", "--frames", "21",
                     "--size", "320x256", "--out", str(bag)]) == 0
    res = tmp / "res.json"
    cv2.setRNGSeed(7)
    assert replay([str(bag), "--output", str(tmp / "out.mcap"), "--ytvis", str(res), "--no-progress",
                   "-p", "keyframe_interval:=10"]) == 0
    gt = json.loads(bag.with_name("trees.gt.json").read_text())
    keyframes = [0, 10, 20]
    ours = _masks_by_frame(json.loads(res.read_text()), keyframes)
    gt_masks = {a["id"]: {f: rle.decode(a["segmentations"][f]) for f in keyframes if a["segmentations"][f]}
                for a in gt["annotations"]}
    peak = {a["id"]: max(x for x in a["areas"] if x) for a in gt["annotations"]}
    out: dict[str, list[float]] = {"hidden": [], "clear": []}
    for f in keyframes:
        for m in ours[f]:
            best, share = None, 0.0
            for t, per in gt_masks.items():
                if f in per:
                    s = np.count_nonzero(m & per[f]) / np.count_nonzero(m)
                    if s > share:
                        best, share = t, s
            if best is not None:  # else a false-positive prompt's mask
                out["hidden" if np.count_nonzero(gt_masks[best][f]) < 0.8 * peak[best] else "clear"].append(share)
    return out


def test_keyframe_masks_of_unhidden_objects_lie_on_them(shares: dict[str, list[float]]) -> None:
    assert len(shares["clear"]) >= 10 and len(shares["hidden"]) >= 5, shares
    assert float(np.mean(shares["clear"])) >= 0.75, shares["clear"]
    # objects partly under a canopy: today about half of such a mask lies on the canopy (measured 0.51:
    # the colour model takes a canopy that fills the box as the object, docs/quality.md); a guard against worse
    assert float(np.mean(shares["hidden"])) >= 0.4, shares["hidden"]


@pytest.mark.xfail(strict=True, reason="keyframe masks of objects under a canopy still take in the canopy "
                   "(docs/quality.md, keyframe masks); strict: passing means the target is met, make it a test")
def test_keyframe_masks_under_trees_stay_off_the_canopy(shares: dict[str, list[float]]) -> None:
    assert float(np.mean(shares["hidden"])) >= 0.75, shares["hidden"]
