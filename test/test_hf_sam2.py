"""SAM2.1 / SAM3-tracker streaming segmenters on tiny random models loaded by path (as segmenter.model)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

sys.path.insert(0, str(Path(__file__).parent))
import tiny_models as tm

from aerotrack_ros.backends.hf_sam2 import (
    Sam2Segmenter,
    Sam2SegmenterConfig,
    Sam3TrackerSegmenter,
    mask_nms,
)
from aerotrack_ros.core.protocols import Segmenter
from aerotrack_ros.core.types import Detection

H, W = 96, 160


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("tiny_seg")
    return {"sam2": tm.build_sam2_video(root / "sam2"), "sam3t": tm.build_sam3_tracker_video(root / "sam3t")}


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


def test_native_mode_accumulates_objects(models) -> None:
    seg = make(models, "sam2", reset_per_segment=False, mask_nms_iou=1.0)
    clip = frames(12)
    first = seg.start(clip[0], PROMPTS[:2])
    for img in clip[1:6]:
        seg.track(img)
    seg.reset()  # ignored in native mode
    second = seg.start(clip[6], PROMPTS)
    assert sorted(first) == [1, 2] and sorted(second) == [1, 2, 3, 4, 5]
    assert seg.last_prompt_ids == {0: 3, 1: 4, 2: 5}
    assert seg.frame_index == 7  # same session, indices continue
    seg.clear()
    assert seg.num_objects == 0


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
