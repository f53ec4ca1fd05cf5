"""Transformers recognizers on tiny random models saved to disk and loaded by path (as recognizer.model)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

sys.path.insert(0, str(Path(__file__).parent))

from aerotrack_ros.backends.hf_recognizers import (
    GroundingDinoConfig,
    GroundingDinoRecognizer,
    Owlv2Config,
    Owlv2Recognizer,
    Sam3Recognizer,
    Sam3RecognizerConfig,
    match_phrase,
)
from aerotrack_ros.core.recognizer import RecognizerConfig, postprocess

PHRASES = ["car", "Red  Truck"]  # odd spacing/case on purpose: labels must come back exactly as given


@pytest.fixture(scope="module")
def models(tiny_checkpoint) -> dict[str, Path]:
    return {name: tiny_checkpoint(name) for name in ("gdino", "owl", "sam3", "sam2")}


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    return (np.random.default_rng(0).random((96, 160, 3)) * 255).astype(np.uint8)


CASES = [("gdino", GroundingDinoRecognizer, {"text_threshold": 0.0}), ("owl", Owlv2Recognizer, {}),
         ("sam3", Sam3Recognizer, {})]


@pytest.mark.parametrize("key,cls,extra", CASES)
def test_detect_maps_to_phrases_and_applies_threshold(models, image, key, cls, extra) -> None:
    low = cls(cls.Config(model=str(models[key]), box_threshold=0.0, local_files_only=True, **extra))
    dets = low.detect(image, PHRASES, 0)
    assert dets, "a random model at threshold 0 must still return candidates"
    assert {d.label for d in dets} <= set(PHRASES)
    assert all(np.isfinite(d.box).all() and 0.0 <= d.score <= 1.0 for d in dets)
    scores = sorted(d.score for d in dets)
    cut = scores[len(scores) // 2]  # a threshold inside the observed score range
    high = cls(cls.Config(model=str(models[key]), box_threshold=cut, local_files_only=True, **extra))
    kept = high.detect(image, PHRASES, 0)
    assert 0 < len(kept) < len(dets)
    assert all(d.score > cut - 1e-6 for d in kept)
    # The engine's post-processing applies NMS and the budget on these raw candidates.
    prompts, _ = postprocess(dets, RecognizerConfig(score_threshold=0.0, nms_iou=0.5, max_detections=50, budget=3),
                             image.shape[:2])
    assert len(prompts) <= 3 and [p.score for p in prompts] == sorted((p.score for p in prompts), reverse=True)


def test_owlv2_label_index_maps_to_each_query(models, image) -> None:
    rec = Owlv2Recognizer(Owlv2Config(model=str(models["owl"]), box_threshold=0.0, local_files_only=True))
    one = rec.detect(image, ["boat"], 0)
    assert one and {d.label for d in one} == {"boat"}
    both = rec.detect(image, ["boat", "bus"], 0)
    # OWLv2 keeps, per box, the best query: each box labelled once, box count unchanged by adding a query.
    assert len(both) == len(one) and {d.label for d in both} <= {"boat", "bus"}


def test_sam3_one_concept_per_phrase(models, image) -> None:
    rec = Sam3Recognizer(Sam3RecognizerConfig(model=str(models["sam3"]), box_threshold=0.0, local_files_only=True))
    a, b = rec.detect(image, ["car"], 0), rec.detect(image, ["bus"], 0)
    both = rec.detect(image, ["car", "bus"], 0)
    assert len(both) == len(a) + len(b)
    assert [d.label for d in both] == ["car"] * len(a) + ["bus"] * len(b)


def test_match_phrase() -> None:
    phrases = ["car", "red truck", "person"]
    assert match_phrase("car", phrases) == "car"
    assert match_phrase("Red Truck", phrases) == "red truck"
    assert match_phrase("truck", phrases) == "red truck"  # partial containment
    assert match_phrase("red truck person", phrases) == "red truck"  # full match, earlier phrase wins ties
    assert match_phrase("[SEP]", phrases) is None


def test_bad_inputs(models, image, tmp_path) -> None:
    cfg = GroundingDinoConfig(model=str(models["gdino"]), local_files_only=True)
    rec = GroundingDinoRecognizer(cfg)
    with pytest.raises(ValueError, match="phrases is empty"):
        rec.detect(image, [], 0)
    with pytest.raises(ValueError, match="non-empty strings"):
        rec.detect(image, ["car", "  "], 0)
    with pytest.raises(ValueError, match="uint8"):
        rec.detect(image.astype(np.float32), ["car"], 0)
    with pytest.raises(ValueError, match="no such model directory.*huggingface-cli download"):
        GroundingDinoRecognizer(GroundingDinoConfig(model=str(tmp_path / "missing"), local_files_only=True))
    with pytest.raises(RuntimeError, match="hub.*huggingface-cli download IDEA-Research/grounding-dino-tiny"):
        GroundingDinoRecognizer(GroundingDinoConfig(model="IDEA-Research/grounding-dino-tiny", local_files_only=True))
    with pytest.raises(ValueError, match="'sam2_video' checkpoint, expected 'grounding-dino'"):
        GroundingDinoRecognizer(GroundingDinoConfig(model=str(models["sam2"]), local_files_only=True))
    with pytest.raises(ValueError, match="'cuda:7'"):
        GroundingDinoRecognizer(GroundingDinoConfig(model=str(models["gdino"]), device="cuda:7"))
    with pytest.raises(ValueError, match="tpu"):
        GroundingDinoRecognizer(GroundingDinoConfig(model=str(models["gdino"]), device="tpu"))
    with pytest.raises(ValueError, match="box_threshold"):
        GroundingDinoConfig(box_threshold=1.5)
    with pytest.raises(ValueError, match="text_threshold"):
        GroundingDinoConfig(text_threshold=float("nan"))
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            GroundingDinoRecognizer(GroundingDinoConfig(model=str(models["gdino"]), device="cuda"))


def test_only_safetensors_are_loaded(models, tmp_path) -> None:
    import shutil

    d = tmp_path / "pt_only"
    shutil.copytree(models["owl"], d)
    (d / "model.safetensors").unlink()
    torch.save({}, d / "pytorch_model.bin")
    with pytest.raises(RuntimeError, match="safetensors"):
        Owlv2Recognizer(Owlv2Config(model=str(d), local_files_only=True))


def test_yolo_world_missing_dependency_is_explained() -> None:
    pytest.importorskip("aerotrack_ros.backends.yolo_world")
    try:
        import ultralytics  # noqa: F401
    except ImportError:
        from aerotrack_ros.backends.yolo_world import YoloWorldRecognizer

        with pytest.raises(RuntimeError, match="pip install ultralytics"):
            YoloWorldRecognizer()
    else:
        pytest.skip("ultralytics installed")


def test_core_import_stays_light() -> None:
    code = ("import sys, aerotrack_ros.core, aerotrack_ros.backends.flow_segmenter, aerotrack_ros.core.engine; "
            "bad = [m for m in ('torch', 'transformers', 'torchvision') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", code], check=False, cwd=root, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
