"""SAM3 video Segmenter (paper's SAM3 rows): the full Sam3VideoModel, detector + tracker, text prompts.

Streaming, one ``forward(frame=...)`` per frame: on every frame SAM3's own detector runs with the text
prompts (the query phrases, ``set_phrases``; else the prompts' labels), new detections above
``new_det_threshold`` become new objects (at most ``max_objects`` live, the paper's N), and its tracker
propagates every object. ``start`` (the keyframe):

- ``reset_per_segment=True`` (AeroTrack-SAM3): a fresh session per segment; with ``box_prompts`` the
  Recognizer's boxes are added as tracker objects with box prompts (as the released YOLO-World + SAM3
  variant does), object id ``j + 1`` ↔ ``prompts[j]``. Objects SAM3 finds itself get ids above
  ``len(prompts)`` and are described in ``extra_prompts`` (label = the text prompt that found them,
  score = SAM3's detection score, box where first seen).
- ``reset_per_segment=False`` (the paper's Native SAM3): one session for the whole stream, text prompts
  only (``box_prompts`` must be false); memory grows with the video, as the paper's memory figure shows.
  Every object is an "extra" one: local ids above ``len(prompts)``, renumbered per segment.

Inside a segment the session is pruned after every frame (``prune_history``) like the SAM2 back-ends.
Returned masks are full-frame bool arrays. Without the hub kernel ``kernels-community/cv-utils``
(offline machines) transformers skips SAM3's detection NMS and mask hole filling; this module then
installs a small stand-in (``_CvUtilsFallback``) so that SAM3 behaves as designed.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from aerotrack_ros.backends.hf_common import (
    SessionViews,
    check_image,
    load_config,
    load_pretrained,
    resolve_device,
    resolve_dtype,
    writable,
)
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import Detection, check_box

logger = logging.getLogger(__name__)


@dataclass
class Sam3VideoSegmenterConfig:
    """``segmenter.*`` parameters of the SAM3 video back-end (``segmenter.backend: sam3_video``)."""

    model: str = "facebook/sam3"  # local save_pretrained/snapshot directory or hub id ("sam3_video" checkpoint)
    device: str = "cpu"  # 'cpu', 'cuda' or 'cuda:N'
    half: bool = False  # fp16 weights and session state, CUDA only
    box_prompts: bool = True  # add the Recognizer's boxes as objects (AeroTrack-SAM3); false: text prompts only
    new_det_threshold: float = spec(0.7, lo=0.0, hi=1.0)  # SAM3's threshold for a detection to become a new object (paper: per category)
    detection_threshold: float = spec(0.5, lo=0.0, hi=1.0)  # SAM3's detection score threshold (checkpoint default 0.5)
    max_objects: int = spec(10000, lo=1)  # cap on live objects, SAM3's own included (paper: the budget N)
    prune_history: bool = True  # keep only the tracker's memory window inside a segment
    reset_per_segment: bool = True  # False: one session for the whole stream = the paper's Native SAM3
    local_files_only: bool = False  # never contact the hub

    def __post_init__(self) -> None:
        check_fields(self, "segmenter.")
        if not self.reset_per_segment and self.box_prompts:
            raise ValueError("segmenter.reset_per_segment:=false is the paper's Native SAM3, prompted by text only: "
                             "set segmenter.box_prompts:=false too")


class _CvUtilsFallback:
    """Stand-in for the hub kernel ``kernels-community/cv-utils`` (unreachable offline).

    transformers' SAM3 video model uses it for the detector's mask-NMS (``generic_nms``) and for mask
    hole filling / sprinkle removal (``cc_2d``); without it both are silently skipped, so duplicate
    detections become duplicate objects. Written here because the kernel is only on the hub; the
    semantics follow transformers' calls: greedy NMS over a given IoU matrix, and 8-connected
    components with each pixel's component area.
    """

    @staticmethod
    def generic_nms(ious: Any, probs: Any, iou_threshold: float, use_iou_matrix: bool = True) -> Any:
        import torch

        order = torch.argsort(probs.float(), descending=True, stable=True).tolist()
        over = (ious > iou_threshold).cpu().numpy()
        suppressed = np.zeros(len(order), dtype=bool)
        keep = []
        for i in order:
            if suppressed[i]:
                continue
            keep.append(i)
            suppressed |= over[i]
        return torch.tensor(keep, dtype=torch.int64, device=probs.device)

    @staticmethod
    def cc_2d(mask: Any, get_counts: bool = True) -> tuple[Any, Any]:
        import cv2
        import torch

        arr = mask.to(torch.uint8).cpu().numpy()  # (N, 1, H, W)
        labels = np.zeros(arr.shape, dtype=np.int32)
        counts = np.zeros(arr.shape, dtype=np.int32)
        for n in range(arr.shape[0]):
            _, lab, stats, _ = cv2.connectedComponentsWithStats(arr[n, 0], connectivity=8)
            areas = stats[:, cv2.CC_STAT_AREA].astype(np.int32)
            areas[0] = 0  # cv2's label 0 is the zero pixels, which are not a component of the mask
            labels[n, 0] = lab
            counts[n, 0] = areas[lab]
        return (torch.from_numpy(labels).to(mask.device), torch.from_numpy(counts).to(mask.device))


def _install_cv_utils_fallback() -> None:
    from transformers.models.sam3_video import modeling_sam3_video as m

    m._load_cv_utils_kernel_once()
    if not m.cv_utils_kernel:
        m.cv_utils_kernel = _CvUtilsFallback()
        logger.info("SAM3 video: hub kernel cv-utils unavailable; using aerotrack's NMS / connected-components "
                    "stand-in")


class Sam3VideoSegmenter(SessionViews):
    """The full SAM3 video model (Sam3VideoModel + Sam3VideoProcessor), streaming."""

    Config: ClassVar[type[Sam3VideoSegmenterConfig]] = Sam3VideoSegmenterConfig
    model_types: ClassVar[tuple[str, ...]] = ("sam3_video",)
    # recognizer.preset columns: SAM3's new-detection threshold and the budget N as its object cap.
    preset_fields: ClassVar[dict[str, str]] = {"new_det_threshold": "sam3_det_threshold", "max_objects": "budget"}

    def __init__(self, config: Sam3VideoSegmenterConfig | None = None) -> None:
        import torch
        from transformers import Sam3VideoModel, Sam3VideoProcessor

        self.config = config if config is not None else self.Config()
        if not isinstance(self.config, Sam3VideoSegmenterConfig):
            raise ValueError(f"{type(self).__name__} needs a {self.Config.__name__}, got {type(config).__name__}")
        self._torch = torch
        self.device = resolve_device(self.config.device, "segmenter.device")
        self.dtype = resolve_dtype(self.device, self.config.half)
        name, lfo = self.config.model, self.config.local_files_only
        load_config(name, self.model_types, self.Config().model, "segmenter.model", lfo)
        self.processor = load_pretrained(Sam3VideoProcessor, name, "segmenter.model", local_files_only=lfo)
        self.model = load_pretrained(Sam3VideoModel, name, "segmenter.model", local_files_only=lfo)
        self.model.to(device=self.device, dtype=self.dtype).eval()
        m = self.model
        m.new_det_thresh = float(self.config.new_det_threshold)
        m.score_threshold_detection = float(self.config.detection_threshold)
        m.max_num_objects = int(self.config.max_objects)
        _install_cv_utils_fallback()
        tcfg = m.tracker_model.config
        self.memory_window = max(int(tcfg.num_maskmem), int(tcfg.max_object_pointers_in_encoder))
        self.image_size = int(self.processor.target_size)
        self.session: Any = None
        self._phrases: list[str] = []
        self._n_prompts = 0
        self._local_to_obj: dict[int, int] = {}
        self.extra_prompts: dict[int, Detection] = {}  # local id > len(prompts) -> SAM3's own object
        self.last_prompt_ids: dict[int, int] = {}  # prompts[j] -> session object id, from the last start()
        self._new_session()

    # -- session management -------------------------------------------------------------------
    def _new_session(self) -> None:
        self.session = self.processor.init_video_session(inference_device=self.device, dtype=self.dtype)
        self._local_to_obj, self.extra_prompts, self.last_prompt_ids = {}, {}, {}

    def set_phrases(self, phrases: Sequence[str]) -> None:
        """The query phrases SAM3's detector is prompted with (from the next keyframe on)."""
        self._phrases = [str(p) for p in phrases if str(p).strip()]

    def reset(self) -> None:
        """Free all segment state. Ignored in native mode (``reset_per_segment=False``)."""
        if self.config.reset_per_segment:
            self.clear()

    def clear(self) -> None:
        """Free everything, in every mode."""
        self._new_session()
        if self.device.type == "cuda":
            self._torch.cuda.empty_cache()

    @property
    def num_objects(self) -> int:
        return len(self.session.obj_ids)

    def _prune(self, frame_idx: int) -> None:
        if not self.config.prune_history:
            return
        s = self.session
        for k, v in s.processed_frames.items():
            if k < frame_idx and v is not None:
                s.processed_frames[k] = None  # keep the key: the next frame index is len(processed_frames)
        horizon = frame_idx - self.memory_window
        for obj_idx, out in s.output_dict_per_obj.items():
            for k in [k for k in out["non_cond_frame_outputs"] if k < horizon]:
                del out["non_cond_frame_outputs"][k]
            tracked = s.frames_tracked_per_obj[obj_idx]
            for k in [k for k in tracked if k < horizon]:
                del tracked[k]
        for per_frame in (s.obj_id_to_tracker_score_frame_wise, s.suppressed_obj_ids):
            for k in [k for k in per_frame if k < horizon]:
                del per_frame[k]

    # -- inference ----------------------------------------------------------------------------
    def _add_box_objects(self, frame_idx: int, prompts: Sequence[Detection], size: tuple[int, int]) -> None:
        """Register ``prompts[j]`` as tracker object ``j + 1`` with a box prompt on ``frame_idx``."""
        torch = self._torch
        s, m = self.session, self.model
        h, w = size
        sx, sy = self.image_size / w, self.image_size / h
        ids = []
        for j, p in enumerate(prompts):
            oid = j + 1
            x1, y1, x2, y2 = p.box
            obj_idx = s.obj_id_to_idx(oid)
            coords = torch.tensor([[[[x1 * sx, y1 * sy], [x2 * sx, y2 * sy]]]], dtype=torch.float32)
            labels = torch.tensor([[[2, 3]]], dtype=torch.int32)  # SAM's box corners
            s.point_inputs_per_obj[obj_idx][frame_idx] = {"point_coords": coords.to(self.device),
                                                          "point_labels": labels.to(self.device)}
            s.obj_id_to_prompt_id[oid] = s.add_prompt(p.label)
            s.obj_id_to_score[oid] = float(p.score)
            s.obj_id_to_tracker_score_frame_wise[frame_idx][oid] = float(p.score)
            s.obj_first_frame_idx[oid] = frame_idx
            s.trk_keep_alive[oid] = int(m.init_trk_keep_alive)
            ids.append(oid)
            self.last_prompt_ids[j] = oid
        s.obj_with_new_inputs = list(ids)
        s.max_obj_id = max(int(s.max_obj_id), len(prompts))

    def _text_prompts(self, prompts: Sequence[Detection]) -> list[str]:
        phrases = list(self._phrases)
        for p in prompts:
            if p.label not in phrases:
                phrases.append(p.label)
        return phrases

    def _forward(self, image: np.ndarray, frame_idx: int | None = None,
                 pixel: Any = None) -> dict[int, np.ndarray]:
        inputs = self.processor(images=writable(image), return_tensors="pt") if pixel is None else pixel
        out = self.model(inference_session=self.session, frame=inputs.pixel_values[0], frame_idx=frame_idx)
        post = self.processor.postprocess_outputs(self.session, out, original_sizes=inputs.original_sizes)
        self._prune(int(out.frame_idx))
        masks = post["masks"].cpu().numpy().astype(bool)
        by_obj = {int(o): masks[k] for k, o in enumerate(post["object_ids"].tolist())}
        scores = {int(o): float(v) for o, v in zip(post["object_ids"].tolist(), post["scores"].tolist())}
        known = set(self._local_to_obj.values())
        local = max([self._n_prompts, *self._local_to_obj])
        for oid in sorted(set(by_obj) - known):  # SAM3's own new objects: the next local ids
            local += 1
            self._local_to_obj[local] = oid
            label = self.session.prompts[self.session.obj_id_to_prompt_id[oid]]
            self.extra_prompts[local] = Detection(_box_of(by_obj[oid]), label, scores[oid])
        return {lo: by_obj[oid] for lo, oid in self._local_to_obj.items() if oid in by_obj}

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, np.ndarray]:
        check_image(image)
        h, w = image.shape[:2]
        for j, p in enumerate(prompts):
            check_box(p.box, (h, w), name=f"prompts[{j}].box")
        if self.config.reset_per_segment:
            self.clear()
        self._local_to_obj, self.extra_prompts, self.last_prompt_ids = {}, {}, {}
        self._n_prompts = len(prompts)
        phrases = self._text_prompts(prompts)
        if not phrases:  # nothing to look for: no query phrases set and no prompts
            return {}
        with self._torch.inference_mode():
            self.processor.add_text_prompt(self.session, phrases)
            inputs = self.processor(images=writable(image), return_tensors="pt")
            frame_idx = self.frame_index
            if self.config.box_prompts and prompts:
                self._add_box_objects(frame_idx, prompts, (h, w))
                self._local_to_obj = {j + 1: j + 1 for j in range(len(prompts))}
            elif not self.config.reset_per_segment:  # native: live objects get this segment's local ids
                self._local_to_obj = {}
            return self._forward(image, frame_idx, inputs)

    def track(self, image: np.ndarray) -> dict[int, np.ndarray]:
        check_image(image)
        if not self.session.prompts:
            return {}
        with self._torch.inference_mode():
            return self._forward(image)


def _box_of(mask: np.ndarray) -> tuple[float, float, float, float]:
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return (0.0, 0.0, 1.0, 1.0)
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)
