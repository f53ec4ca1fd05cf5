"""Synthetic UAV scene generator: determinism, exact ground truth, sizes, motion, occlusion, density."""

from __future__ import annotations

import numpy as np
import pytest

from aerotrack_ros.sim import CATEGORIES, ScenarioConfig, generate, scenario_presets

SMALL = scenario_presets["light_pan"].with_(frames=12, width=320, height=256)


def _frames(cfg: ScenarioConfig) -> list:
    return list(generate(cfg))


def test_same_seed_same_bytes_different_seed_differs() -> None:
    a, b = _frames(SMALL), _frames(SMALL)
    c = _frames(SMALL.with_(seed=SMALL.seed + 1))
    assert len(a) == len(b) == SMALL.frames
    for fa, fb in zip(a, b, strict=True):
        assert fa.image_rgb.tobytes() == fb.image_rgb.tobytes()
        assert fa.instance_ids.tobytes() == fb.instance_ids.tobytes()
        assert fa.objects == fb.objects and fa.stamp_ns == fb.stamp_ns
    assert a[0].image_rgb.tobytes() != c[0].image_rgb.tobytes()
    assert a[0].objects != c[0].objects


@pytest.mark.parametrize("name", ["light_pan", "occlusion", "dense"])
def test_ground_truth_matches_label_image(name: str) -> None:
    cfg = scenario_presets[name].with_(frames=6)
    for f in generate(cfg):
        assert f.image_rgb.shape == (cfg.height, cfg.width, 3) and f.image_rgb.dtype == np.uint8
        assert f.instance_ids.shape == (cfg.height, cfg.width) and f.instance_ids.dtype == np.uint16
        ids = set(np.unique(f.instance_ids).tolist()) - {0}
        assert ids == {o.track_id for o in f.objects}
        assert len({o.track_id for o in f.objects}) == len(f.objects)
        for o in f.objects:
            assert o.category in CATEGORIES
            m = f.instance_ids == o.track_id
            assert int(m.sum()) == o.visible_px > 0
            ys, xs = np.nonzero(m)
            assert o.visible_box == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)


def test_realistic_uav_sizes_and_categories() -> None:
    frames = _frames(scenario_presets["light_pan"].with_(frames=40))
    sizes = np.array([max(o.visible_box[2] - o.visible_box[0], o.visible_box[3] - o.visible_box[1])
                      for f in frames for o in f.objects])
    assert sizes.size > 400
    frac = np.mean((sizes >= 6) & (sizes <= 40))
    assert frac > 0.7, f"only {frac:.2f} of objects are 6-40 px"
    assert np.median(sizes) < 40
    cats = {o.category for f in frames for o in f.objects}
    assert {"car", "person"} <= cats and len(cats) >= 5
    vehicles = [sum(o.category not in ("person", "boat") for o in f.objects) for f in frames]
    assert 10 <= np.median(vehicles) <= 30


def test_dense_has_at_least_80_visible_vehicles() -> None:
    for f in generate(scenario_presets["dense"].with_(frames=4)):
        assert sum(o.category not in ("person", "boat") for o in f.objects) >= 80


def test_camera_moves_and_targets_enter_and_leave() -> None:
    frames = _frames(scenario_presets["light_pan"].with_(frames=120))
    h0, h1 = frames[0].homography, frames[-1].homography
    assert np.abs(h0 - h1).max() > 10  # pan in pixels
    first, last = {o.track_id for o in frames[0].objects}, {o.track_id for o in frames[-1].objects}
    assert first - last and last - first  # some left, some entered
    # the same track keeps its category
    cat: dict[int, str] = {}
    for f in frames:
        for o in f.objects:
            assert cat.setdefault(o.track_id, o.category) == o.category


def test_occlusion_hides_targets_that_reappear() -> None:
    frames = _frames(scenario_presets["occlusion"].with_(frames=120))
    seen: dict[int, list[int]] = {}
    for f in frames:
        for o in f.objects:
            seen.setdefault(o.track_id, []).append(f.index)
    reappear = [t for t, ks in seen.items() if np.any(np.diff(ks) > 3)]
    assert len(reappear) >= 2, "no track vanished for > 3 frames and came back"
    # partial occlusion: some track's visible area drops well below its own median
    px: dict[int, list[int]] = {}
    for f in frames:
        for o in f.objects:
            px.setdefault(o.track_id, []).append(o.visible_px)
    assert any(min(v) < 0.5 * np.median(v) for v in px.values() if len(v) > 10)


def test_bad_config_raises_value_error() -> None:
    with pytest.raises(ValueError, match="frames"):
        SMALL.with_(frames=0)
    with pytest.raises(ValueError, match="layout"):
        SMALL.with_(layout="moon")
    with pytest.raises(ValueError, match="road_mix"):
        SMALL.with_(road_mix=(("spaceship", 1.0),))
