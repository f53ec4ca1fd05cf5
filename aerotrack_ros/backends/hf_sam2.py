"""Promptable video Segmenters (paper Fig. 1b) on transformers: SAM2.1 video and the SAM3 tracker.

Streaming, one ``forward(frame=...)`` per frame. ``start`` opens a fresh session per segment (the
paper's reset at every keyframe) and, as the released SAM2 variant does, turns each box prompt into a
mask with the image path (best of the three multimask outputs by predicted IoU), upsamples it to the
full frame, applies greedy mask-NMS by that score on the full-resolution masks, and prompts the video
model with the surviving *masks* (``segmenter.prompt: mask``; ``box`` prompts it with the boxes
instead). Survivors are objects ``j + 1`` (``prompts[j]``). Inside a segment the session is pruned after
every frame (``prune_history``): older frames' pixels are dropped (``processed_frames[k] = None``; keys
are kept because the next frame index is the dict's length) and per-object non-conditioning outputs
older than the model's memory window are deleted; the conditioning (prompted) frame's outputs stay.
Memory is then bounded by the object count, not by Δ.

``reset_per_segment=False`` is a native (single-session) baseline, for comparison only: one session for
the whole stream, ``reset()`` is ignored. At each keyframe a prompt whose mask overlaps a live object
(mask IoU above ``mask_nms_iou``) is handed that object, the others become new objects. ``start`` still
returns local ids by prompt (``j + 1`` ↔ ``prompts[j]``, as the engine reads them); live objects no
prompt claimed are returned under ids above ``len(prompts)``, described in ``extra_prompts`` (their
first prompt's label and score, their box on this keyframe).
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

PROMPT_KINDS = ("mask", "box")


@dataclass
class Sam2SegmenterConfig:
    """``segmenter.*`` parameters of the SAM2-family video segmenters."""

    model: str = "facebook/sam2.1-hiera-large"  # local save_pretrained/snapshot dir or hub id (paper: Hiera-L)
    device: str = "cpu"  # 'cpu', 'cuda' or 'cuda:N'
    half: bool = False  # fp16 weights and session state, CUDA only
    prompt: str = spec("mask", choices=PROMPT_KINDS)  # mask: keyframe masks prompt the video model (released SAM2 variant) | box: the boxes
    mask_nms_iou: float = spec(0.2, lo=0.0, hi=1.0)  # greedy keyframe mask-NMS IoU, full resolution (paper: per category); 1.0 = off
    mask_threshold: float = spec(0.0)  # mask logit threshold for binarisation
    prune_history: bool = True  # keep only the model's memory window inside a segment
    reset_per_segment: bool = True  # False: one session for the whole stream (native baseline, comparison only)
    local_files_only: bool = False  # never contact the hub

    def __post_init__(self) -> None:
        check_fields(self, "segmenter.")


@dataclass
class Sam3TrackerSegmenterConfig(Sam2SegmenterConfig):
    model: str = "facebook/sam3"
    num_maskmem: int = spec(2, lo=1)  # tracker mask memories, the prompted frame included (released sam3_tuning: 2; checkpoint: 7)
    max_obj_ptrs_in_encoder: int = spec(4, lo=1)  # object pointers the tracker attends to (released sam3_tuning: 4; checkpoint: 16)


def _mask_boxes(masks: np.ndarray) -> np.ndarray:
    """(n, 4) int boxes [x0, y0, x1, y1) of bool masks (n, H, W); an empty mask gets [0, 0, 0, 0]."""
    out = np.zeros((len(masks), 4), dtype=np.int64)
    for i, m in enumerate(masks):
        rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
        if len(rows):
            out[i] = (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
    return out


def mask_iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact IoU between every bool mask of ``a`` (n, H, W) and ``b`` (m, H, W), at full resolution.

    Intersections are counted only for pairs whose bounding boxes overlap, on that overlap: full-frame
    masks of small objects cost little. Hand-written because torchvision's ops are box-only and a dense
    (n, H·W) matrix product would need gigabytes at 1080p with 100 objects.
    """
    ba, bb = _mask_boxes(a), _mask_boxes(b)
    area_a = np.array([np.count_nonzero(m) for m in a], dtype=np.float64)
    area_b = np.array([np.count_nonzero(m) for m in b], dtype=np.float64)
    inter = np.zeros((len(a), len(b)), dtype=np.float64)
    x0 = np.maximum(ba[:, None, 0], bb[None, :, 0])
    y0 = np.maximum(ba[:, None, 1], bb[None, :, 1])
    x1 = np.minimum(ba[:, None, 2], bb[None, :, 2])
    y1 = np.minimum(ba[:, None, 3], bb[None, :, 3])
    for i, j in zip(*np.nonzero((x1 > x0) & (y1 > y0))):
        ys, xs = slice(y0[i, j], y1[i, j]), slice(x0[i, j], x1[i, j])
        inter[i, j] = np.count_nonzero(a[i][ys, xs] & b[j][ys, xs])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1.0), 0.0)


