"""FlowSegmenter on synthetic UAV-like clips: textured background with a slight pan, small textured objects."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import cv2
import numpy as np
import pytest

from aerotrack_ros.backends import config_from_params, make_recognizer, make_segmenter
from aerotrack_ros.backends.flow_kernels import (
    masked_ncc_maps,
    ncc_template,
    segment_means,
    segment_medians,
    subpixel_peaks,
)
from aerotrack_ros.backends.flow_segmenter import FlowSegmenter, FlowSegmenterConfig
from aerotrack_ros.core.protocols import Segmenter
from aerotrack_ros.core.types import CropMask, Detection


# ---------------------------------------------------------------------- synthetic clip generator
@dataclass
class Sprite:
    """One moving object: texture + shape mask at a float top-left position moving by ``vel`` px/frame."""

    pos: np.ndarray
    vel: np.ndarray
    texture: np.ndarray  # h x w x 3 uint8
    shape: np.ndarray  # h x w bool
    visible_until: int = 10**9  # frame index from which the object is no longer drawn


@dataclass
class Clip:
    frames: list[np.ndarray]
    masks: list[list[np.ndarray]]  # per frame, per sprite: visible bool mask (H x W)
    sprites: list[Sprite] = field(default_factory=list)

    def boxes(self, t: int) -> list[tuple[float, float, float, float] | None]:
        out = []
        for m in self.masks[t]:
            ys, xs = np.nonzero(m)
            out.append(None if ys.size == 0 else (xs.min(), ys.min(), xs.max() + 1.0, ys.max() + 1.0))
        return out


def make_sprite(rng: np.random.Generator, pos: tuple[float, float], speed: tuple[float, float] = (1, 3),
                size: tuple[int, int] = (12, 40)) -> Sprite:
    sh, sw = (int(v) for v in rng.integers(size[0], size[1] + 1, size=2))
    yy, xx = np.mgrid[0:sh, 0:sw]
    if rng.random() < 0.5:
        shape = np.ones((sh, sw), bool)
    else:
        shape = ((yy - (sh - 1) / 2) / (sh / 2)) ** 2 + ((xx - (sw - 1) / 2) / (sw / 2)) ** 2 <= 1
    base = rng.integers(40, 216, size=3)
    texture = np.clip(base + rng.normal(0, 14, (sh, sw, 3)), 0, 255).astype(np.uint8)
    ang = rng.uniform(0, 2 * math.pi)
    spd = rng.uniform(*speed)
    return Sprite(np.array(pos, float), np.array([spd * math.cos(ang), spd * math.sin(ang)]), texture, shape)


def make_background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Smoothed colour noise (ground-like texture), values spread over 0..255."""
    noise = rng.normal(0, 1, (h, w, 3)).astype(np.float32)
    tex = cv2.GaussianBlur(noise, (0, 0), 3.0) + 0.5 * cv2.GaussianBlur(noise, (0, 0), 1.0)
    tex = (tex - tex.mean()) / (tex.std() + 1e-6)
    return np.clip(128 + 45 * tex, 0, 255).astype(np.uint8)


def render(h: int, w: int, sprites: list[Sprite], n_frames: int, pan: tuple[float, float],
           seed: int) -> Clip:
    rng = np.random.default_rng(seed)
    margin = math.ceil(max(abs(pan[0]), abs(pan[1])) * n_frames) + 4
    world = make_background(rng, h + 2 * margin, w + 2 * margin)
    frames, masks = [], []
    for t in range(n_frames):
        shift = np.float32([[1, 0, -(margin + pan[0] * t)], [0, 1, -(margin + pan[1] * t)]])
        img = cv2.warpAffine(world, shift, (w, h), flags=cv2.INTER_LINEAR)
        full = []
        for s in sprites:
            m = np.zeros((h, w), bool)
            if t < s.visible_until:
                x0, y0 = (round(v) for v in s.pos + s.vel * t)
                sh, sw = s.shape.shape
                cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(w, x0 + sw), min(h, y0 + sh)
                if cx1 > cx0 and cy1 > cy0:
                    sub = s.shape[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
                    img[cy0:cy1, cx0:cx1][sub] = s.texture[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0][sub]
                    m[cy0:cy1, cx0:cx1] = sub
            for prev in full:  # later sprites are drawn on top: they occlude earlier ones
                prev &= ~m
            full.append(m)
        frames.append(np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8))  # sensor noise
        masks.append(full)
    return Clip(frames, masks, sprites)


