"""Camera motion + motion model that never hurt: a static, a panning and a zooming scene.

Moving targets seen through a camera; every Δ frames a keyframe detects each target with probability
0.8 (a miss: its track is lost for a segment); the camera-motion estimate is the true frame-to-frame
transform plus noise, with an outlier (a jump locked onto traffic) now and then. The associator is
called as the engine calls it (``apply_motion`` then ``assign`` per frame, ``end_segment`` per segment).
Identity persistence = tracks per target (1.0 = every target kept one id): the robust extensions
(``lia.camera_motion`` + ``lia.motion_model``) must never do worse than the paper's LIA and must keep
the ids the paper breaks under a fast pan.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerotrack_ros.core.lia import LIA, LIAConfig
from aerotrack_ros.core.motion import CameraGate
from aerotrack_ros.params import resolve

H, W, DELTA, FRAMES = 540, 1024, 25, 200


def camera(kind: str, t: int) -> np.ndarray:
    """The true previous → current camera transform at frame t."""
    if kind == "pan":
        return np.array([[1.0, 0, -8.0], [0, 1.0, -1.0], [0, 0, 1.0]])
    if kind == "zoom":
        s = 1.006
        return np.array([[s, 0, (1 - s) * W / 2], [0, s, (1 - s) * H / 2], [0, 0, 1.0]])
    return np.eye(3)


def tracks_per_target(kind: str, cfg: LIAConfig, seed: int) -> float:
    rng = np.random.default_rng(seed)
    n = 40 if kind == "pan" else 30  # pan: targets enter from the right as the camera moves on
    pos = np.column_stack([rng.uniform(100, W + (1400 if kind == "pan" else -100), n), rng.uniform(80, H - 80, n)])
    vel = rng.normal(0, 1.2, (n, 2))
    size = rng.uniform(18, 40, n)
    lia = LIA(cfg, (H, W))
    ids: dict[int, set[int]] = {k: set() for k in range(n)}
    seen: set[int] = set()
    for t in range(FRAMES):
        seg, k = divmod(t, DELTA)
        if t:
            h = camera(kind, t)
            pos = pos + vel
            p = np.column_stack([pos, np.ones(n)]) @ h.T
            pos, size = p[:, :2] / p[:, 2:], size * np.sqrt(abs(np.linalg.det(h[:2, :2])))
            est = h.copy()
            est[:2, 2] += rng.normal(0, 0.3, 2)
            if rng.random() < 0.05:  # an outlier estimate
                est[:2, 2] += rng.normal(0, 8.0, 2)
            if cfg.camera_motion:
                lia.apply_motion(est)
        if k == 0:
            seen = {i for i in range(n) if rng.random() < 0.8}
        boxes = {}
        for i in seen:
            cx, cy = pos[i] + rng.normal(0, 0.5, 2)
            if 0 < cx < W and 0 < cy < H:
                s = size[i]
                boxes[i + 1] = (cx - s / 2, cy - s / 2, cx + s / 2, cy + s / 2)
        for lo, g in lia.assign(seg, boxes).items():
            if g > 0:
                ids[lo - 1].add(g)
        if k == DELTA - 1:
            lia.end_segment(seg)
    counted = [len(v) for v in ids.values() if v]
    return float(np.mean(counted))


ROBUST = LIAConfig(camera_motion=True, motion_model=True)


@pytest.mark.parametrize("kind", ["static", "pan", "zoom"])
def test_robust_motion_is_never_worse_than_the_paper(kind: str) -> None:
    paper = [tracks_per_target(kind, LIAConfig(), s) for s in range(4)]
    robust = [tracks_per_target(kind, ROBUST, s) for s in range(4)]
    assert np.mean(robust) <= np.mean(paper) + 1e-9, (paper, robust)
    if kind == "pan":  # 8 px/frame: over a lost segment the paper's centre gate breaks every id
        assert np.mean(paper) > 1.2 and np.mean(robust) < np.mean(paper) - 0.15, (paper, robust)


def test_camera_gate_applies_consistent_significant_motion_only() -> None:
    gate = CameraGate((H, W))
    shift = np.array([[1.0, 0, -12.0], [0, 1.0, 0], [0, 0, 1.0]])
    assert gate.offer(shift) is None  # the first estimate of a chain waits for a second that agrees
    np.testing.assert_allclose(gate.offer(shift), shift)
    jump = shift.copy()
    jump[0, 2] = 20.0  # disagrees with the chain: dropped
    assert gate.offer(jump) is None and gate.rejected == 2
    gate = CameraGate((H, W))
    tiny = np.array([[1.0, 0, 0.3], [0, 1.0, 0], [0, 0, 1.0]])
    out = [gate.offer(tiny) for _ in range(6)]  # 0.3 px/frame: applied once it adds up to >= 1 px
    assert out[:4] == [None] * 4 and out[4] is not None and out[4][0, 2] == pytest.approx(1.2)
    assert gate.offer(None) is None and gate.prev is None  # no estimate breaks the chain


def test_profiles_choose_the_switches_and_set_values_win() -> None:
    assert (resolve({}).lia.camera_motion, resolve({}).lia.motion_model) == (False, False)
    uav = resolve({"lia.profile": "uav"}).lia
    assert (uav.camera_motion, uav.motion_model, uav.gate_growth) == (True, True, 0.0)
    paper = resolve({"lia.profile": "paper", "lia.motion_model": True}).lia
    assert (paper.camera_motion, paper.motion_model) == (False, True)
    with pytest.raises(ValueError, match="lia.profile"):
        resolve({"lia.profile": "fast"})
    assert LIAConfig() == LIAConfig(camera_motion=False, motion_model=False)  # the Python API stays the paper's