def mask_nms(masks: np.ndarray, scores: np.ndarray, iou_threshold: float,
             existing: np.ndarray | None = None) -> list[int]:
    """Greedy mask-NMS: indices of ``masks`` (n, H, W bool) kept, by descending score (stable).

    A mask is dropped when its IoU with an already kept mask, or with any of ``existing`` (m, H, W),
    exceeds ``iou_threshold``. Empty masks are kept only if nothing overlaps them (IoU 0).
    """
    n = len(masks)
    if n == 0:
        return []
    iou = mask_iou_matrix(masks, masks)
    blocked = np.zeros(n, dtype=bool)
    if existing is not None and len(existing):
        blocked = (mask_iou_matrix(masks, existing) > iou_threshold).any(1)
    keep: list[int] = []
    for i in np.argsort(-np.asarray(scores), kind="stable"):
        if blocked[i]:
            continue
        keep.append(int(i))
        blocked |= iou[i] > iou_threshold
    return keep


class Sam2Segmenter(SessionViews):
    """SAM2.1 video segmenter (Sam2VideoModel + Sam2VideoProcessor), streaming and pruned."""

    Config: ClassVar[type[Sam2SegmenterConfig]] = Sam2SegmenterConfig
    model_types: ClassVar[tuple[str, ...]] = ("sam2_video", "sam2")  # hub SAM2.1 checkpoints say "sam2"
    preset_fields: ClassVar[dict[str, str]] = {"mask_nms_iou": "mask_nms_iou"}  # recognizer.preset columns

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
        self.last_prompt_ids: dict[int, int] = {}  # prompts[j] -> session object id, from the last start()
        self.extra_prompts: dict[int, Detection] = {}  # native mode: local id > len(prompts) -> its object
        self._local_to_obj: dict[int, int] = {}  # this segment's local id -> session object id
        self._obj_prompt: dict[int, Detection] = {}  # session object id -> the prompt that created it
        self._last_masks: dict[int, np.ndarray] = {}  # session object id -> its last full-frame mask
        self._new_session()

    def _classes(self) -> tuple[Any, Any]:
        from transformers import Sam2VideoModel, Sam2VideoProcessor

        return Sam2VideoModel, Sam2VideoProcessor

    # -- session management -------------------------------------------------------------------
    def _new_session(self) -> None:
        self.session = self.processor.init_video_session(inference_device=self.device, dtype=self.dtype)
        self._next_id = 1
        self._last_masks = {}
        self._obj_prompt = {}
        self._local_to_obj = {}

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
        self.extra_prompts = {}
        if self.device.type == "cuda":
            self._torch.cuda.empty_cache()

    @property
    def num_objects(self) -> int:
        return int(self.session.get_obj_num())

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
        return self.processor(images=writable(image), return_tensors="pt", **kwargs)

    def _full_res(self, low_res: Any, original_sizes: Any) -> np.ndarray:
        """Mask logits (n, 1, h, w) → bool masks (n, H, W) at the frame's size."""
        masks = self.processor.post_process_masks([low_res.float()], original_sizes=original_sizes,
                                                  binarize=True, mask_threshold=self.config.mask_threshold)[0]
        return masks[:, 0].cpu().numpy().astype(bool)

    def _masks(self, out: Any, original_sizes: Any) -> dict[int, np.ndarray]:
        """Session object id → full-frame bool mask."""
        masks = self._full_res(out.pred_masks, original_sizes)
        return {int(obj_id): masks[k] for k, obj_id in enumerate(out.object_ids)}

    def _image_path(self, pixel: Any, frame_idx: int, input_boxes: Any,
                    original_sizes: Any) -> tuple[np.ndarray, np.ndarray]:
        """Box → mask on the keyframe without memory: (full-frame masks (n, H, W) bool, scores (n,)).

        Best of the three multimask outputs by predicted IoU (the decoder picks it), upsampled to the frame.
        """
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
            masks.append(self._full_res(out.pred_masks[:, :1], original_sizes)[0])
        return np.stack(masks), np.asarray(scores)

    def _claim(self, masks: np.ndarray, scores: np.ndarray) -> tuple[list[int], dict[int, int]]:
        """Keyframe mask-NMS: (prompt indices that become new objects, prompt index → live object it claims).

        By descending mask score; a prompt overlapping a kept prompt (IoU > mask_nms_iou) is dropped. In
        native mode a prompt overlapping a live object takes that object over (once per object) instead.
        """
        thr = self.config.mask_nms_iou
        live = list(self._last_masks) if not self.config.reset_per_segment else []
        iou = mask_iou_matrix(masks, masks)
        iou_live = mask_iou_matrix(masks, np.stack([self._last_masks[o] for o in live])) if live else None
        suppressed = np.zeros(len(masks), dtype=bool)
        new: list[int] = []
        claims: dict[int, int] = {}
        for j in np.argsort(-scores, kind="stable"):
            j = int(j)
            if suppressed[j]:
                continue
            if iou_live is not None and iou_live[j].max() > thr:
                k = int(np.argmax(iou_live[j]))
                if live[k] not in claims.values():
                    claims[j] = live[k]
                    suppressed |= iou[j] > thr
                continue
            new.append(j)
            suppressed |= iou[j] > thr
        return sorted(new), claims

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, np.ndarray]:
        check_image(image)
        h, w = image.shape[:2]
        boxes = [list(check_box(p.box, (h, w), name=f"prompts[{j}].box")) for j, p in enumerate(prompts)]
        native = not self.config.reset_per_segment
        if not native:
            self.clear()
        self.last_prompt_ids, self.extra_prompts, self._local_to_obj = {}, {}, {}
        if not boxes and self.num_objects == 0:
            return {}
        with self._torch.inference_mode():
            inputs = self._pixels(image, boxes)
            pixel = inputs.pixel_values[0]
            frame_idx = self.session.add_new_frame(pixel)
            new: list[int] = []
            claims: dict[int, int] = {}
            full: np.ndarray | None = None
            if boxes:
                full, scores = self._image_path(pixel, frame_idx, inputs.input_boxes, inputs.original_sizes)
                new, claims = self._claim(full, scores)
            new_ids = []
            for j in new:
                oid = j + 1
                if native:
                    oid, self._next_id = self._next_id, self._next_id + 1
                new_ids.append(oid)
                self.last_prompt_ids[j] = oid
                self._obj_prompt[oid] = prompts[j]
            self.last_prompt_ids.update(claims)
            if new_ids and self.config.prompt == "mask":
                assert full is not None
                self.processor.add_inputs_to_inference_session(
                    inference_session=self.session, frame_idx=frame_idx, obj_ids=new_ids,
                    input_masks=[full[j] for j in new],
                )
            elif new_ids:
                self.processor.add_inputs_to_inference_session(
                    inference_session=self.session, frame_idx=frame_idx, obj_ids=new_ids,
                    input_boxes=[[boxes[j] for j in new]], original_size=inputs.original_sizes[0],
                )
            if self.num_objects == 0:
                self.session.processed_frames[frame_idx] = None
                return {}
            out = self.model(inference_session=self.session, frame_idx=frame_idx)
            self._prune(frame_idx)
            by_obj = self._masks(out, inputs.original_sizes)
        self._local_to_obj = {j + 1: oid for j, oid in self.last_prompt_ids.items()}
        if native:  # live objects no prompt claimed keep being tracked under ids above len(prompts)
            local = len(prompts)
            for oid in sorted(set(by_obj) - set(self._local_to_obj.values())):
                local += 1
                self._local_to_obj[local] = oid
                first = self._obj_prompt[oid]
                self.extra_prompts[local] = Detection(_box_of(by_obj[oid], first.box), first.label, first.score)
        logger.debug("keyframe: %d prompts, %d new objects, %d claimed live ones, %d objects", len(boxes),
                     len(new), len(claims), len(by_obj))
        self._last_masks = by_obj
        return self._by_local(by_obj)

    def _by_local(self, by_obj: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
        return {lo: by_obj[oid] for lo, oid in self._local_to_obj.items() if oid in by_obj}

    def track(self, image: np.ndarray) -> dict[int, np.ndarray]:
        check_image(image)
        if self.num_objects == 0:
            return {}
        with self._torch.inference_mode():
            inputs = self._pixels(image)
            out = self.model(inference_session=self.session, frame=inputs.pixel_values[0])
            self._prune(int(out.frame_idx))
            by_obj = self._masks(out, inputs.original_sizes)
        self._last_masks = by_obj
        return self._by_local(by_obj)


def _box_of(mask: np.ndarray, fallback: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return tuple(float(v) for v in fallback)  # type: ignore[return-value]
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)


class Sam3TrackerSegmenter(Sam2Segmenter):
    """SAM3's tracker (Sam3TrackerVideoModel + processor): same streaming calls as SAM2.1."""

    Config = Sam3TrackerSegmenterConfig
    model_types = ("sam3_tracker_video", "sam3_video")  # facebook/sam3 is a "sam3_video" checkpoint

    def __init__(self, config: Sam3TrackerSegmenterConfig | None = None) -> None:
        from aerotrack_ros.backends.hf_sam3_model import apply_tracker_memory

        super().__init__(config)
        cfg = self.config
        assert isinstance(cfg, Sam3TrackerSegmenterConfig)
        apply_tracker_memory(self.model, cfg.num_maskmem, cfg.max_obj_ptrs_in_encoder)  # the released sam3_tuning
        self.memory_window = int(cfg.num_maskmem)  # released pruning: outputs older than num_maskmem frames go

    def _classes(self) -> tuple[Any, Any]:
        from transformers import Sam3TrackerVideoModel, Sam3TrackerVideoProcessor

        return Sam3TrackerVideoModel, Sam3TrackerVideoProcessor
