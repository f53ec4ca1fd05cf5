"""Back-end parameters: each back-end's own config class, one value rule, presets per back-end column."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import pytest

from aerotrack_ros.backends import (
    RECOGNIZERS,
    SEGMENTERS,
    config_class,
    config_from_params,
    load_class,
    make_segmenter,
)
from aerotrack_ros.backends.detections import DetectionsRecognizerConfig
from aerotrack_ros.backends.flow_segmenter import FlowSegmenterConfig
from aerotrack_ros.backends.hf_recognizers import GroundingDinoConfig, Owlv2Config, Sam3RecognizerConfig
from aerotrack_ros.backends.hf_sam2 import Sam2SegmenterConfig, Sam3TrackerSegmenterConfig
from aerotrack_ros.backends.hf_sam3_video import Sam3VideoSegmenterConfig
from aerotrack_ros.backends.presets import CATEGORY_PRESETS
from aerotrack_ros.backends.yolo_world import YoloWorldConfig
from aerotrack_ros.params import backend_fields, coerce, load_params_file, parse_overrides, resolve

EXPECTED = {
    ("recognizer", "detections"): DetectionsRecognizerConfig,
    ("recognizer", "grounding_dino"): GroundingDinoConfig,
    ("recognizer", "owlv2"): Owlv2Config,
    ("recognizer", "sam3"): Sam3RecognizerConfig,
    ("recognizer", "yolo_world"): YoloWorldConfig,
    ("segmenter", "flow"): FlowSegmenterConfig,
    ("segmenter", "sam2"): Sam2SegmenterConfig,
    ("segmenter", "sam3"): Sam3TrackerSegmenterConfig,
    ("segmenter", "sam3_video"): Sam3VideoSegmenterConfig,
}
CONFIG = Path(__file__).resolve().parents[1] / "config" / "aerotrack.yaml"


def test_every_backend_names_its_own_config_class() -> None:
    assert set(EXPECTED) == {("recognizer", n) for n in RECOGNIZERS} | {("segmenter", n) for n in SEGMENTERS}
    for (kind, name), cfg in EXPECTED.items():
        cls = load_class(RECOGNIZERS if kind == "recognizer" else SEGMENTERS, name, kind)
        assert config_class(cls) is cfg is cls.Config, (kind, name)
    # The bug this replaces: the recognizers' fields are their own, e.g. Grounding DINO's text threshold.
    s = resolve({"recognizer.backend": "grounding_dino", "recognizer.text_threshold": 0.3})
    assert s.recognizer_params["text_threshold"] == 0.3 and "infer_scale" in s.recognizer_params
    assert backend_fields("segmenter", "sam3")["model"] == "facebook/sam3"  # not SAM2.1's default
    with pytest.raises(ValueError, match="recognizer.text_threshold"):
        resolve({"recognizer.backend": "owlv2", "recognizer.text_threshold": 0.3})

    class NoConfig:
        def __init__(self, config: GroundingDinoConfig) -> None: ...

    with pytest.raises(ValueError, match="class attribute Config"):
        config_class(NoConfig)


@pytest.mark.parametrize("kind,value,expected", [
    (bool, True, True), (bool, "true", True), (bool, "False", False), (bool, "yes", True),
    (int, 3, 3), (int, "3", 3), (int, 6.0, 6), (float, 1, 1.0), (float, "0.5", 0.5), (float, "1e-3", 0.001),
    (str, "car", "car"), (str, 7, "7"), (str, True, "true"), (str, "true", "true"), (None, [1, 2], [1, 2]),
])
def test_coerce_accepts(kind, value, expected) -> None:
    out = coerce("x", value, kind)
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize("kind,value,word", [
    (bool, 1, "true or false"), (bool, "maybe", "true or false"), (bool, "", "true or false"),
    (int, 2.5, "integer"), (int, True, "integer"), (int, "2.5", "integer"), (int, "many", "integer"),
    (float, True, "number"), (float, "fast", "number"), (float, [0.5], "number"), (str, [1], "string"),
])
def test_coerce_refuses(kind, value, word) -> None:
    with pytest.raises(ValueError, match=f"parameter x must be .*{word}"):
        coerce("x", value, kind)


def test_one_rule_for_params_registry_and_cli() -> None:
    """The table's names, back-end fields built by the registry and ``-p`` strings follow the same rule."""
    s = resolve({"lia.enabled": "false", "keyframe_interval": "10", "recognizer.backend": "grounding_dino",
                 "recognizer.half": "true", "recognizer.box_threshold": "0.3"})
    assert s.lia.enabled is False and s.engine.keyframe_interval == 10
    assert s.recognizer_params["half"] is True and s.recognizer_params["box_threshold"] == 0.3
    cfg = config_from_params(GroundingDinoConfig, {"half": "true", "box_threshold": "0.3", "text_threshold": 1})
    assert (cfg.half, cfg.box_threshold, cfg.text_threshold) == (True, 0.3, 1.0)
    seg = make_segmenter("flow", {"roi_pad": "0.25", "min_area_px": "6"})
    assert (seg.config.roi_pad, seg.config.min_area_px) == (0.25, 6)
    # '-p name:=value' values are YAML, as ROS parses them; a quoted 'true' is a string and still a bool here.
    p = parse_overrides(["recognizer.half:='true'", "lia.enabled:=false", "segmenter.prompt:=box"])
    s = resolve({**p, "recognizer.backend": "owlv2", "segmenter.backend": "sam2"})
    assert s.recognizer_params["half"] is True and s.lia.enabled is False and s.segmenter_params["prompt"] == "box"
    for bad, word in [({"lia.enabled": 1}, "lia.enabled must be true or false"),
                      ({"keyframe_interval": 2.5}, "keyframe_interval must be an integer"),
                      ({"recognizer.backend": "sam3", "recognizer.half": "sometimes"}, "recognizer.half"),
                      ({"segmenter.backend": "sam2", "segmenter.prompt": "points"}, "segmenter.prompt")]:
        with pytest.raises(ValueError, match=word):
            make = resolve(bad)
            make_segmenter(make.segmenter_backend, make.segmenter_params)


