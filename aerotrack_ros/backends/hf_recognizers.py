"""Open-vocabulary Recognizers (paper Fig. 1a) on transformers: Grounding DINO, OWLv2, SAM3 concepts.

Each backend returns raw candidates whose label is the matched query phrase exactly as given; the
engine's ``core.recognizer.postprocess`` applies the confidence filter, box NMS, max detections and the
target budget N afterwards. torch/transformers are imported only when a backend is constructed.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from aerotrack_ros.backends.hf_common import (
    check_image,
    check_phrases,
    load_config,
    load_pretrained,
    resolve_device,
    resolve_dtype,
    writable,
)
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import Detection

logger = logging.getLogger(__name__)


@dataclass
class HFRecognizerConfig:
    """``recognizer.*`` parameters common to the transformers detectors."""

    model: str = ""  # local save_pretrained/snapshot directory or hub id
    device: str = "cpu"  # 'cpu', 'cuda' or 'cuda:N'
    half: bool = False  # fp16 weights and inputs, CUDA only
    box_threshold: float = spec(0.25, lo=0.0, hi=1.0)
    local_files_only: bool = False  # never contact the hub (set on offline machines to fail fast)

    def __post_init__(self) -> None:
        check_fields(self, "recognizer.")  # every field with a rule, the subclasses' too


@dataclass
class GroundingDinoConfig(HFRecognizerConfig):
    model: str = "IDEA-Research/grounding-dino-tiny"
    box_threshold: float = spec(0.25, lo=0.0, hi=1.0)  # paper: per category, e.g. car 0.25, person 0.20
    text_threshold: float = spec(0.25, lo=0.0, hi=1.0)  # paper: 0.25 everywhere
    infer_scale: float = spec(1.0, lo=0.1, hi=4.0)  # input size × this (checkpoint: 800 / 1333 px edges); paper presets: 1.1


@dataclass
class Owlv2Config(HFRecognizerConfig):
    model: str = "google/owlv2-base-patch16-ensemble"
    box_threshold: float = spec(0.1, lo=0.0, hi=1.0)


@dataclass
class Sam3RecognizerConfig(HFRecognizerConfig):
    model: str = "facebook/sam3"
    box_threshold: float = spec(0.5, lo=0.0, hi=1.0)  # paper's "SAM3 det thr" column, e.g. car 0.80


class _HFRecognizer:
    """Loading, device and dtype handling shared by the transformers recognizers."""

    Config: ClassVar[type[HFRecognizerConfig]] = HFRecognizerConfig
    model_types: ClassVar[tuple[str, ...]] = ()
    threshold_field: ClassVar[str] = "box_threshold"  # the engine's score filter follows it
    preset_fields: ClassVar[dict[str, str]] = {}  # config field → backends.presets.CategoryPreset column

    def __init__(self, config: HFRecognizerConfig | None = None) -> None:
        import torch

        self.config = config if config is not None else self.Config()
        if not isinstance(self.config, HFRecognizerConfig):
            raise ValueError(f"{type(self).__name__} needs a {self.Config.__name__}, got {type(config).__name__}")
        self.device = resolve_device(self.config.device, "recognizer.device")
        self.dtype = resolve_dtype(self.device, self.config.half)
        name = self.config.model
        default = self.Config().model
        load_config(name, self.model_types, default, "recognizer.model", self.config.local_files_only)
        self.processor = self._load_processor(name)
        self.model = load_pretrained(self._model_class(), name, "recognizer.model",
                                     local_files_only=self.config.local_files_only)
        self.model.to(device=self.device, dtype=self.dtype).eval()
        self._torch = torch
        logger.info("%s loaded %s on %s (%s)", type(self).__name__, name, self.device, self.dtype)

    def _model_class(self) -> Any:
        raise NotImplementedError

    def _load_processor(self, name: str) -> Any:
        from transformers import AutoProcessor

        try:
            return AutoProcessor.from_pretrained(name, local_files_only=self.config.local_files_only)
        except (OSError, ValueError, TypeError) as exc:
            raise RuntimeError(f"recognizer.model={name!r}: processor/tokenizer files missing or unreadable "
                               f"({type(exc).__name__}: {str(exc)[:200]})") from exc

    def _to_device(self, inputs: Any) -> Any:
        out = {}
        for key, value in inputs.items():
            if hasattr(value, "to"):
                value = value.to(self.device)
                if value.is_floating_point():
                    value = value.to(self.dtype)
            out[key] = value
        return out

    def detect(self, image: np.ndarray, phrases: Sequence[str], stamp: int) -> list[Detection]:
        check_image(image)
        phrases = check_phrases(phrases)
        with self._torch.inference_mode():
            return self._detect(writable(image), phrases)

    def _detect(self, image: np.ndarray, phrases: list[str]) -> list[Detection]:
        raise NotImplementedError


def _words(text: str) -> list[str]:
    return re.findall(r"[\w'-]+", text.lower())


def match_phrase(text_label: str, phrases: Sequence[str]) -> str | None:
    """Map a detector's decoded text label back to a query phrase, exactly as the phrase was given.

    Exact match (case/whitespace-insensitive) first, else the phrase sharing the largest fraction of
    its words with the label (ties: earlier phrase); ``None`` when no word is shared.
    """
    label_words = _words(text_label)
    norm = " ".join(label_words)
    for p in phrases:
        if " ".join(_words(p)) == norm:
            return p
    best, best_score = None, 0.0
    label_set = set(label_words)
    for p in phrases:
        pw = _words(p)
        if not pw:
            continue
        score = sum(w in label_set for w in pw) / len(pw)
        if score > best_score:
            best, best_score = p, score
    return best


def _detections(boxes: Any, scores: Any, labels: Sequence[str | None]) -> list[Detection]:
    out = []
    for box, score, label in zip(boxes.float().cpu().numpy(), scores.float().cpu().numpy(), labels):
        if label is None or not np.all(np.isfinite(box)):
            continue
        out.append(Detection(tuple(float(v) for v in box), label, float(score)))
    return out


class GroundingDinoRecognizer(_HFRecognizer):
    """Grounding DINO: one forward per keyframe with the text ``"car . red truck ."``."""

    Config = GroundingDinoConfig
    model_types = ("grounding-dino", "mm-grounding-dino")
    preset_fields: ClassVar[dict[str, str]] = {
        "box_threshold": "gdino_box_threshold", "text_threshold": "gdino_text_threshold",
        "infer_scale": "gdino_infer_scale",
    }

    def __init__(self, config: GroundingDinoConfig | None = None) -> None:
        super().__init__(config)
        scale = float(self.config.infer_scale)  # type: ignore[attr-defined]
        image_processor = self.processor.image_processor
        size = dict(image_processor.size)
        if scale != 1.0 and {"shortest_edge", "longest_edge"} <= set(size):
            # As the released code: both edges scaled and rounded to a multiple of 4.
            image_processor.size = {k: max(4, round(size[k] * scale / 4) * 4) for k in ("shortest_edge", "longest_edge")}
            logger.info("Grounding DINO input size %s (infer_scale %s)", dict(image_processor.size), scale)
        elif scale != 1.0:
            raise ValueError(f"recognizer.infer_scale={scale}: the processor of {self.config.model!r} has no "
                             f"shortest/longest edge size to scale ({size})")

    def _model_class(self) -> Any:
        from transformers import AutoModelForZeroShotObjectDetection

        return AutoModelForZeroShotObjectDetection

    def _detect(self, image: np.ndarray, phrases: list[str]) -> list[Detection]:
        # "." separates phrases in Grounding DINO's prompt, so it cannot appear inside one.
        text = " ".join(" ".join(p.replace(".", " ").split()).lower() + " ." for p in phrases)
        inputs = self._to_device(self.processor(images=image, text=text, return_tensors="pt"))
        outputs = self.model(**inputs)
        result = self.processor.post_process_grounded_object_detection(
            outputs, inputs["input_ids"], threshold=self.config.box_threshold,
            text_threshold=self.config.text_threshold, target_sizes=[image.shape[:2]],
        )[0]
        labels = [match_phrase(t, phrases) for t in result["text_labels"]]
        dropped = sum(label is None for label in labels)
        if dropped:
            logger.debug("dropped %d box(es) whose text label matched no phrase", dropped)
        return _detections(result["boxes"], result["scores"], labels)


class Owlv2Recognizer(_HFRecognizer):
    """OWLv2: the phrases are the text queries; the predicted query index gives the phrase."""

    Config = Owlv2Config
    model_types = ("owlv2",)

    def _model_class(self) -> Any:
        from transformers import Owlv2ForObjectDetection

        return Owlv2ForObjectDetection

    def _detect(self, image: np.ndarray, phrases: list[str]) -> list[Detection]:
        queries = [" ".join(p.split()) for p in phrases]
        inputs = self.processor(images=image, text=[queries], return_tensors="pt", padding="max_length",
                                truncation=True)
        outputs = self.model(**self._to_device(inputs))
        # OWLv2 pads the image to a square (bottom/right) before resizing: boxes are relative to it.
        side = max(image.shape[:2])
        result = self.processor.post_process_grounded_object_detection(
            outputs, threshold=self.config.box_threshold, target_sizes=[(side, side)]
        )[0]
        labels = [phrases[int(i)] for i in result["labels"].cpu().tolist()]
        return _detections(result["boxes"], result["scores"], labels)


class Sam3Recognizer(_HFRecognizer):
    """SAM3 promptable-concept detector: one concept prompt per phrase on shared vision features."""

    Config = Sam3RecognizerConfig
    model_types = ("sam3", "sam3_video")  # facebook/sam3 is a "sam3_video" checkpoint holding the detector
    preset_fields: ClassVar[dict[str, str]] = {"box_threshold": "sam3_det_threshold"}

    def _model_class(self) -> Any:
        from transformers import Sam3Model

        return Sam3Model

    def _load_processor(self, name: str) -> Any:
        from transformers import Sam3Processor

        # Sam3Processor explicitly: a "sam3_video" checkpoint's own processor is the video one.
        try:
            return Sam3Processor.from_pretrained(name, local_files_only=self.config.local_files_only)
        except (OSError, ValueError, TypeError) as exc:
            raise RuntimeError(f"recognizer.model={name!r}: processor/tokenizer files missing or unreadable "
                               f"({type(exc).__name__}: {str(exc)[:200]})") from exc

    def _detect(self, image: np.ndarray, phrases: list[str]) -> list[Detection]:
        image_inputs = self._to_device(self.processor(images=image, return_tensors="pt"))
        vision_embeds = self.model.get_vision_features(pixel_values=image_inputs["pixel_values"])
        out: list[Detection] = []
        for phrase in phrases:
            text = self.processor(text=" ".join(phrase.split()), return_tensors="pt")
            text = {k: v.to(self.device) for k, v in text.items() if k in ("input_ids", "attention_mask")}
            outputs = self.model(vision_embeds=vision_embeds, **text)
            result = self.processor.post_process_object_detection(
                outputs, threshold=self.config.box_threshold, target_sizes=[image.shape[:2]]
            )[0]
            out += _detections(result["boxes"], result["scores"], [phrase] * len(result["scores"]))
        return out
