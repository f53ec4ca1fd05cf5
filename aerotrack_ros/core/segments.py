"""The engine's segment hand-over (``engine.py``'s docstring has the policy): the live segment runs onto the
boundary frame and ends, the new one starts on its keyframe image with the prompts and catches up over
the frames buffered since. :class:`SegmentHandover` is a part of :class:`~aerotrack_ros.core.engine.AeroTrackEngine`.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from aerotrack_ros.core.recognizer import RecognizerConfig, postprocess
from aerotrack_ros.core.recognizer_calls import RecognizerResult
from aerotrack_ros.core.types import Detection, Instance

if TYPE_CHECKING:
    from aerotrack_ros.core.engine import EngineStats
    from aerotrack_ros.core.lia import LIA

log = logging.getLogger("aerotrack_ros.core.engine")


@dataclass
class _Pending:
    keyframe_index: int
    phrases: list[str]
    frames: deque = field(default_factory=deque)  # images since the keyframe, keyframe first


class SegmentHandover:
    """Ending the live segment and starting the next (the engine's state: segmenter, LIA, prompts)."""

    segmenter: Any
    lia: LIA | None
    stats: EngineStats
    recognizer_config: RecognizerConfig
    motion_estimator: Any
    _segment: int
    _size: tuple[int, int] | None
    _prompts: list[Detection]
    _tracking: bool  # and the engine's _masks, _compensate, _assign

    def _end_live_segment(self, image: np.ndarray) -> list[Instance]:
        """The segment hand-over as released: the live segment propagates onto this frame (the released
        ``propagate_in_video(start_frame_idx=k, max_frame_num_to_track=next_k - k)`` covers ``next_k``), its
        boxes go through LIA (Observe) and the segment ends; the new segment's first frame is then associated
        against the bank on the same frame. Returns the live segment's instances of this frame."""
        assert self.lia is not None
        instances: list[Instance] = []
        # a segmenter that keeps one session across segments (native mode, ``reset_per_segment: false``)
        # must not see the frame twice: its new segment's start processes it
        cfg = getattr(self.segmenter, "config", None)
        one_session = getattr(cfg, "reset_per_segment", True) is False
        if self._segment >= 0 and self._tracking and not one_session:
            masks = self._masks(self._track(image))
            if self.motion_estimator is not None:
                self._compensate(image, masks)
            instances = self._assign(masks)
        if self._segment >= 0:
            self.lia.end_segment(self._segment)
        return instances


    def _start_segment(self, result: RecognizerResult, pending: _Pending, i: int) -> dict[int, object]:
        assert self.lia is not None and self._size is not None
        self.stats.last_recognizer_latency_s = result.latency_s
        if result.error is not None:  # as released: the segment ends, tracks age, no prompts until the next keyframe
            self.stats.recognizer_errors += 1
            self.stats.recognizer_timeouts += int(result.timed_out)
            self.stats.recognizer_failed_in_a_row += 1
            self.stats.last_error = result.error
            prompts: list[Detection] = []
        else:
            if pending.phrases:
                self.stats.recognizer_failed_in_a_row = 0
                self.stats.recognizer_ok += 1
            config = self.recognizer_config
            if getattr(self.segmenter, "prompts_up_to_max_detections", False):  # released SAM3 box injection
                config = replace(config, budget=config.max_detections)
            prompts, rejected = postprocess(result.detections, config, self._size)
            self.stats.invalid_detections += rejected
        self._segment += 1
        self.stats.segments += 1
        self._prompts = prompts
        self._tracking = False
        if result.error is not None:  # as released: no instances until a keyframe succeeds
            self.segmenter.reset()
            return {}
        frames = list(pending.frames)
        if len(frames) > 1:
            self.stats.late_results += 1
            self.stats.catchup_frames += len(frames) - 2
        try:
            self.segmenter.reset()
            if hasattr(self.segmenter, "set_phrases"):  # text-promptable segmenters detect the query themselves
                self.segmenter.set_phrases(list(pending.phrases))
            masks = self.segmenter.start(frames[0], prompts)
            for img in frames[1:]:
                masks = self.segmenter.track(img)
        except Exception as exc:  # noqa: BLE001 - a failing segmenter costs this segment, not the stream
            return self._segmenter_failed(exc)
        # a session prompted once (Native SAM3) detects on every frame: it tracks even from an empty start
        self._tracking = bool(masks) or bool(prompts) or getattr(self.segmenter, "prompted_once_with", None) is not None
        return masks


    def _track(self, image: np.ndarray) -> dict[int, object]:
        if self._segment < 0 or not self._tracking:
            return {}
        try:
            return self.segmenter.track(image)
        except Exception as exc:  # noqa: BLE001
            return self._segmenter_failed(exc)


    def _segmenter_failed(self, exc: Exception) -> dict[int, object]:
        log.warning("segmenter failed: %s; segment %d ends early", exc, self._segment)
        self.stats.segmenter_errors += 1
        self.stats.last_error = f"{type(exc).__name__}: {exc}"
        self._prompts, self._tracking = [], False
        self.segmenter.reset()
        return {}
