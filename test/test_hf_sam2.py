"""SAM2.1 / SAM3-tracker streaming segmenters on tiny random models loaded by path (as segmenter.model)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

sys.path.insert(0, str(Path(__file__).parent))

from aerotrack_ros.backends.hf_sam2 import (
    Sam2Segmenter,
    Sam2SegmenterConfig,
    Sam3TrackerSegmenter,
    mask_iou_matrix,
    mask_nms,
)
from aerotrack_ros.core.protocols import Segmenter
from aerotrack_ros.core.types import Detection

H, W = 96, 160


@pytest.fixture(scope="module")
def models(tiny_checkpoint) -> dict[str, Path]:
    return {name: tiny_checkpoint(name) for name in ("sam2", "sam3t")}


def frames(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [(rng.random((H, W, 3)) * 255).astype(np.uint8) for _ in range(n)]


PROMPTS = [Detection((10, 10, 50, 50), "car", 0.9), Detection((60, 20, 120, 80), "car", 0.8),
           Detection((100, 5, 150, 40), "truck", 0.7)]


def make(models, key: str, **kw):
    cls = Sam2Segmenter if key == "sam2" else Sam3TrackerSegmenter
    return cls(cls.Config(model=str(models[key]), local_files_only=True, **kw))


@pytest.mark.parametrize("key", ["sam2", "sam3t"])
def test_start_track_ids_and_bounded_state(models, key) -> None:
    seg = make(models, key, mask_nms_iou=1.0)
    assert isinstance(seg, Segmenter)
    clip = frames(24)
    masks = seg.start(clip[0], PROMPTS)
    assert sorted(masks) == [1, 2, 3]
    assert all(m.shape == (H, W) and m.dtype == bool for m in masks.values())
    seen_idx, held = [seg.frame_index], []
    for img in clip[1:]:
        out = seg.track(img)
        assert sorted(out) == [1, 2, 3]
        seen_idx.append(seg.frame_index)
        held.append(seg.state_frames)
    assert seen_idx == list(range(1, 25))  # frame indices keep increasing one per frame
    window = seg.memory_window
    assert max(held) <= window + 2 and held[-1] == held[-5]  # pruned: stays flat once the window is full
    s = seg.session
    assert sum(v is not None for v in s.processed_frames.values()) == 1
    for out in s.output_dict_per_obj.values():
        assert list(out["cond_frame_outputs"]) == [0]  # the prompted frame is kept
        assert min(out["non_cond_frame_outputs"]) >= 23 - window
    seg.reset()
    assert seg.num_objects == 0 and seg.state_frames == 0 and seg.frame_index == 0
    assert seg.track(clip[0]) == {}


def test_unpruned_session_grows(models) -> None:
    seg = make(models, "sam2", prune_history=False, mask_nms_iou=1.0)
    clip = frames(22)
    seg.start(clip[0], PROMPTS[:1])
    for img in clip[1:]:
        seg.track(img)
    assert seg.state_frames == 22  # every frame kept: the released code's behaviour


def test_mask_nms_at_keyframe(models) -> None:
    # mask_threshold far below every logit makes every mask the full image: all pairs have IoU 1,
    # so exactly one prompt survives — the one with the best predicted mask IoU.
    seg = make(models, "sam2", mask_threshold=-1e9, mask_nms_iou=0.5)
    img = frames(1)[0]
    masks = seg.start(img, PROMPTS)
    assert len(masks) == 1 and seg.num_objects == 1
    (j,) = seg.last_prompt_ids
    assert list(masks) == [j + 1]  # local id j+1 <-> prompts[j]; dropped prompts are absent
    off = make(models, "sam2", mask_threshold=-1e9, mask_nms_iou=1.0)
    assert sorted(off.start(img, PROMPTS)) == [1, 2, 3]


def test_mask_nms_function() -> None:
    m = np.zeros((4, 10, 10), dtype=bool)
    m[0, :5] = True
    m[1, :4] = True  # IoU 0.8 with 0
    m[2, 5:] = True  # disjoint
    m[3, 4:] = True  # IoU 5/6 with 2
    scores = np.array([0.5, 0.9, 0.4, 0.3])
    assert mask_nms(m, scores, 0.7) == [1, 2]
    assert mask_nms(m, scores, 0.85) == [1, 0, 2, 3]
    assert mask_nms(m, scores, 0.7, existing=m[2:3]) == [1]


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_native_mode_returns_local_ids_by_prompt(models) -> None:
    """One session for the stream; each keyframe's local id j+1 is prompts[j]'s object, older live objects
    follow under ids above len(prompts) with their own label (the bug: session ids read as prompt indices)."""
    seg = make(models, "sam2", reset_per_segment=False, mask_nms_iou=1.0)
    clip = frames(12)
    cars = [Detection((10, 10, 50, 50), "car", 0.9), Detection((60, 20, 120, 80), "car", 0.8)]
    truck = Detection((100, 5, 150, 40), "truck", 0.7)
    first = seg.start(clip[0], cars)
    for img in clip[1:6]:
        seg.track(img)
    seg.reset()  # ignored in native mode
    second = seg.start(clip[6], [truck])
    assert sorted(first) == [1, 2] and sorted(second) == [1, 2, 3]
    assert seg.last_prompt_ids == {0: 3}  # the truck is session object 3 ...
    assert {lo: (d.label, d.score) for lo, d in seg.extra_prompts.items()} == {2: ("car", 0.9), 3: ("car", 0.8)}
    assert seg.frame_index == 7  # same session, indices continue
    fresh = make(models, "sam2", mask_nms_iou=1.0).start(clip[6], [truck])
    assert iou(second[1], fresh[1]) > 0.99  # ... and local id 1 is its (mask-prompted) keyframe mask
    assert iou(second[1], second[2]) < 0.99 or iou(second[1], second[3]) < 0.99
    nxt = seg.track(clip[7])
    assert sorted(nxt) == [1, 2, 3]  # the same local ids for the rest of the segment
    seg.clear()
    assert seg.num_objects == 0


def test_native_mode_labels_through_the_engine(models) -> None:
    from aerotrack_ros.pipeline import build_pipeline

    pipe = build_pipeline({"query": "car, truck", "keyframe_interval": 3, "recognizer.score_threshold": 0.0,
                           "segmenter.backend": "sam2", "segmenter.model": str(models["sam2"]),
                           "segmenter.local_files_only": True, "segmenter.reset_per_segment": False,
                           "segmenter.mask_nms_iou": 1.0, "lia.max_mask_area_ratio": 1.0}, threaded=False)
    clip = frames(6)
    truck = Detection((100, 5, 150, 40), "truck", 0.7)
    pipe.recognizer.add(0, [Detection((10, 10, 50, 50), "car", 0.9)])
    pipe.recognizer.add(3, [truck])
    out = [pipe.engine.push(img, i) for i, img in enumerate(clip)]
    assert pipe.engine.stats.segmenter_errors == 0
    assert {(x.local_id, x.label) for x in out[1].instances} == {(1, "car")}
    fresh = make(models, "sam2", mask_nms_iou=1.0).start(clip[3], [truck])
    (inst,) = [x for x in out[3].instances if x.local_id == 1]
    assert inst.label == "truck" and iou(inst.mask.full(), fresh[1]) > 0.99  # the truck's object, labelled truck


def test_mask_and_box_prompts(models) -> None:
    """prompt=mask (released SAM2 variant): the keyframe masks prompt the video model; box: the boxes do."""
    img = frames(1)[0]
    by_mask = make(models, "sam2", mask_nms_iou=1.0)
    out = by_mask.start(img, PROMPTS)
    s = by_mask.session
    assert all(0 in s.mask_inputs_per_obj[s.obj_id_to_idx(o)] for o in (1, 2, 3))
    assert not any(s.point_inputs_per_obj[s.obj_id_to_idx(o)] for o in (1, 2, 3))
    by_box = make(models, "sam2", mask_nms_iou=1.0, prompt="box")
    out_box = by_box.start(img, PROMPTS)
    s = by_box.session
    assert all(0 in s.point_inputs_per_obj[s.obj_id_to_idx(o)] for o in (1, 2, 3))
    assert sorted(out) == sorted(out_box) == [1, 2, 3]
    assert all(m.shape == (H, W) for m in (*out.values(), *out_box.values()))

    # the mask prompt is the full-resolution image-path mask (best of 3), resized to the model's input
    with torch.inference_mode():
        full, scores = by_mask._image_path(*_keyframe_inputs(by_mask, img))
    assert full.shape == (3, H, W) and len(scores) == 3
    s = by_mask.session
    for j in range(3):
        fed = s.mask_inputs_per_obj[s.obj_id_to_idx(j + 1)][0]
        want = torch.nn.functional.interpolate(torch.from_numpy(full[j])[None, None].float(), size=fed.shape[-2:],
                                               mode="bilinear", align_corners=False, antialias=True) >= 0.5
        assert torch.equal(fed.bool().cpu(), want)
        assert iou(out[j + 1], full[j]) > 0.5  # the keyframe output follows it (through a 32 px low-res mask)


def _keyframe_inputs(seg, img):
    inputs = seg._pixels(img, [list(p.box) for p in PROMPTS])
    return inputs.pixel_values[0], 0, inputs.input_boxes, inputs.original_sizes


def test_full_resolution_mask_iou_is_exact() -> None:
    rng = np.random.default_rng(1)
    a = np.zeros((5, 60, 80), dtype=bool)
    b = np.zeros((4, 60, 80), dtype=bool)
    for m in (*a, *b):
        x, y = rng.integers(0, 60), rng.integers(0, 40)
        m[y : y + rng.integers(1, 20), x : x + rng.integers(1, 20)] = rng.random() > 0.2
    a[4] = False  # an empty mask: IoU 0 with everything
    dense = np.array([[(x & y).sum() / max((x | y).sum(), 1) for y in b] for x in a])
    assert np.allclose(mask_iou_matrix(a, b), dense)
    assert np.allclose(mask_iou_matrix(a, a)[:4, :4].diagonal(), 1.0)


def test_empty_prompts_and_bad_inputs(models, tmp_path) -> None:
    seg = make(models, "sam2")
    img = frames(1)[0]
    assert seg.start(img, []) == {} and seg.track(img) == {} and seg.state_frames == 0
    with pytest.raises(ValueError, match="prompts\\[1\\].box"):
        seg.start(img, [PROMPTS[0], Detection((50, 50, 40, 60), "car", 0.5)])
    with pytest.raises(ValueError, match="outside"):
        seg.start(img, [Detection((500, 500, 600, 600), "car", 0.5)])
    with pytest.raises(ValueError, match="shape"):
        seg.track(img[:, :, 0])
    with pytest.raises(ValueError, match="'sam3_tracker_video' checkpoint, expected 'sam2_video'"):
        Sam2Segmenter(Sam2SegmenterConfig(model=str(models["sam3t"]), local_files_only=True))
    with pytest.raises(ValueError, match="no such model directory"):
        Sam2Segmenter(Sam2SegmenterConfig(model=str(tmp_path / "nope")))
    with pytest.raises(ValueError, match="cuda:7"):
        Sam2Segmenter(Sam2SegmenterConfig(model=str(models["sam2"]), device="cuda:7"))
    with pytest.raises(ValueError, match="mask_nms_iou"):
        Sam2SegmenterConfig(mask_nms_iou=-0.1)
    with pytest.raises(ValueError, match="segmenter.prompt must be one of mask, box"):
        Sam2SegmenterConfig(prompt="points")
