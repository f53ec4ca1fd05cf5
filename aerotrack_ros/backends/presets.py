"""The paper's per-category settings (``recognizer.preset``), one column per back-end.

Each row is the paper's released per-category configuration: target budget N, detections kept before
the budget, box NMS IoU, and each back-end's own thresholds (Grounding DINO box / text threshold and
inference scale, YOLO-World score threshold and inference scale, SAM3's detection threshold) plus the
segmenter's keyframe mask-NMS IoU. A back-end class names the columns it takes in ``preset_fields``
(its config field → a ``CategoryPreset`` attribute); ``aerotrack_ros.params.resolve`` applies them.
"""

from __future__ import annotations

from dataclasses import dataclass

GDINO_BASE_SIZE = (800, 1333)  # Grounding DINO's shortest / longest edge at infer scale 1.0
YOLO_WORLD_BASE_SIZE = 640  # YOLO-World's input side at infer scale 1.0 (stride 32)


@dataclass(frozen=True)
class CategoryPreset:
    """One row of the paper's per-category table."""

    budget: int  # N: prompts handed to the Segmenter (SAM3 video: its object cap)
    max_detections: int  # candidates kept by score before the budget
    gdino_box_threshold: float
    yolo_world_threshold: float
    mask_nms_iou: float  # keyframe mask-NMS IoU of the SAM2-family segmenters
    sam3_det_threshold: float  # SAM3's (new-)detection threshold
    nms_iou: float = 0.25  # detector box NMS IoU
    gdino_text_threshold: float = 0.25
    gdino_infer_scale: float = 1.1  # × 800 / 1333
    yolo_world_infer_scale: float = 3.0  # × 640

    @property
    def yolo_world_image_size(self) -> int:
        """YOLO-World input side for ``yolo_world_infer_scale`` (a multiple of the stride 32)."""
        return max(32, round(YOLO_WORLD_BASE_SIZE * self.yolo_world_infer_scale / 32) * 32)


# name: N, max dets, GDINO box thr, YOLO-World thr, mask-NMS IoU, SAM3 det thr
CATEGORY_PRESETS: dict[str, CategoryPreset] = {
    name: CategoryPreset(n, md, gd, yw, mn, s3)
    for name, n, md, gd, yw, mn, s3 in [
        ("person", 100, 150, 0.20, 0.002, 0.40, 0.65),
        ("car", 60, 80, 0.25, 0.003, 0.20, 0.80),
        ("truck", 20, 50, 0.25, 0.011, 0.05, 0.75),
        ("bus", 10, 20, 0.40, 0.09, 0.05, 0.50),
        ("bicycle", 30, 50, 0.15, 0.007, 0.10, 0.65),
        ("motorcycle", 30, 50, 0.30, 0.012, 0.50, 0.75),
        ("tricycle", 20, 40, 0.15, 0.007, 0.05, 0.50),
        ("boat", 8, 20, 0.35, 0.11, 0.10, 0.60),
        ("vehicle", 80, 120, 0.10, 0.002, 0.05, 0.80),
    ]
}

# Engine-level columns every preset sets (``recognizer.<name>`` → attribute).
ENGINE_FIELDS: dict[str, str] = {"budget": "budget", "max_detections": "max_detections", "nms_iou": "nms_iou"}
# The engine's score filter for back-ends without a threshold of their own (``detections``: an external
# detector): the Grounding DINO column, the paper's main Recognizer.
DEFAULT_SCORE_COLUMN = "gdino_box_threshold"