def grid_clip(h: int = 240, w: int = 320, n: int = 8, n_frames: int = 26, seed: int = 0,
              pan: tuple[float, float] = (0.4, 0.25), size: tuple[int, int] = (12, 40)) -> Clip:
    """``n`` non-overlapping objects on a jittered grid, 1–3 px/frame, slight global pan."""
    rng = np.random.default_rng(seed)
    cols = math.ceil(math.sqrt(n * w / h))
    rows = math.ceil(n / cols)
    cells = rng.permutation(rows * cols)[:n]
    sprites = []
    for c in cells:
        cy, cx = divmod(int(c), cols)
        pos = ((cx + 0.5) * w / cols - 20 + rng.uniform(-5, 5), (cy + 0.5) * h / rows - 20 + rng.uniform(-5, 5))
        sprites.append(make_sprite(rng, pos, size=size))
    return render(h, w, sprites, n_frames, pan, seed + 1)


def prompts(clip: Clip, t: int = 0) -> list[Detection]:
    return [Detection(b, "car", 0.9) for b in clip.boxes(t)]


def full(m: np.ndarray | CropMask) -> np.ndarray:
    return m.full() if isinstance(m, CropMask) else m


def iou(a: np.ndarray | CropMask, b: np.ndarray | CropMask) -> float:
    a, b = full(a), full(b)
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 1.0


def run(seg: FlowSegmenter, clip: Clip, dets: list[Detection]) -> list[dict[int, CropMask]]:
    outs = [seg.start(clip.frames[0], dets)]
    outs += [seg.track(f) for f in clip.frames[1:]]
    return outs


def mean_iou(out: dict[int, CropMask], truth: list[np.ndarray]) -> float:
    return float(np.mean([iou(out[j + 1], m) if j + 1 in out else 0.0 for j, m in enumerate(truth)]))


# ---------------------------------------------------------------------- tests
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_propagation_keeps_masks_on_objects(seed: int) -> None:
    clip = grid_clip(h=360, w=480, n=8, seed=seed)
    seg = FlowSegmenter()
    outs = run(seg, clip, prompts(clip))
    assert mean_iou(outs[0], clip.masks[0]) >= 0.85  # keyframe box → mask (GrabCut on ROI)
    # objects still >= 80 % visible at the last frame must still be tracked, with their mask on them
    kept = [k for k in range(8) if clip.masks[-1][k].sum() >= 0.8 * clip.masks[0][k].sum()]
    assert len(kept) >= 5
    ious = [iou(outs[-1][k + 1], clip.masks[-1][k]) if k + 1 in outs[-1] else 0.0 for k in kept]
    assert np.mean(ious) >= 0.8, ious
    # every returned mask is a tight crop of the 360 x 480 frame, not a full-frame array
    for m in outs[-1].values():
        assert isinstance(m, CropMask) and m.image_size == (360, 480) and m.crop.dtype == bool
        assert m.crop.shape[0] < 60 and m.crop.shape[1] < 60 and m.area == np.count_nonzero(m.crop) > 0
        assert m.crop[0].any() and m.crop[-1].any() and m.crop[:, 0].any() and m.crop[:, -1].any()


def test_protocol_and_state_frames() -> None:
    clip = grid_clip(n=3, n_frames=3)
    seg = FlowSegmenter()
    assert isinstance(seg, Segmenter)
    assert seg.state_frames == 0
    assert seg.track(clip.frames[0]) == {}  # nothing started
    assert set(seg.start(clip.frames[0], prompts(clip))) == {1, 2, 3}
    assert seg.state_frames == 1
    assert set(seg.track(clip.frames[1])) == {1, 2, 3}
    assert seg.state_frames == 1
    seg.reset()
    assert seg.state_frames == 0 and seg.track(clip.frames[2]) == {}
    # start() drops the previous segment: only the new prompts exist
    assert set(seg.start(clip.frames[2], prompts(clip)[:1])) == {1}