# -- presets --------------------------------------------------------------------------------------
PERSON = CATEGORY_PRESETS["person"]
# back-end → its own parameters under preset person (the paper's columns) and the one effective threshold
REC_PRESET = {
    "grounding_dino": ({"box_threshold": 0.20, "text_threshold": 0.25, "infer_scale": 1.1}, 0.20),
    "yolo_world": ({"box_threshold": 0.002, "image_size": 1920}, 0.002),
    "sam3": ({"box_threshold": 0.65}, 0.65),
    "owlv2": ({"box_threshold": 0.1}, 0.1),  # no column in the paper: the back-end's default
    "detections": ({}, 0.20),  # an external detector: the Grounding DINO column
}
SEG_PRESET = {"sam2": {"mask_nms_iou": 0.40}, "sam3": {"mask_nms_iou": 0.40},
              "sam3_video": {"new_det_threshold": 0.65, "max_objects": 100}, "flow": {"mask_nms_iou": 1.0}}


@pytest.mark.parametrize("rec", sorted(REC_PRESET))
@pytest.mark.parametrize("seg", sorted(SEG_PRESET))
def test_preset_sets_each_backends_own_columns(rec: str, seg: str) -> None:
    s = resolve({"recognizer.backend": rec, "segmenter.backend": seg, "recognizer.preset": "person"})
    own, threshold = REC_PRESET[rec]
    assert {k: s.recognizer_params[k] for k in own} == own
    assert {k: s.segmenter_params[k] for k in SEG_PRESET[seg]} == SEG_PRESET[seg]
    r = s.recognizer
    assert (r.budget, r.max_detections, r.nms_iou, r.score_threshold) == (100, 150, 0.25, threshold)
    if "box_threshold" in own:  # one effective threshold: the engine never cuts above the back-end's
        assert r.score_threshold == s.recognizer_params["box_threshold"]


def test_without_preset_the_score_filter_follows_the_backend() -> None:
    assert resolve({"recognizer.backend": "yolo_world"}).recognizer.score_threshold == 0.003
    assert resolve({"recognizer.backend": "owlv2"}).recognizer.score_threshold == 0.1
    assert resolve({"recognizer.backend": "detections"}).recognizer.score_threshold == 0.25
    # SAM3 video's own object cap is the budget N unless set
    assert resolve({"segmenter.backend": "sam3_video", "recognizer.budget": 9}).segmenter_params["max_objects"] == 9
    s = resolve({"segmenter.backend": "sam3_video", "recognizer.budget": 9, "segmenter.max_objects": 4})
    assert s.segmenter_params["max_objects"] == 4
    s = resolve({"recognizer.backend": "grounding_dino", "recognizer.score_threshold": 0.0})
    assert s.recognizer.score_threshold == 0.0 == s.recognizer_params["box_threshold"]


