"""LIA beyond the paper: motion prediction, camera-motion warps, baselines, engine hook, switches off = paper."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_replay import run, write_bag

from aerotrack_ros.core.baselines import FirstIoUMatcher, GreedyIoUMatcher, make_associator
from aerotrack_ros.core.lia import LIA, LIAConfig

DELTA = 10


def box(cx: float, cy: float, s: float = 20.0) -> tuple[float, float, float, float]:
    return (cx - s / 2, cy - s / 2, cx + s / 2, cy + s / 2)


def lost_for_two_segments(lia: LIA, v: float = 3.0) -> tuple[int, int]:
    """A target moving v px/frame, seen in segment 0, unseen in 1 and 2, seen again in segment 3."""
    first = None
    for t in range(4 * DELTA):
        seg = t // DELTA
        boxes = {1: box(100 + v * t, 200 + 0.5 * v * t)} if seg in (0, 3) else {}
        out = lia.assign(seg, boxes)
        if t == 0:
            first = out[1]
        if t % DELTA == DELTA - 1:
            lia.end_segment(seg)
        if t == 3 * DELTA:
            return first, out[1]  # type: ignore[return-value]
    raise AssertionError


def test_prediction_recovers_a_constant_velocity_target_after_two_lost_segments() -> None:
    first, again = lost_for_two_segments(LIA(LIAConfig(t_lost=2)))
    assert again != first  # paper's LIA: the target moved ~100 px, beyond the 50 px centre gate
    lia = LIA(LIAConfig(t_lost=2, motion_model=True))
    first, again = lost_for_two_segments(lia)
    assert again == first
    x = lia._kf.x[0]  # filter state after the re-match: velocity learnt in segment 0
    np.testing.assert_allclose(x[2:], [3.0, 1.5], atol=0.3)


def test_prediction_does_not_steal_a_static_neighbour() -> None:
    """Without motion the model behaves like the paper: a static target keeps its id."""
    for cfg in (LIAConfig(t_lost=2), LIAConfig(t_lost=2, motion_model=True)):
        first, again = lost_for_two_segments(LIA(cfg), v=0.0)
        assert again == first


def test_camera_pan_is_compensated() -> None:
    """Five static targets; the camera pans 8 px/frame over an unseen segment (80 px, beyond the gate)."""
    centres = [(60.0 + 45 * k, 100.0 + 7 * k) for k in range(5)]
    for comp in (False, True):
        lia = LIA(LIAConfig(camera_motion=comp))
        shift = 0.0
        ids0 = lia.assign(0, {k + 1: box(x, y) for k, (x, y) in enumerate(centres)})
        lia.end_segment(0)
        for t in range(DELTA):  # segment 1: nothing detected, camera keeps panning
            shift += 8.0
            if comp:
                lia.apply_motion(np.array([[1, 0, -8.0], [0, 1, 0]]))
            lia.assign(1, {})
        lia.end_segment(1)
        shift += 8.0
        if comp:
            lia.apply_motion(np.array([[1, 0, -8.0], [0, 1, 0]]))
        ids2 = lia.assign(2, {k + 1: box(x - shift, y) for k, (x, y) in enumerate(centres)})
        kept = sum(ids2[k] == ids0[k] for k in ids0)
        assert kept == (5 if comp else 0)


def test_apply_motion_validates() -> None:
    lia = LIA()
    with pytest.raises(ValueError, match="3x3"):
        lia.apply_motion(np.ones(5))
    with pytest.raises(ValueError, match="method"):
        LIAConfig(method="hungarian")
    with pytest.raises(ValueError, match="motion_model"):
        LIAConfig(motion_model="yes")  # type: ignore[arg-type]


def test_baselines() -> None:
    # iou_first: IoU 0.85 inherits, IoU 0.6 does not; greedy_iou inherits both, but nothing lost
    for cls, expect in ((FirstIoUMatcher, [True, False]), (GreedyIoUMatcher, [True, True])):
        a = cls(LIAConfig())
        ids0 = a.assign(0, {1: (0, 0, 100, 100), 2: (300, 0, 400, 100)})
        a.end_segment(0)
        # shift 8 px → IoU 92/108 = 0.85; shift 25 px → IoU 75/125 = 0.6
        ids1 = a.assign(1, {1: (8, 0, 108, 100), 2: (325, 0, 425, 100)})
        assert [ids1[k] == ids0[k] for k in (1, 2)] == expect
    g = make_associator(LIAConfig(method="greedy_iou"))
    assert isinstance(g, GreedyIoUMatcher)
    first = g.assign(0, {1: (0, 0, 10, 10)})[1]
    g.end_segment(0)
    g.end_segment(1)  # unseen for one segment: the paper's LIA would still hold it as lost
    assert g.assign(2, {1: (0, 0, 10, 10)})[1] != first
    p = make_associator(LIAConfig())
    first = p.assign(0, {1: (0, 0, 10, 10)})[1]
    p.end_segment(0)
    p.end_segment(1)
    assert p.assign(2, {1: (0, 0, 10, 10)})[1] == first


def test_engine_calls_the_motion_estimator(tmp_path: Path) -> None:
    from aerotrack_ros.pipeline import build_pipeline

    calls: list[tuple[int, int]] = []

    def estimator(prev, image, masks):
        calls.append((id(prev), len(masks)))
        return np.eye(3)

    pipe = build_pipeline({"query": "car", "lia.camera_motion": False})
    assert pipe.engine.motion_estimator is None
    pipe = build_pipeline({"query": "car", "lia.camera_motion": True})
    assert pipe.engine.motion_estimator is not None  # the OpenCV estimator, built by the pipeline
    pipe.engine.motion_estimator = estimator
    for _ in range(3):
        pipe.engine.push(np.zeros((40, 60, 3), np.uint8))
    assert len(calls) == 2  # from the second frame on


def test_switches_off_replay_is_identical_and_on_runs(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "in.mcap")
    out = {}
    for name, extra in (("plain", ()), ("off", ("-p", "lia.camera_motion:=false", "-p", "lia.motion_model:=false")),
                        ("on", ("-p", "lia.camera_motion:=true", "-p", "lia.motion_model:=true"))):
        cv2.setRNGSeed(7)  # the flow segmenter's GrabCut draws from OpenCV's global RNG
        assert run(tmp_path, bag, "-p", "keyframe_interval:=10", *extra) == 0
        out[name] = (tmp_path / "r.json").read_bytes()
    assert out["plain"] == out["off"]
    on = json.loads(out["on"])
    assert len(on) == 6  # static camera, six objects: the extensions keep the six ids too
