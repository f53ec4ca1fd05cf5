"""SAM3 video segmenter (Sam3VideoModel: detector + tracker, text prompts) on a tiny model loaded by path."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

sys.path.insert(0, str(Path(__file__).parent))

from aerotrack_ros.backends.hf_sam3_video import (
    Sam3VideoSegmenter,
    Sam3VideoSegmenterConfig,
    _CvUtilsFallback,
    _install_cv_utils_fallback,
)
from aerotrack_ros.core.protocols import Segmenter
from aerotrack_ros.core.types import Detection

H, W = 96, 160
PROMPTS = [Detection((10, 10, 50, 50), "car", 0.9), Detection((60, 20, 120, 80), "red truck", 0.8)]


@pytest.fixture(scope="module")
def model(tiny_checkpoint) -> Path:
    return tiny_checkpoint("sam3v")


def frames(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [(rng.random((H, W, 3)) * 255).astype(np.uint8) for _ in range(n)]


def make(model: Path, **kw) -> Sam3VideoSegmenter:
    return Sam3VideoSegmenter(Sam3VideoSegmenterConfig(model=str(model), local_files_only=True, **kw))


def test_recognizer_boxes_are_objects_by_prompt_and_state_is_pruned(model) -> None:
    # SAM3's own detections off (threshold 1): only the Recognizer's boxes are tracked; hot-start off (it
    # would remove them: SAM3's detector never confirms them, test_hf_sam3_released)
    seg = make(model, new_det_threshold=1.0, detection_threshold=1.0, hotstart_delay=0)
    assert isinstance(seg, Segmenter)
    clip = frames(22)
    out = seg.start(clip[0], PROMPTS)
    assert sorted(out) == [1, 2] and seg.last_prompt_ids == {0: 1, 1: 2} and seg.extra_prompts == {}
    assert all(m.shape == (H, W) and m.dtype == bool and m.any() for m in out.values())
    s = seg.session
    assert [s.prompts[s.obj_id_to_prompt_id[o]] for o in (1, 2)] == ["car", "red truck"]
    idx, held = [], []
    for img in clip[1:]:
        assert sorted(seg.track(img)) == [1, 2]
        idx.append(seg.frame_index)
        held.append(seg.state_frames)
    assert idx == list(range(2, 23))  # frame indices keep increasing
    assert max(held) <= seg.memory_window + 2 and held[-1] == held[-3]  # pruned: flat once the window is full
    assert sum(v is not None for v in s.processed_frames.values()) <= 1
    seg.reset()
    assert seg.num_objects == 0 and seg.frame_index == 0 and seg.track(clip[0]) == {}


def test_unpruned_session_grows(model) -> None:
    seg = make(model, new_det_threshold=1.0, detection_threshold=1.0, prune_history=False, hotstart_delay=0)
    clip = frames(20)
    seg.start(clip[0], PROMPTS[:1])
    for img in clip[1:]:
        seg.track(img)
    assert seg.state_frames == 20


def test_own_detections_are_extra_objects_capped_by_n(model) -> None:
    seg = make(model, new_det_threshold=0.2, detection_threshold=0.2, max_objects=5)
    seg.set_phrases(["car", "bus"])
    clip = frames(4)
    out = seg.start(clip[0], PROMPTS[:1])
    for img in clip[1:]:
        out = seg.track(img)
    assert 1 in out and len(out) <= 5 and seg.num_objects <= 5  # N caps SAM3's own new objects
    assert seg.extra_prompts, "the tiny detector found nothing at threshold 0.2"
    assert set(out) - {1} <= set(seg.extra_prompts) and all(lo > 1 for lo in seg.extra_prompts)
    assert {d.label for d in seg.extra_prompts.values()} <= {"car", "bus"}
    assert all(0.2 <= d.score <= 1 for d in seg.extra_prompts.values())
    assert list(seg.session.prompts.values()) == ["car", "bus"]


def test_native_sam3_one_session_text_only(model) -> None:
    seg = make(model, new_det_threshold=0.2, detection_threshold=0.2, max_objects=4, reset_per_segment=False,
               box_prompts=False)
    clip = frames(8)
    first = seg.start(clip[0], PROMPTS)
    assert all(lo > len(PROMPTS) for lo in first)  # SAM3's own objects only, above the prompts' ids
    for img in clip[1:4]:
        seg.track(img)
    live = seg.num_objects
    seg.reset()  # ignored: one session
    second = seg.start(clip[4], PROMPTS[:1])
    assert seg.frame_index == 5 and seg.num_objects >= live > 0
    assert sorted(second) == list(range(2, 2 + len(second)))  # this segment's local ids, above len(prompts)
    assert {d.label for d in seg.extra_prompts.values()} <= {"car", "red truck"}
    with pytest.raises(ValueError, match="box_prompts:=false"):
        Sam3VideoSegmenterConfig(reset_per_segment=False)


def test_no_phrases_no_work_and_bad_inputs(model, tiny_checkpoint) -> None:
    seg = make(model)
    img = frames(1)[0]
    assert seg.start(img, []) == {} and seg.track(img) == {}
    with pytest.raises(ValueError, match="prompts\\[0\\].box"):
        seg.start(img, [Detection((50, 50, 40, 60), "car", 0.5)])
    with pytest.raises(ValueError, match="'sam2_video' checkpoint, expected 'sam3_video'"):
        make(tiny_checkpoint("sam2"))
    for bad, word in [({"new_det_threshold": 1.5}, "new_det_threshold"), ({"max_objects": 0}, "max_objects"),
                      ({"detection_threshold": float("nan")}, "detection_threshold")]:
        with pytest.raises(ValueError, match=word):
            Sam3VideoSegmenterConfig(**bad)


def test_cv_utils_stand_in() -> None:
    """The offline stand-in for SAM3's hub kernel: greedy NMS on an IoU matrix, 8-connected components."""
    ious = torch.tensor([[1.0, 0.8, 0.0], [0.8, 1.0, 0.6], [0.0, 0.6, 1.0]])
    probs = torch.tensor([0.5, 0.9, 0.4])
    assert _CvUtilsFallback.generic_nms(ious, probs, 0.7).tolist() == [1, 2]
    assert _CvUtilsFallback.generic_nms(ious, probs, 0.5).tolist() == [1]
    m = torch.zeros(1, 1, 6, 6, dtype=torch.uint8)
    m[0, 0, 0:2, 0:2] = 1  # area 4
    m[0, 0, 2, 2] = 1  # touches diagonally: the same 8-connected component (area 5)
    m[0, 0, 5, 5] = 1  # alone: area 1
    labels, counts = _CvUtilsFallback.cc_2d(m, get_counts=True)
    assert counts[0, 0, 0, 0] == 5 and counts[0, 0, 2, 2] == 5 and counts[0, 0, 5, 5] == 1
    assert labels[0, 0, 0, 0] == labels[0, 0, 2, 2] != labels[0, 0, 5, 5]
    assert counts[0, 0, 3, 0] == 0  # not in the mask
    from transformers.models.sam3_video.modeling_sam3_video import fill_holes_in_mask_scores

    scores = torch.full((1, 1, 6, 6), -1.0)
    scores[0, 0, 1:5, 1:5] = 1.0
    scores[0, 0, 2, 2] = -1.0  # a one-pixel hole
    _install_cv_utils_fallback()
    filled = fill_holes_in_mask_scores(scores, max_area=2)
    assert filled[0, 0, 2, 2] > 0  # the hole is filled (by the hub kernel where reachable, else the stand-in)


def test_native_sam3_through_the_engine_outputs_its_own_objects(model) -> None:
    """Native SAM3 (one session, text prompts only): the objects SAM3 finds itself reach the engine as
    instances labelled with the query phrase that found them (ids above the prompts, ``extra_prompts``)."""
    from aerotrack_ros.pipeline import build_pipeline

    pipe = build_pipeline({
        "query": "car, bus", "keyframe_interval": 3, "recognizer.score_threshold": 0.0,
        "segmenter.backend": "sam3_video", "segmenter.model": str(model), "segmenter.local_files_only": True,
        "segmenter.reset_per_segment": False, "segmenter.box_prompts": False, "segmenter.new_det_threshold": 0.2,
        "segmenter.detection_threshold": 0.2, "segmenter.max_objects": 4, "lia.max_mask_area_ratio": 1.0,
    }, threaded=False)
    out = [pipe.engine.push(img, 1000 + i) for i, img in enumerate(frames(6))]
    labels = {inst.label for r in out for inst in r.instances}
    assert labels and labels <= {"car", "bus"}
    assert all(inst.local_id >= 1 for r in out for inst in r.instances)
    assert any(r.instances for r in out[1:3])  # tracked between keyframes, not only on them
