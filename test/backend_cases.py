"""Shared set-up of the test_backends_* files (no tests here): tiny models on disk, a bag, the runs.

Every model back-end is run by name with tiny random models saved to disk and loaded by path, as a
user's ``recognizer.model`` / ``segmenter.model``. Random weights detect random things, so the runs
lower the back-ends' own thresholds (never the model output) until they produce boxes and masks.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from test_embedded_pair import make_clip

from aerotrack_ros.bag import BagWriter, make_image_msg, make_string_msg

N_FRAMES = 7
DELTA = 3
STAMP0, DT = 1_000_000_000, 33_333_333
QUERY = "car, red truck"

# Common parameters: every keyframe's prompts reach the segmenter (threshold 0 through the one effective
# threshold), at most 3 prompts, and random masks (often large) still count as valid boxes.
COMMON = {"query": QUERY, "keyframe_interval": DELTA, "recognizer.score_threshold": 0.0,
          "recognizer.budget": 3, "recognizer.local_files_only": True, "segmenter.local_files_only": True,
          "lia.max_mask_area_ratio": 1.0}

# (recognizer, segmenter, extra parameters): together they run every registered model back-end.
PAIRS = {
    "grounding_dino+sam2": ("grounding_dino", "sam2", {"recognizer.text_threshold": 0.0}),
    "owlv2+sam3": ("owlv2", "sam3", {}),
    "sam3+sam3_video": ("sam3", "sam3_video", {"recognizer.max_detections": 3, "segmenter.new_det_threshold": 0.2,
                                              "segmenter.detection_threshold": 0.2, "segmenter.max_objects": 8}),
}
MODEL_OF = {"grounding_dino": "gdino", "owlv2": "owl", "sam3": "sam3v", "sam2": "sam2", "sam3_video": "sam3v"}


def build_models(tiny_checkpoint: Callable[[str], Path]) -> dict[str, Path]:
    """The tiny checkpoints (conftest's ``tiny_checkpoint``: built once per session): one SAM3 video
    checkpoint serves the three SAM3 back-ends, like facebook/sam3."""
    return {name: tiny_checkpoint(name) for name in ("gdino", "owl", "sam2", "sam3v")}


def params_for(pair: str, models: dict[str, Path]) -> dict:
    rec, seg, extra = PAIRS[pair]
    return {**COMMON, "recognizer.backend": rec, "segmenter.backend": seg,
            "recognizer.model": str(models[MODEL_OF[rec]]), "segmenter.model": str(models[MODEL_OF[seg]]), **extra}


def frames(n: int = N_FRAMES) -> list[np.ndarray]:
    return make_clip()[0][:n]


def write_bag(path: Path, n: int = N_FRAMES) -> Path:
    with BagWriter(path, fmt="mcap") as w:
        w.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        w.add_topic("/aerotrack/query", "std_msgs/msg/String")
        w.write("/aerotrack/query", STAMP0 - 1000, make_string_msg(w.typestore, QUERY))
        for i, img in enumerate(frames(n)):
            stamp = STAMP0 + i * DT
            w.write("/camera/image_raw", stamp, make_image_msg(w.typestore, img, stamp, "cam"))
    return path


def cli_args(params: dict) -> list[str]:
    """``-p name:=value`` arguments as a user types them (bools as true/false)."""
    out = []
    for k, v in params.items():
        text = ("true" if v else "false") if isinstance(v, bool) else str(v)
        out += ["-p", f"{k}:={text}"]
    return out
