"""YOLO-World Recognizer (optional, via ultralytics): ``set_classes(phrases)`` then one predict per keyframe.

ultralytics is imported only on construction. Its ``set_classes`` needs OpenAI's ``clip`` package,
which is not on PyPI; without either, construction fails with a one-line install hint.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from aerotrack_ros.backends.hf_common import check_image, check_phrases, resolve_device
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import Detection

logger = logging.getLogger(__name__)

INSTALL_HINT = ("YOLO-World needs `pip install ultralytics` plus OpenAI's `clip` package "
                "(installed from its source repository, not on PyPI), and a local .pt weights file")


@dataclass
class YoloWorldConfig:
    """``recognizer.*`` parameters of the YOLO-World backend."""

    model: str = "yolov8l-worldv2.pt"  # local weights file (ultralytics would otherwise download it); paper: -L
    device: str = "cpu"
    half: bool = False
    box_threshold: float = spec(0.003, lo=0.0, hi=1.0)  # paper's YOLO-World score threshold, car row
    image_size: int = spec(640, lo=32)  # input side (paper presets: 1920 = 640 × infer scale 3.0)

    def __post_init__(self) -> None:
        check_fields(self, "recognizer.")


class YoloWorldRecognizer:
    """Open-vocabulary YOLO-World; label index → query phrase."""

    Config: ClassVar[type[YoloWorldConfig]] = YoloWorldConfig
    threshold_field: ClassVar[str] = "box_threshold"  # the engine's score filter follows it
    preset_fields: ClassVar[dict[str, str]] = {"box_threshold": "yolo_world_threshold",
                                               "image_size": "yolo_world_image_size"}

    def __init__(self, config: YoloWorldConfig | None = None) -> None:
        self.config = config if config is not None else YoloWorldConfig()
        try:
            from ultralytics import YOLOWorld
        except ImportError as exc:
            raise RuntimeError(f"recognizer yolo_world is unavailable: ultralytics is not installed; {INSTALL_HINT}") \
                from exc
        if importlib.util.find_spec("clip") is None:  # set_classes would fail on the first keyframe otherwise
            raise RuntimeError(f"recognizer yolo_world is unavailable: the `clip` package is not installed; "
                               f"{INSTALL_HINT}")
        self.device = resolve_device(self.config.device, "recognizer.device")
        path = Path(self.config.model).expanduser()
        if not path.is_file():
            raise ValueError(f"recognizer.model={self.config.model!r}: no such weights file "
                             f"(download it on a connected machine and set recognizer.model to its path)")
        self.model: Any = YOLOWorld(str(path))
        self._classes: list[str] | None = None

    def detect(self, image: np.ndarray, phrases: Sequence[str], stamp: int) -> list[Detection]:
        check_image(image)
        phrases = check_phrases(phrases)
        if phrases != self._classes:
            try:
                self.model.set_classes([" ".join(p.split()) for p in phrases])
            except ImportError as exc:
                raise RuntimeError(f"YOLO-World set_classes failed: {INSTALL_HINT}") from exc
            self._classes = list(phrases)
        # ultralytics expects BGR numpy images.
        result = self.model.predict(image[:, :, ::-1], conf=self.config.box_threshold, imgsz=self.config.image_size,
                                    device=str(self.device), half=self.config.half and self.device.type == "cuda",
                                    verbose=False)[0]
        boxes = result.boxes
        out = []
        for box, score, cls in zip(boxes.xyxy.cpu().numpy(), boxes.conf.cpu().numpy(), boxes.cls.cpu().numpy()):
            out.append(Detection(tuple(float(v) for v in box), phrases[int(cls)], float(score)))
        return out