def test_object_leaving_the_image_ends() -> None:
    rng = np.random.default_rng(3)
    inside = make_sprite(rng, (100, 100), speed=(1, 1.5))
    leaving = make_sprite(rng, (250, 60), speed=(1, 1))
    leaving.vel = np.array([3.0, 0.0])  # exits the 320 px wide image within 25 frames
    clip = render(240, 320, [inside, leaving], 26, (0.3, 0.2), seed=4)
    outs = run(FlowSegmenter(), clip, prompts(clip))
    gone = next(t for t, m in enumerate(clip.masks) if m[1].sum() < 0.5 * clip.masks[0][1].sum())
    assert 2 in outs[gone - 3]  # tracked while mostly inside
    assert all(2 not in o for o in outs[gone + 2:])  # ended once it is (mostly) out
    assert 1 in outs[-1] and iou(outs[-1][1], clip.masks[-1][0]) >= 0.7


def test_vanishing_object_ends() -> None:
    clip0 = grid_clip(n=4, n_frames=1, seed=5)
    sprites = clip0.sprites
    sprites[2].visible_until = 10
    clip = render(240, 320, sprites, 20, (0.4, 0.25), seed=6)
    outs = run(FlowSegmenter(), clip, prompts(clip))
    assert 3 in outs[9]
    assert all(3 not in o for o in outs[12:])
    assert {1, 2, 4} <= set(outs[-1])


def test_occluded_object_ends_occluder_survives() -> None:
    rng = np.random.default_rng(7)
    under = make_sprite(rng, (140, 100), speed=(0.2, 0.2), size=(20, 20))
    over = make_sprite(rng, (60, 95), speed=(1, 1), size=(30, 30))
    for s, colour in ((under, (200, 70, 60)), (over, (50, 80, 200))):  # clearly different colours
        s.texture = np.clip(s.texture.astype(int) - s.texture.mean(axis=(0, 1)) + colour, 0, 255).astype(np.uint8)
    under.vel, over.vel = np.array([0.0, 0.0]), np.array([4.0, 0.0])  # covers `under` from ~frame 14
    clip = render(240, 320, [under, over], 30, (0.0, 0.0), seed=8)
    outs = run(FlowSegmenter(), clip, prompts(clip))
    covered = next(t for t, m in enumerate(clip.masks) if m[0].sum() < 0.3 * clip.masks[0][0].sum())
    assert 1 in outs[covered - 8]
    assert all(1 not in o for o in outs[covered:])
    assert 2 in outs[-1] and iou(outs[-1][2], clip.masks[-1][1]) >= 0.7


def test_bad_prompts_are_skipped() -> None:
    clip = grid_clip(n=2, n_frames=2)
    good = prompts(clip)
    bad = [Detection((float("nan"), 1, 5, 5), "car", 0.9), Detection((50, 50, 40, 60), "car", 0.9),
           Detection((400, 300, 420, 320), "car", 0.9), Detection((1, 2, 3), "car", 0.9)]  # type: ignore[arg-type]
    seg = FlowSegmenter()
    out = seg.start(clip.frames[0], [bad[0], good[0], bad[1], bad[2], good[1], bad[3]])
    assert set(out) == {2, 5}  # local id j + 1 belongs to prompts[j]
    assert set(seg.track(clip.frames[1])) == {2, 5}


def test_tiny_and_border_boxes_give_masks_inside_the_box() -> None:
    img = grid_clip(n=1, n_frames=1).frames[0]
    seg = FlowSegmenter()
    out = seg.start(img, [Detection((50.2, 60.7, 57.9, 66.1), "person", 0.5),
                          Detection((-5.0, -3.0, 30.0, 20.0), "car", 0.5)])
    tiny = out[1].full()
    ys, xs = np.nonzero(tiny)
    assert 20 <= tiny.sum() <= 48 and xs.min() >= 50 and xs.max() <= 57 and ys.min() >= 60 and ys.max() <= 66
    ys, xs = np.nonzero(out[2].full())
    assert out[2].area > 0 and xs.max() < 30 and ys.max() < 20


def test_wrong_images_raise_value_error() -> None:
    clip = grid_clip(n=1, n_frames=1)
    seg = FlowSegmenter()
    with pytest.raises(ValueError, match="dtype"):
        seg.start(clip.frames[0].astype(np.float32), prompts(clip))
    with pytest.raises(ValueError, match="shape"):
        seg.start(clip.frames[0][..., 0], prompts(clip))
    with pytest.raises(ValueError, match="numpy"):
        seg.start([[0]], prompts(clip))  # type: ignore[arg-type]
    seg.start(clip.frames[0], prompts(clip))
    with pytest.raises(ValueError, match="differs"):
        seg.track(clip.frames[0][:100])


