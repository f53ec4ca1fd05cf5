"""Promptable video Segmenters (paper Fig. 1b) on transformers: SAM2.1 video and the SAM3 tracker.

Streaming, one ``forward(frame=...)`` per frame. ``start`` opens a fresh session per segment (the
paper's reset at every keyframe), turns the box prompts into masks with the image path (best of the
multimask outputs, scored by predicted IoU), applies greedy mask-NMS by that score, and registers the
survivors as objects ``j + 1`` (``prompts[j]``). Inside a segment the session is pruned after every
frame (``prune_history``): older frames' pixels are dropped (``processed_frames[k] = None``; keys are
kept because the next frame index is the dict's length) and per-object non-conditioning outputs older
than the model's memory window are deleted; the conditioning (prompted) frame's outputs stay. Memory is
then bounded by the object count, not by Δ.

``reset_per_segment=False`` is the paper's "native SAM3" baseline, for comparison only: one session
for the whole stream, ``reset()`` is ignored, and each keyframe's prompts that do not overlap an
existing object (mask IoU above ``mask_nms_iou``) are added as new objects with stream-unique ids —
so ``start`` returns every live object under its session id, not ``j + 1`` (see ``last_prompt_ids``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from aerotrack_ros.backends.hf_common import (
    check_image,
    load_config,
    load_pretrained,
    resolve_device,
    resolve_dtype,
)
from aerotrack_ros.core.types import Detection, check_box

logger = logging.getLogger(__name__)


@dataclass
class Sam2SegmenterConfig:
    """``segmenter.*`` parameters of the SAM2-family video segmenters."""

    model: str = "facebook/sam2.1-hiera-tiny"  # local save_pretrained/snapshot directory or hub id
    device: str = "cpu"  # 'cpu', 'cuda' or 'cuda:N'
    half: bool = False  # fp16 weights and session state, CUDA only
    mask_nms_iou: float = 0.2  # greedy keyframe mask-NMS IoU (paper: per category, car 0.20); 1.0 = off
    mask_threshold: float = 0.0  # mask logit threshold for binarisation
    prune_history: bool = True  # keep only the model's memory window inside a segment
    reset_per_segment: bool = True  # False: the paper's native-SAM3 baseline, comparison only
    local_files_only: bool = False  # never contact the hub

    def __post_init__(self) -> None:
        v = self.mask_nms_iou
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 1:
            raise ValueError(f"segmenter.mask_nms_iou must be a number in [0, 1], got {v!r}")
        if not isinstance(self.mask_threshold, (int, float)) or not math.isfinite(self.mask_threshold):
            raise ValueError(f"segmenter.mask_threshold must be a finite number, got {self.mask_threshold!r}")


@dataclass
class Sam3TrackerSegmenterConfig(Sam2SegmenterConfig):
    model: str = "facebook/sam3"


def mask_nms(masks: np.ndarray, scores: np.ndarray, iou_threshold: float,
             existing: np.ndarray | None = None) -> list[int]:
    """Greedy mask-NMS: indices of ``masks`` (n, H, W bool) kept, by descending score (stable).

    A mask is dropped when its IoU with an already kept mask, or with any of ``existing`` (m, H, W),
    exceeds ``iou_threshold``. Empty masks are kept only if nothing overlaps them (IoU 0). Hand-written
    (vectorised numpy) because torchvision's NMS is for boxes only.
    """
    n = len(masks)
    if n == 0:
        return []
    flat = masks.reshape(n, -1).astype(np.float32)
    area = flat.sum(1)
    inter = flat @ flat.T
    iou = inter / np.maximum(area[:, None] + area[None, :] - inter, 1.0)
    blocked = np.zeros(n, dtype=bool)
    if existing is not None and len(existing):
        ex = existing.reshape(len(existing), -1).astype(np.float32)
        inter_ex = flat @ ex.T
        iou_ex = inter_ex / np.maximum(area[:, None] + ex.sum(1)[None, :] - inter_ex, 1.0)
        blocked = (iou_ex > iou_threshold).any(1)
    keep: list[int] = []
    for i in np.argsort(-scores, kind="stable"):
        if blocked[i]:
            continue
        keep.append(int(i))
        blocked |= iou[i] > iou_threshold
    return keep


class Sam2Segmenter:
    """SAM2.1 video segmenter (Sam2VideoModel + Sam2VideoProcessor), streaming and pruned."""

    Config: ClassVar[type[Sam2SegmenterConfig]] = Sam2SegmenterConfig
    model_types: ClassVar[tuple[str, ...]] = ("sam2_video", "sam2")  # hub SAM2.1 checkpoints say "sam2"

    def __init__(self, config: Sam2SegmenterConfig | None = None) -> None:
        import torch

        self.config = config if config is not None else self.Config()
        if not isinstance(self.config, Sam2SegmenterConfig):
            raise ValueError(f"{type(self).__name__} needs a {self.Config.__name__}, got {type(config).__name__}")
        self._torch = torch
        self.device = resolve_device(self.config.device, "segmenter.device")
        self.dtype = resolve_dtype(self.device, self.config.half)
        name = self.config.model
        load_config(name, self.model_types, self.Config().model, "segmenter.model", self.config.local_files_only)
        model_cls, proc_cls = self._classes()
        self.processor = load_pretrained(proc_cls, name, "segmenter.model",
                                         local_files_only=self.config.local_files_only)
        self.model = load_pretrained(model_cls, name, "segmenter.model",
                                     local_files_only=self.config.local_files_only)
        self.model.to(device=self.device, dtype=self.dtype).eval()
        cfg = self.model.config
        # Frames of non-conditioning outputs the model can still read: mask memories and object pointers.
        self.memory_window = max(int(cfg.num_maskmem), int(cfg.max_object_pointers_in_encoder))
        self.session: Any = None
        self._next_id = 1
        self.last_prompt_ids: dict[int, int] = {}  # prompts[j] -> object id, from the last start()
        self._last_masks: dict[int, np.ndarray] = {}
        self._new_session()

    def _classes(self) -> tuple[Any, Any]:
        from transformers import Sam2VideoModel, Sam2VideoProcessor

        return Sam2VideoModel, Sam2VideoProcessor

    # -- session management -------------------------------------------------------------------
    def _new_session(self) -> None:
        self.session = self.processor.init_video_session(inference_device=self.device, dtype=self.dtype)
        self._next_id = 1
        self._last_masks = {}

    def reset(self) -> None:
        """Free all segment state (new empty session). Ignored in native mode (``reset_per_segment=False``)."""
        if not self.config.reset_per_segment:
            logger.debug("reset() ignored: native mode keeps one session for the whole stream")
            return
        self.clear()

    def clear(self) -> None:
        """Free everything, in every mode."""
        self._new_session()
        self.last_prompt_ids = {}
        if self.device.type == "cuda":
            self._torch.cuda.empty_cache()

    @property
    def num_objects(self) -> int:
        return int(self.session.get_obj_num())

    @property
    def frame_index(self) -> int:
        """Index the session gives the next frame (keeps increasing within a session)."""
        frames = self.session.processed_frames
        return len(frames) if frames is not None else 0

    @property
    def state_frames(self) -> int:
        """Frames whose pixels or per-object outputs the session still holds."""
        s = self.session
        held = {k for k, v in (s.processed_frames or {}).items() if v is not None}
        for out in s.output_dict_per_obj.values():
            held.update(out["cond_frame_outputs"])
            held.update(out["non_cond_frame_outputs"])
        return len(held)

    def _prune(self, frame_idx: int) -> None:
        s = self.session
        if not self.config.prune_history:
            return
        for k, v in s.processed_frames.items():
            if k < frame_idx and v is not None:
                s.processed_frames[k] = None  # keep the key: the next frame index is len(processed_frames)
        horizon = frame_idx - self.memory_window
        for obj_idx, out in s.output_dict_per_obj.items():
            non_cond = out["non_cond_frame_outputs"]
            for k in [k for k in non_cond if k < horizon]:
                del non_cond[k]
            tracked = s.frames_tracked_per_obj[obj_idx]
            for k in [k for k in tracked if k < horizon]:
                del tracked[k]

    # -- inference ----------------------------------------------------------------------------
    def _pixels(self, image: np.ndarray, boxes: list[list[float]] | None = None) -> Any:
        kwargs = {"input_boxes": [boxes]} if boxes else {}
        return self.processor(images=image, return_tensors="pt", **kwargs)

    def _masks(self, out: Any, original_sizes: Any) -> dict[int, np.ndarray]:
        masks = self.processor.post_process_masks([out.pred_masks.float()], original_sizes=original_sizes,
                                                  binarize=True, mask_threshold=self.config.mask_threshold)[0]
        masks = masks[:, 0].cpu().numpy().astype(bool)
        return {int(obj_id): masks[k] for k, obj_id in enumerate(out.object_ids)}

    def _image_path(self, pixel: Any, frame_idx: int, input_boxes: Any) -> tuple[np.ndarray, np.ndarray]:
        """Box → mask on the keyframe without memory; returns (low-res masks (n,h,w) bool, scores (n,))."""
        model = self.model
        feats = model.get_image_features(pixel.unsqueeze(0).to(self.device, self.dtype), return_dict=True)
        # Hand the features to the session so the following forward() does not encode the frame again.
        self.session.cache.cache_vision_features(frame_idx, {"vision_feats": feats.fpn_hidden_states,
                                                             "vision_pos_embeds": feats.fpn_position_encoding})
        maps = list(feats.fpn_hidden_states)
        maps[-1] = maps[-1] + model.no_memory_embedding
        embeds = [f.permute(1, 2, 0).reshape(1, -1, *size) for f, size in zip(maps, model.backbone_feature_sizes)]
        boxes = input_boxes.to(self.device, self.dtype)
        masks, scores = [], []
        # One object per call, as the video path does: the decoder's best-of-multimask pick assumes it.
        for j in range(boxes.shape[1]):
            out = model._single_frame_forward(image_embeddings=embeds, multimask_output=True,
                                              input_boxes=boxes[:, j : j + 1])
            scores.append(float(out.iou_scores.float().amax()))
            masks.append((out.pred_masks.float()[0, 0] > self.config.mask_threshold).cpu().numpy())
        masks, scores = np.stack(masks), np.asarray(scores)
        return masks, scores

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, np.ndarray]:
        check_image(image)
        h, w = image.shape[:2]
        boxes = [list(check_box(p.box, (h, w), name=f"prompts[{j}].box")) for j, p in enumerate(prompts)]
        native = not self.config.reset_per_segment
        if not native:
            self.clear()
        self.last_prompt_ids = {}
        if not boxes and self.num_objects == 0:
            return {}
        with self._torch.inference_mode():
            inputs = self._pixels(image, boxes)
            pixel = inputs.pixel_values[0]
            frame_idx = self.session.add_new_frame(pixel)
            new_ids: list[int] = []
            kept: list[int] = []
            if boxes:
                low, scores = self._image_path(pixel, frame_idx, inputs.input_boxes)
                existing = None
                if native and self._last_masks:
                    existing = np.stack([self._low_res(m, low.shape[-2:]) for m in self._last_masks.values()])
                kept = sorted(mask_nms(low, scores, self.config.mask_nms_iou, existing))
                for j in kept:
                    oid = j + 1
                    if native:
                        oid, self._next_id = self._next_id, self._next_id + 1
                    new_ids.append(oid)
                    self.last_prompt_ids[j] = oid
            if new_ids:
                self.processor.add_inputs_to_inference_session(
                    inference_session=self.session, frame_idx=frame_idx, obj_ids=new_ids,
                    input_boxes=[[boxes[j] for j in kept]], original_size=inputs.original_sizes[0],
                )
            if self.num_objects == 0:
                self.session.processed_frames[frame_idx] = None
                return {}
            out = self.model(inference_session=self.session, frame_idx=frame_idx)
            self._prune(frame_idx)
            masks = self._masks(out, inputs.original_sizes)
        logger.debug("keyframe: %d prompts, %d kept after mask-NMS, %d objects", len(boxes), len(kept), len(masks))
        self._last_masks = masks
        return masks

    @staticmethod
    def _low_res(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        import cv2

        return cv2.resize(mask.astype(np.uint8), (size[1], size[0]), interpolation=cv2.INTER_NEAREST) > 0

    def track(self, image: np.ndarray) -> dict[int, np.ndarray]:
        check_image(image)
        if self.num_objects == 0:
            return {}
        with self._torch.inference_mode():
            inputs = self._pixels(image)
            out = self.model(inference_session=self.session, frame=inputs.pixel_values[0])
            self._prune(int(out.frame_idx))
            masks = self._masks(out, inputs.original_sizes)
        self._last_masks = masks
        return masks


class Sam3TrackerSegmenter(Sam2Segmenter):
    """SAM3's tracker (Sam3TrackerVideoModel + processor): same streaming calls as SAM2.1."""

    Config = Sam3TrackerSegmenterConfig
    model_types = ("sam3_tracker_video", "sam3_video")  # facebook/sam3 is a "sam3_video" checkpoint

    def _classes(self) -> tuple[Any, Any]:
        from transformers import Sam3TrackerVideoModel, Sam3TrackerVideoProcessor

        return Sam3TrackerVideoModel, Sam3TrackerVideoProcessor


class EdgeTamSegmenter(Sam2Segmenter):
    """EdgeTAM video (optional, same streaming calls); not exercised by the tests."""

    model_types = ("edgetam_video",)

    def _classes(self) -> tuple[Any, Any]:
        from transformers import EdgeTamVideoModel, Sam2VideoProcessor

        return EdgeTamVideoModel, Sam2VideoProcessor
