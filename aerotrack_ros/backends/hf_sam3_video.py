"""SAM3 video Segmenter (paper's SAM3 rows): the full Sam3VideoModel, detector + tracker, text prompts.

Streaming, one frame per call: on every frame SAM3's own detector runs with the text prompts (the query
phrases, ``set_phrases``; else the prompts' labels), new detections above ``new_det_threshold`` become
new objects while fewer than ``max_objects`` (the paper's N) are live, and its tracker propagates every
object. The released SAM3 settings are the defaults (``hf_sam3_model``: 2 mask memories, 4 object
pointers, pruning to the ``num_maskmem`` window, keep-alive cap 4, hot-start over 15 frames).
``start`` (the keyframe):

- ``reset_per_segment=True`` (AeroTrack-SAM3): a fresh session per segment; with ``box_prompts`` the
  Recognizer's boxes are added as tracker objects with box prompts (as the released GDINO / YOLO-World +
  SAM3 variants do), object id ``j + 1`` ↔ ``prompts[j]``; with ``box_prompt_limit: max_detections`` the
  engine hands over up to ``recognizer.max_detections`` boxes (``prompts_up_to_max_detections``) and N
  caps SAM3's own new objects only. Objects SAM3 finds itself get ids above ``len(prompts)`` and are
  described in ``extra_prompts`` (label = the text prompt that found them, score = SAM3's detection
  score, ``scored=False``: no Recognizer confidence; box where first seen).
- ``reset_per_segment=False`` (the paper's Native SAM3, BL1): one session for the whole stream, text
  prompts only (``box_prompts`` must be false); memory grows with the video and the object count. With
  ``prompt_once`` (released) the session is prompted once with the query and the engine starts no
  further segment while the query is unchanged (``prompted_once_with``): SAM3's own objects keep their
  local ids for the whole stream. Every object is an "extra" one: local ids above ``len(prompts)``.

Inside a segment the session is pruned after every frame (``prune_history``). Returned masks are
full-frame bool arrays. Without the hub kernel ``kernels-community/cv-utils`` (offline machines)
transformers skips SAM3's detection NMS and mask hole filling; a small stand-in is installed then
(``hf_sam3_model._CvUtilsFallback``).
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
from aerotrack_ros.backends.hf_sam3_model import (  # noqa: F401 - the stand-in is re-exported for its tests
    _CvUtilsFallback,
    _install_cv_utils_fallback,
    apply_tracker_memory,
    box_of,
    memory_settings,
)
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import Detection, check_box

PROMPT_LIMITS = ("max_detections", "budget")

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
    max_objects: int = spec(10000, lo=1)  # SAM3 adds its own new objects only while fewer are live (paper: the budget N)
    box_prompt_limit: str = spec("max_detections", choices=PROMPT_LIMITS)  # boxes injected: up to recognizer.max_detections (released) | the first budget N
    num_maskmem: int = spec(2, lo=1)  # tracker mask memories, the prompted frame included (released sam3_tuning: 2; checkpoint: 7)
    max_obj_ptrs_in_encoder: int = spec(4, lo=1)  # object pointers the tracker attends to (released sam3_tuning: 4; checkpoint: 16)
    max_trk_keep_alive: int = spec(4, lo=0)  # SAM3's keep-alive cap (released: 4; checkpoint: 30)
    hotstart_delay: int = spec(15, lo=0)  # SAM3's hot-start window in frames (released: 15): young unmatched / duplicate objects removed; 0 = off
    prune_history: bool = True  # keep only the num_maskmem window of tracker memory (released pruning)
    reset_per_segment: bool = True  # False: one session for the whole stream = the paper's Native SAM3
    prompt_once: bool = True  # native mode: prompted once per stream, no further segment while the query stands (released BL1)
    local_files_only: bool = False  # never contact the hub

    def __post_init__(self) -> None:
        check_fields(self, "segmenter.")
        if not self.reset_per_segment and self.box_prompts:
            raise ValueError("segmenter.reset_per_segment:=false is the paper's Native SAM3, prompted by text only: "
                             "set segmenter.box_prompts:=false too")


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
        m, cfg = self.model, self.config
        m.new_det_thresh = float(cfg.new_det_threshold)
        m.score_threshold_detection = float(cfg.detection_threshold)
        m.max_num_objects = int(cfg.max_objects)
        # the released sam3_tuning and category settings (hf_sam3_model's docstring: where transformers reads them)
        apply_tracker_memory(m.tracker_model, cfg.num_maskmem, cfg.max_obj_ptrs_in_encoder)
        m.max_trk_keep_alive = int(cfg.max_trk_keep_alive)
        m.hotstart_delay = int(cfg.hotstart_delay)
        _install_cv_utils_fallback()
        # released pruning: tracker outputs older than num_maskmem frames go (ov_tracker_base's cutoff)
        self.memory_window = int(cfg.num_maskmem)
        self.settings = memory_settings(m)
        logger.info("SAM3 video: %s", ", ".join(f"{k} {v}" for k, v in self.settings.items()))
        self._prompted: list[str] | None = None  # native prompt_once: the phrases the session was prompted with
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
        self._prompted = None

    @property
    def prompts_up_to_max_detections(self) -> bool:
        """The engine hands this segmenter the Recognizer's boxes up to ``max_detections``, not the first N
        (the released SAM3 variants inject them all; N caps SAM3's own new objects, ``max_objects``)."""
        return self.config.box_prompts and self.config.box_prompt_limit == "max_detections"

    @property
    def prompted_once_with(self) -> list[str] | None:
        """Native mode with ``prompt_once``: the phrases the session was prompted with (the engine starts no
        further segment while its query is these), else ``None``."""
        if self.config.reset_per_segment or not self.config.prompt_once:
            return None
        return None if self._prompted is None else list(self._prompted)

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
        s, m = self.session, self.model
        # N caps SAM3's own new objects: it adds them while fewer than N are live, the injected boxes counted
        # (released max_num_objects rule); never below the live count (transformers' top-k would fail)
        m.max_num_objects = max(int(self.config.max_objects), len(s.obj_ids))
        # The frame is added here and the model called by index: transformers then runs SAM3's hot-start
        # removal (its streaming call, ``frame=``, skips it). Removed objects are hidden from that frame on,
        # as transformers' propagate_in_video_iterator does; its output delay is not causal (not done).
        idx = s.add_new_frame(inputs.pixel_values[0], frame_idx)
        out = m(inference_session=s, frame_idx=idx)
        s.hotstart_removed_obj_ids.update(out.removed_obj_ids)
        post = self.processor.postprocess_outputs(s, out, original_sizes=inputs.original_sizes)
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
            # no Recognizer confidence: the released track score of such an object is coverage alone
            self.extra_prompts[local] = Detection(box_of(by_obj[oid]), label, scores[oid], scored=False)
        return {lo: by_obj[oid] for lo, oid in self._local_to_obj.items() if oid in by_obj}

    def start(self, image: np.ndarray, prompts: Sequence[Detection]) -> dict[int, np.ndarray]:
        check_image(image)
        h, w = image.shape[:2]
        for j, p in enumerate(prompts):
            check_box(p.box, (h, w), name=f"prompts[{j}].box")
        if self.config.reset_per_segment:
            self.clear()
        phrases = self._text_prompts(prompts)
        # native prompt_once, same query: the session goes on, SAM3's objects keep their local ids
        keep = (self.prompted_once_with is not None and phrases == self._prompted
                and len(prompts) == self._n_prompts)
        if not keep:
            self._local_to_obj, self.extra_prompts = {}, {}
        self.last_prompt_ids = {}
        self._n_prompts = len(prompts)
        if not phrases:  # nothing to look for: no query phrases set and no prompts
            return {}
        with self._torch.inference_mode():
            if not keep:
                self.processor.add_text_prompt(self.session, phrases)
            if not self.config.reset_per_segment:
                self._prompted = list(phrases)
            inputs = self.processor(images=writable(image), return_tensors="pt")
            frame_idx = self.frame_index
            if self.config.box_prompts and prompts:
                self._add_box_objects(frame_idx, prompts, (h, w))
                self._local_to_obj = {j + 1: j + 1 for j in range(len(prompts))}
            return self._forward(image, frame_idx, inputs)

    def track(self, image: np.ndarray) -> dict[int, np.ndarray]:
        check_image(image)
        if not self.session.prompts:
            return {}
        with self._torch.inference_mode():
            return self._forward(image)