def test_mask_nms_keeps_the_higher_score() -> None:
    clip = grid_clip(n=2, n_frames=1)
    b = clip.boxes(0)
    dets = [Detection(b[0], "car", 0.4), Detection(b[0], "car", 0.9), Detection(b[1], "car", 0.5)]
    assert set(FlowSegmenter().start(clip.frames[0], dets)) == {1, 2, 3}
    assert set(FlowSegmenter(FlowSegmenterConfig(mask_nms_iou=0.5)).start(clip.frames[0], dets)) == {2, 3}


@pytest.mark.parametrize("method", ["color", "box"])
def test_other_mask_methods_track(method: str) -> None:
    clip = grid_clip(h=360, w=480, n=8, seed=0, n_frames=11)
    outs = run(FlowSegmenter(FlowSegmenterConfig(mask_method=method)), clip, prompts(clip))
    assert mean_iou(outs[0], clip.masks[0]) >= (0.85 if method == "color" else 0.75)
    assert mean_iou(outs[-1], clip.masks[-1]) >= (0.7 if method == "color" else 0.6)


def test_registry_and_params() -> None:
    seg = make_segmenter("flow", {"flow_preset": "fast", "min_area_px": 6.0, "mask_method": "color"})
    assert isinstance(seg, FlowSegmenter) and seg.config.min_area_px == 6 and seg.config.flow_preset == "fast"
    with pytest.raises(ValueError, match="max_grow"):
        make_segmenter("flow", {"max_grow": 3})
    with pytest.raises(ValueError, match="'flow'"):
        make_segmenter("nope", {})
    with pytest.raises(ValueError, match="yolo_world"):
        make_recognizer("nope", {})
    with pytest.raises(ValueError, match="flow_preset"):
        config_from_params(FlowSegmenterConfig, {"flow_preset": "slow"})
    with pytest.raises(ValueError, match="min_area_px"):
        config_from_params(FlowSegmenterConfig, {"min_area_px": 2.5})


def test_box_prompt_segmenter_for_the_dataset_builder() -> None:
    from aerotrack_ros.backends.flow_segmenter import box_prompt_segmenter

    clip = grid_clip(n=4, n_frames=1)
    boxes = [p.box for p in prompts(clip)] + [(-50.0, -50.0, -10.0, -10.0)]
    masks = box_prompt_segmenter()(clip.frames[0], boxes)
    assert len(masks) == len(boxes)
    for m, truth in zip(masks[:-1], clip.masks[0], strict=True):
        assert iou(m, truth) > 0.6
    assert not masks[-1].any()  # a box outside the image gives an empty clipped rectangle


def _bag_keyframe(name: str = "dense.mcap") -> tuple[np.ndarray, list[Detection]]:
    """The first image of a bundled bag and the detections recorded for it."""
    from pathlib import Path

    from aerotrack_ros.bag import detections_from_msg, image_to_rgb, open_bag

    reader = open_bag(str(Path(__file__).resolve().parents[1] / "bags" / name))
    image, dets = None, {}
    for m in reader.messages():
        if m.topic == "/detections":
            stamp, found = detections_from_msg(m.msg)
            dets[stamp] = found
        elif "image" in m.topic and image is None:
            image = m.msg
        if image is not None and dets:
            break
    stamp = image.header.stamp.sec * 10**9 + image.header.stamp.nanosec
    return image_to_rgb(image), list(dets.get(stamp) or next(iter(dets.values())))


def test_grabcut_refinement_is_deterministic_and_switchable_by_parameter() -> None:
    """GrabCut draws its k-means++ seeds from OpenCV's per-thread RNG: masks must not depend on what ran
    before or on the thread (replay's bytes are the same for any ``threads``)."""
    frame, dets = _bag_keyframe()
    assert len(dets) >= 50

    def keyframe(params: dict) -> dict[int, CropMask]:
        return make_segmenter("flow", params).start(frame, dets)

    first = keyframe({})
    rng = np.random.default_rng(0)
    for _ in range(3):  # moves this thread's OpenCV RNG
        cv2.kmeans(rng.random((50, 3), np.float32), 3, None, (cv2.TERM_CRITERIA_MAX_ITER, 5, 1.0), 2,
                   cv2.KMEANS_PP_CENTERS)
    again = [keyframe({})]
    t = threading.Thread(target=lambda: again.append(keyframe({})))
    t.start()
    t.join()
    for other in again:
        assert first.keys() == other.keys()
        assert all(np.array_equal(first[k].full(), other[k].full()) for k in first)
    plain = keyframe({"refine": "none"})
    assert first.keys() == plain.keys()
    assert sum(not np.array_equal(first[k].full(), plain[k].full()) for k in first) >= 5  # it does refine