def test_explicit_values_win_over_the_preset(caplog) -> None:
    base = {"recognizer.backend": "grounding_dino", "segmenter.backend": "sam2", "recognizer.preset": "person"}
    s = resolve({**base, **parse_overrides(["recognizer.box_threshold:=0.3", "recognizer.budget:=7",
                                            "segmenter.mask_nms_iou:=0.6"])})
    assert (s.recognizer_params["box_threshold"], s.recognizer.score_threshold) == (0.3, 0.3)
    assert (s.recognizer.budget, s.recognizer.max_detections, s.segmenter_params["mask_nms_iou"]) == (7, 150, 0.6)
    s = resolve({**base, "recognizer.score_threshold": 0.15})  # the score filter given: the back-end follows it
    assert (s.recognizer_params["box_threshold"], s.recognizer.score_threshold) == (0.15, 0.15)
    with caplog.at_level(logging.WARNING, logger="aerotrack_ros.params"):
        s = resolve({**base, "recognizer.score_threshold": 0.5, "recognizer.box_threshold": 0.3})
    assert (s.recognizer_params["box_threshold"], s.recognizer.score_threshold) == (0.3, 0.5)
    assert "cuts above recognizer.box_threshold=0.3" in caplog.text


def test_preset_through_a_full_params_file() -> None:
    """config/aerotrack.yaml lists every parameter at its default; the preset must still apply."""
    params = load_params_file(CONFIG)
    s = resolve({**params, "recognizer.preset": "bus"})
    assert (s.recognizer.budget, s.recognizer.max_detections, s.recognizer.score_threshold) == (10, 20, 0.40)
    gdino = {k: v for k, v in params.items() if not k.startswith("recognizer.") or k in (
        "recognizer.score_threshold", "recognizer.budget", "recognizer.max_detections", "recognizer.nms_iou",
        "recognizer.model", "recognizer.max_latency_frames", "recognizer.threaded")}
    s = resolve({**gdino, "recognizer.backend": "grounding_dino", "recognizer.preset": "bus"})
    assert (s.recognizer_params["box_threshold"], s.recognizer.score_threshold, s.recognizer.budget) == (0.4, 0.4, 10)


def test_effective_values_are_logged_once(caplog) -> None:
    p = {"recognizer.backend": "grounding_dino", "segmenter.backend": "sam3_video", "recognizer.preset": "car",
         "recognizer.budget": 12}
    with caplog.at_level(logging.INFO, logger="aerotrack_ros.params"):
        s = resolve(p)
        resolve(p)  # unchanged: not logged again
    lines = [r.getMessage() for r in caplog.records if r.name == "aerotrack_ros.params"]
    assert lines == [s.summary()]
    line = lines[0]
    assert line.startswith("recognizer grounding_dino + segmenter sam3_video, preset car:")
    for part in ("recognizer.score_threshold=0.25 (recognizer.box_threshold)", "recognizer.budget=12 (set)",
                 "recognizer.box_threshold=0.25 (preset car)", "recognizer.infer_scale=1.1 (preset car)",
                 "segmenter.new_det_threshold=0.8 (preset car)", "segmenter.max_objects=12 (recognizer.budget)"):
        assert part in line


def test_every_preset_row_is_the_papers() -> None:
    rows = {n: (p.budget, p.max_detections, p.gdino_box_threshold, p.yolo_world_threshold, p.mask_nms_iou,
                p.sam3_det_threshold) for n, p in CATEGORY_PRESETS.items()}
    assert rows == {
        "person": (100, 150, 0.20, 0.002, 0.40, 0.65), "car": (60, 80, 0.25, 0.003, 0.20, 0.80),
        "truck": (20, 50, 0.25, 0.011, 0.05, 0.75), "bus": (10, 20, 0.40, 0.09, 0.05, 0.50),
        "bicycle": (30, 50, 0.15, 0.007, 0.10, 0.65), "motorcycle": (30, 50, 0.30, 0.012, 0.50, 0.75),
        "tricycle": (20, 40, 0.15, 0.007, 0.05, 0.50), "boat": (8, 20, 0.35, 0.11, 0.10, 0.60),
        "vehicle": (80, 120, 0.10, 0.002, 0.05, 0.80),
    }
    assert all(dataclasses.astuple(p)[6:] == (0.25, 0.25, 1.1, 3.0) for p in CATEGORY_PRESETS.values())
    assert {p.yolo_world_image_size for p in CATEGORY_PRESETS.values()} == {1920}


def test_docs_list_every_model_backend_field() -> None:
    text = (Path(__file__).resolve().parents[1] / "docs" / "backends.md").read_text()
    for (kind, name), cfg in EXPECTED.items():
        if name == "flow":
            continue
        assert f"`{name}`" in text, name
        missing = [f.name for f in dataclasses.fields(cfg) if f"`{f.name}`" not in text]
        assert not missing, (name, missing)