@pytest.mark.parametrize("bad", [{"refine": "snake"}, {"refine_pad": -0.1}, {"color_strikes": 0},
                                 {"mask_nms_iou": 1.5}, {"flow_scale": 0.0}, {"flow_preset": "slow"},
                                 {"color_ratio": 0.0}, {"grabcut_iters": 2.5}])
def test_bad_tracking_params_raise(bad: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        FlowSegmenterConfig(**bad)


def test_fast_object_stays_locked_with_colour_masks() -> None:
    """An object moving 2.4 px/frame against the pan (seed 2, object 4): the match keeps it, no colour end."""
    clip = grid_clip(h=360, w=480, n=8, seed=2)
    outs = run(FlowSegmenter(FlowSegmenterConfig(mask_method="color")), clip, prompts(clip))
    assert 4 in outs[-1] and iou(outs[-1][4], clip.masks[-1][3]) >= 0.8


# ---------------------------------------------------------------------- batched kernels == per-object formulas
def _reference_ncc(window: np.ndarray, patch: np.ndarray, weights: np.ndarray) -> np.ndarray | None:
    """The per-object masked NCC the batched kernel replaces (three plain correlations)."""
    n = float(weights.sum())
    t = weights * (patch - float((patch * weights).sum()) / n)
    t_energy = float((t * t).sum())
    if n < 4 or t_energy < 4.0 * n:
        return None
    win = window.astype(np.float32)
    num = cv2.matchTemplate(win, t, cv2.TM_CCORR)
    s1 = cv2.matchTemplate(win, weights, cv2.TM_CCORR)
    s2 = cv2.matchTemplate(win * win, weights, cv2.TM_CCORR)
    var = np.maximum(s2 - s1 * s1 / n, 1e-6)
    return num / np.sqrt(var * t_energy)


def test_segment_medians_equal_numpy_median_per_object() -> None:
    rng = np.random.default_rng(0)
    counts = np.array([1, 2, 3, 4, 7, 150, 263, 1, 2])
    vals = rng.normal(0, 3, (counts.sum(), 2)).astype(np.float32)
    vals[5:9] = vals[4]  # ties
    vals[20:30, 1] = 0.0
    vals[30:35, 0] = -0.0
    got = segment_medians(vals, counts)
    s = np.cumsum(counts) - counts
    want = np.array([np.median(vals[a:a + c], axis=0) for a, c in zip(s, counts, strict=True)])
    assert got.dtype == np.float32 and np.array_equal(got, want)


def test_segment_means_equal_numpy_mean_per_object() -> None:
    rng = np.random.default_rng(1)
    counts = np.array([1, 5, 300, 2])
    pix = rng.integers(0, 256, (counts.sum(), 3), dtype=np.uint8)
    s = np.cumsum(counts) - counts
    want = np.array([pix[a:a + c].mean(axis=0) for a, c in zip(s, counts, strict=True)])
    assert np.array_equal(segment_means(pix, counts), want)


def test_batched_ncc_and_peaks_equal_the_per_object_match() -> None:
    rng = np.random.default_rng(2)
    gray = cv2.GaussianBlur(rng.integers(0, 256, (200, 260), dtype=np.uint8), (5, 5), 1.5)
    r, windows, templates, energy, counts, refs = 4, [], [], [], [], []
    for ph, pw in [(7, 9), (16, 26), (30, 12), (5, 5), (40, 61)]:
        y, x = int(rng.integers(0, 200 - ph - 2 * r)), int(rng.integers(0, 260 - pw - 2 * r))
        patch = gray[y + 3:y + 3 + ph, x + 5:x + 5 + pw] + rng.normal(0, 2, (ph, pw)).astype(np.float32)
        weights = _ellipse_mask(ph, pw).astype(np.float32)
        window = gray[y:y + ph + 2 * r, x:x + pw + 2 * r]
        t, te, n = ncc_template(patch, weights)
        windows.append(window)
        templates.append((t, weights))
        energy.append(te)
        counts.append(n)
        refs.append(_reference_ncc(window, patch, weights))
    res = masked_ncc_maps(windows, templates, np.array(energy), np.array(counts), 2 * r + 1)
    assert np.array_equal(res, np.stack(refs))
    prior = (0.25 * ((np.mgrid[0:9, 0:9].astype(np.float32) - 4.0) ** 2).sum(axis=0) / 16.0).astype(np.float32)
    ix, iy, peak, sub = subpixel_peaks(res, prior)
    for k, ref in enumerate(refs):
        _, _, _, (x, y) = cv2.minMaxLoc(ref - prior)
        assert (ix[k], iy[k], peak[k]) == (x, y, ref[y, x])
        for axis, (i, n) in enumerate(((x, 9), (y, 9))):
            if 0 < i < n - 1:
                a, b, c = ((ref[y, i - 1], ref[y, i], ref[y, i + 1]) if axis == 0
                           else (ref[i - 1, x], ref[i, x], ref[i + 1, x]))
                den = a - 2 * b + c
                assert sub[k, axis] == (0.5 * (a - c) / den if den < 0 else 0.0)
    flat = np.full((6, 6), 100.0, np.float32)
    assert ncc_template(flat, np.ones((6, 6), np.float32)) is None  # nothing to lock on to


def _ellipse_mask(h: int, w: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    return ((yy - (h - 1) / 2) / (h / 2)) ** 2 + ((xx - (w - 1) / 2) / (w / 2)) ** 2 <= 1


# ---------------------------------------------------------------------- hand-over between threads, immutable outputs
def test_runs_from_another_thread_with_the_same_masks() -> None:
    clip = grid_clip(h=360, w=480, n=10, seed=3, n_frames=12)
    def key(outs: list[dict[int, CropMask]]) -> list[dict]:
        return [{k: (m.x0, m.y0, m.crop.tobytes()) for k, m in o.items()} for o in outs]

    here = key(run(FlowSegmenter(), clip, prompts(clip)))
    seg = FlowSegmenter()  # built here, driven from a worker thread only
    got: list = []
    worker = threading.Thread(target=lambda: got.extend(run(seg, clip, prompts(clip))))
    worker.start()
    worker.join(timeout=120)
    assert not worker.is_alive()
    assert key(got) == here
    assert len(here[-1]) >= 6


def test_returned_masks_are_read_only_and_survive_later_frames() -> None:
    clip = grid_clip(n=4, n_frames=6, seed=1)
    seg = FlowSegmenter()
    first = seg.start(clip.frames[0], prompts(clip))
    kept = {k: (m.x0, m.y0, m.crop.copy()) for k, m in first.items()}
    for f in clip.frames[1:]:
        later = seg.track(f)
    assert set(later) == set(first)
    for k, m in first.items():  # a consumer may still hold frame 0's masks while later frames run
        assert (m.x0, m.y0) == kept[k][:2] and np.array_equal(m.crop, kept[k][2])
        with pytest.raises(ValueError):
            m.crop[0, 0] = not m.crop[0, 0]
    assert all(not m.crop.flags.writeable for m in later.values())


# ---------------------------------------------------------------------- occlusion: withheld, coasting, shown again
def _under_canopy_clip() -> Clip:
    """A red 20 x 12 car driving 3 px/frame under a static green 26 x 28 canopy and out again (36 frames)."""
    rng = np.random.default_rng(11)
    car = make_sprite(rng, (20, 100), size=(14, 14))
    car.shape = np.ones((12, 20), bool)
    car.texture = np.clip(rng.normal((200, 60, 50), 14, (12, 20, 3)), 0, 255).astype(np.uint8)
    canopy = make_sprite(rng, (80, 92), size=(24, 24))
    canopy.shape = np.ones((28, 26), bool)
    canopy.texture = np.clip(rng.normal((60, 110, 50), 20, (28, 26, 3)), 0, 255).astype(np.uint8)
    car.vel, canopy.vel = np.array([3.0, 0.0]), np.array([0.0, 0.0])
    return render(240, 320, [car, canopy], 36, (0.0, 0.0), seed=12)


def test_occluded_object_is_withheld_then_shown_again_on_itself() -> None:
    """Under the canopy the car's mask is withheld (no mask on the canopy: no ghost), it coasts on its own
    motion and is shown again, on the car, once the colour under it is the car's; ``hide_frames: 0`` is the
    earlier behaviour (the object ends for the rest of the segment)."""
    clip = _under_canopy_clip()
    dets = prompts(clip)[:1]  # the car only
    vis = [m[0].sum() / clip.masks[0][0].sum() for m in clip.masks]
    seg = make_segmenter("flow", {})
    outs = run(seg, clip, dets)
    assert all(1 in outs[t] for t in range(14))  # visible: tracked
    assert all(1 not in outs[t] for t in range(len(vis)) if vis[t] < 0.4)  # mostly hidden: withheld
    back = [t for t in range(20, 36) if 1 in outs[t]]
    assert back and back[0] <= 29 and back == list(range(back[0], 36))
    assert all(iou(outs[t][1], clip.masks[t][0]) >= 0.85 for t in back)
    assert seg.counts == {"hidden": 1, "reappeared": 1, "ended_hidden": 0}
    old = run(make_segmenter("flow", {"hide_frames": 0}), clip, dets)
    assert all(1 not in o for o in old[20:])


def test_hidden_object_ends_after_hide_frames() -> None:
    clip = _under_canopy_clip()
    seg = make_segmenter("flow", {"hide_frames": 3})
    outs = run(seg, clip, prompts(clip)[:1])
    assert all(1 not in o for o in outs[20:]) and seg.counts["ended_hidden"] == 1


def test_camera_similarity_recovers_rotation_and_scale() -> None:
    from aerotrack_ros.backends.flow_segmenter import camera_similarity

    h, w = 240, 320
    ys, xs = np.mgrid[0:h, 0:w]
    p = np.stack([xs, ys], -1).astype(float)
    s, a, c = 1.02, 0.015, np.array([w / 2, h / 2])
    fwd = s * np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    prev = (p - c) @ np.linalg.inv(fwd).T + c + (1.5, -0.7)  # backward flow: where each pixel was
    flow = (prev - p).astype(np.float32)
    flow[100:130, 100:140] += (4.0, 1.0)  # a moving object: the refit drops it
    got_s, got_a = camera_similarity(flow)
    assert abs(got_s - s) < 1e-3 and abs(got_a - a) < 1e-3
    assert camera_similarity(np.zeros((h, w, 2), np.float32)) == (1.0, 0.0)


@pytest.mark.parametrize("bad", [{"hide_frames": -1}, {"warp_min": -0.1}])
def test_bad_hiding_and_warp_params_raise(bad: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        FlowSegmenterConfig(**bad)


def test_published_mask_drops_the_occluders_pixels() -> None:
    """While the car slides under the canopy its published mask keeps the car's visible part only: the
    pixels of the canopy's colour (never seen on the car, seen beside it at the keyframe) are dropped;
    the tracked template stays whole (the car is shown again on itself). ``trim_bg: false``: the whole
    template is published, canopy included."""
    clip = _under_canopy_clip()
    dets = prompts(clip)[:1]
    canopy = clip.masks[0][1]
    vis = [m[0].sum() / clip.masks[0][0].sum() for m in clip.masks]
    on, off = (run(make_segmenter("flow", {"trim_bg": v}), clip, dets) for v in (True, False))
    partial = [t for t in range(1, 36) if 0.4 <= vis[t] < 0.95 and 1 in on[t] and 1 in off[t]]
    assert len(partial) >= 3
    for t in partial:
        assert np.count_nonzero(full(on[t][1]) & canopy) <= 0.05 * on[t][1].area
        assert np.count_nonzero(full(off[t][1]) & canopy) >= 0.1 * off[t][1].area
        assert iou(on[t][1], clip.masks[t][0]) >= iou(off[t][1], clip.masks[t][0]) + 0.05
    unoccluded = [t for t in range(1, 36) if vis[t] == 1.0 and 1 in on[t]]
    assert unoccluded and all(on[t][1].area == off[t][1].area for t in unoccluded)  # nothing to drop
    assert [sorted(o) for o in on] == [sorted(o) for o in off]  # the same objects shown in every frame
