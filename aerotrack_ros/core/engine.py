"""The streaming AeroTrack engine: Recognizer every Δ frames → Segmenter per segment → LIA per frame.

``push(image, stamp)`` consumes one frame and returns its ``FrameResult``; it is causal (never looks
ahead) and used unchanged by the offline replay and the live node.

Late Recognizer results (policy "late-apply with catch-up"): keyframes lie on the fixed grid
0, Δ, 2Δ, … of accepted frames. At a keyframe the job is submitted to the Recognizer calls; until its result
lands, the previous segment keeps propagating and its frames are output (nothing waits for the
model). The keyframe and every frame since are kept in a bounded buffer; when the result lands at
frame j, the new segment starts on the keyframe image with the prompts, the Segmenter catches up
over the buffered frames k+1 … j−1 (state only) and frame j is the new segment's first output, so
the LIA segment boundary falls at j. With inline calls j = k, which is exactly the paper's
schedule.

Segment hand-over, as the released loop: its ``propagate_in_video(start_frame_idx=k,
max_frame_num_to_track=k'-k)`` covers k … k' inclusive, so every segment also runs on the next
keyframe k'. Here, causally: on the boundary frame j the live segment propagates one more frame, its
boxes go through LIA (``assign``, i.e. Observe) and it ends (``end_segment``); then the new segment
starts and its boxes are associated against the bank on the same frame (LIA is called twice on j; the
second call is ``same_frame``: no second motion prediction, ``frames_seen`` counted once). The
published frame is the new segment's, except when the new segment carries nothing (no prompt and no
mask, or a failed Recognizer): the released code writes no output for a skipped segment, so the old
segment's output of the boundary frame stands. A result later than ``max_latency_frames`` is discarded (``late_results_discarded``); a
keyframe that finds the worker still busy is skipped (``keyframes_skipped_busy``). A new query
takes effect at the next keyframe.

A keyframe whose Recognizer failed (raised, or ran past ``recognizer.timeout_s``) is treated as the
released code treats a keyframe without detections: the live segment ends on that frame (its boxes of
the frame observed, every other LIA track ages), and the new segment carries no instances until the
next keyframe.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aerotrack_ros.core.baselines import make_associator
from aerotrack_ros.core.errors import BadStamp, SizeChanged
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.lia import LIA, LIAConfig, valid_bbox
from aerotrack_ros.core.lifecycle import lifecycle_report
from aerotrack_ros.core.protocols import Recognizer, Segmenter
from aerotrack_ros.core.recognizer import RecognizerConfig, parse_query
from aerotrack_ros.core.recognizer_calls import InlineCalls, RecognizerCalls, RecognizerJob, RecognizerResult
from aerotrack_ros.core.segments import SegmentHandover, _Pending
from aerotrack_ros.core.types import (
    CropMask,
    Detection,
    FrameResult,
    Instance,
    TrackState,
    TrackStatus,
    as_crop_mask,
    check_image,
)

log = logging.getLogger(__name__)

# (previous image, image, this frame's masks by local id) -> 3x3 previous → current camera motion, or None
MotionEstimator = Callable[[np.ndarray, np.ndarray, dict[int, CropMask]], "np.ndarray | None"]


@dataclass
class EngineConfig:
    """Engine parameters: ``query``, ``keyframe_interval`` (Δ), ``recognizer.max_latency_frames``,
    ``recognizer.timeout_s`` (0 = no limit). Rules: ``core/fields.py``, shared with the parameter table."""

    query: str = spec("")
    keyframe_interval: int = spec(25, lo=1, hi=100_000)
    max_latency_frames: int = spec(25, lo=0, hi=100_000, name="recognizer.max_latency_frames")
    recognizer_timeout_s: float = spec(30.0, lo=0.0, hi=86_400.0, name="recognizer.timeout_s")

    def __post_init__(self) -> None:
        check_fields(self)
        if self.query.strip(" ,"):
            parse_query(self.query)


@dataclass
class EngineStats:
    frames: int = 0
    keyframes: int = 0
    segments: int = 0
    catchup_frames: int = 0
    late_results: int = 0  # results applied after their keyframe (catch-up)
    late_results_discarded: int = 0
    keyframes_skipped_busy: int = 0
    recognizer_ok: int = 0  # keyframes the Recognizer served (with a query)
    recognizer_errors: int = 0  # failed keyframes (exceptions and timeouts)
    recognizer_timeouts: int = 0
    recognizer_failed_in_a_row: int = 0  # consecutive failed keyframes (0 after a success)
    segmenter_errors: int = 0
    streams: int = 1  # 1 + stream restarts (reset_stream)
    invalid_detections: int = 0
    last_recognizer_latency_s: float = 0.0
    last_error: str = ""


class AeroTrackEngine(SegmentHandover):
    """Recognizer → Segmenter → LIA, one frame at a time."""

    def __init__(
        self,
        recognizer: Recognizer,
        segmenter: Segmenter,
        config: EngineConfig | None = None,
        recognizer_config: RecognizerConfig | None = None,
        lia_config: LIAConfig | None = None,
        motion_estimator: MotionEstimator | None = None,
        calls: RecognizerCalls | None = None,
    ) -> None:
        """``calls``: where the Recognizer's keyframe jobs run (``core/recognizer_calls.py``), chosen by
        ``pipeline.build_pipeline``; default inline, with ``recognizer.timeout_s``."""
        self.config = config or EngineConfig()
        self.recognizer_config = recognizer_config or RecognizerConfig()
        self.lia_config = lia_config or LIAConfig()
        self.segmenter = segmenter
        self.calls = calls if calls is not None else InlineCalls(recognizer, self.config.recognizer_timeout_s)
        self.stats = EngineStats()
        self._phrases: list[str] = parse_query(self.config.query) if self.config.query.strip(" ,") else []
        self._next_phrases: list[str] | None = None
        self._size: tuple[int, int] | None = None
        self.lia: LIA | None = None
        self._index = 0
        self._segment = -1  # index of the live segment; -1 before the first
        self._prompts: list[Detection] = []
        self._tracking = False  # the segmenter holds objects of the live segment
        self._pending: _Pending | None = None
        # lia.camera_motion: called per frame, its transform warps the LIA bank (aerotrack_ros.camera_motion)
        self.motion_estimator = motion_estimator if self.lia_config.camera_motion else None
        self._prev_image: np.ndarray | None = None
        self._compensated = False  # this frame's camera motion was applied (before its first assign)
        self._assigned_frame = -1  # stats.frames at the last assign (a second assign on one frame: same_frame)
        self._next_gid = 1  # first global id of the next associator (reset_stream keeps ids unique)
        # lifecycle report (FrameResult.tracks): per id its last instance (label, score, box, frames_seen,
        # frame) and what the previous frame reported (state, segments since seen); ids leave when ENDED
        self._track_last: dict[int, tuple[str, float, tuple, int, int]] = {}
        self._reported: dict[int, tuple[TrackState, int]] = {}

    # -- controls --------------------------------------------------------------------------------
    @property
    def phrases(self) -> list[str]:
        return list(self._next_phrases if self._next_phrases is not None else self._phrases)

    def set_query(self, query: str) -> list[str]:
        """Parse and stage a new query (``ValueError`` if empty/over-long); applied at the next keyframe."""
        phrases = parse_query(query)
        self._next_phrases = phrases
        return phrases

    def reconfigure(self, recognizer_config: RecognizerConfig | None = None,
                    lia_config: LIAConfig | None = None) -> None:
        """Swap thresholds between frames: Recognizer ones apply from the next keyframe, LIA ones now.

        ``ValueError`` for a structural LIA change (``enabled``, ``method``, motion switches).
        """
        if lia_config is not None:
            if self.lia is not None:
                self.lia.reconfigure(lia_config)
            self.lia_config = lia_config
        if recognizer_config is not None:
            self.recognizer_config = recognizer_config

    def finish(self) -> None:
        """End the live segment (ages tracks) and stop the Recognizer calls; call once after the last frame."""
        if self.lia is not None and self._segment >= 0:
            self.lia.end_segment(self._segment)
        self.calls.close()

    def reset_stream(self) -> None:
        """Start a new stream (a looped bag, a clock reset): the live segment ends, the LIA bank is
        cleared (tracks of before cannot be matched to a scene that jumped) but global ids keep counting
        up, so an id is never issued twice; the keyframe grid restarts at the next frame, which may
        have another size. The Recognizer calls stay; a result of the old stream still in flight is ignored."""
        if self.lia is not None and self._segment >= 0:
            self.lia.end_segment(self._segment)
        next_gid = self.lia.next_id if self.lia is not None else 1
        self.lia, self._size = None, None
        self._next_gid = next_gid
        self._index = 0
        self._prompts, self._pending, self._prev_image, self._tracking = [], None, None, False
        self.segmenter.reset()
        self.stats.streams += 1

    # -- one frame -------------------------------------------------------------------------------
    def push(self, image: np.ndarray, stamp: int = 0, frame_id: str = "") -> FrameResult:
        """Process one RGB uint8 frame stamped ``stamp`` (int ns >= 0).

        Raises an ``InputError`` (a ``ValueError``; state untouched) for a bad frame or stamp.
        """
        check_image(image)
        if isinstance(stamp, bool) or not isinstance(stamp, (int, np.integer)) or stamp < 0:
            raise BadStamp(f"stamp must be an integer number of nanoseconds >= 0, got {stamp!r}")
        size = (int(image.shape[0]), int(image.shape[1]))
        if self._size is None:
            self._size = size
            self.lia = make_associator(self.lia_config, size)
            self.lia.next_id = self._next_gid
        elif size != self._size:
            raise SizeChanged(
                f"image size changed from {self._size[1]}x{self._size[0]} to {size[1]}x{size[0]}; "
                "a stream must keep one size"
            )
        i = self._index
        self._index += 1
        self.stats.frames += 1
        keyframe = i % self.config.keyframe_interval == 0
        if keyframe:
            self._on_keyframe(self.stats.frames - 1, image, stamp)
        elif self._pending is not None:
            self._pending.frames.append(image)
            if len(self._pending.frames) > self.config.max_latency_frames + 1:
                log.warning("recognizer result for keyframe %d is over %d frames late; discarded",
                            self._pending.keyframe_index, self.config.max_latency_frames)
                self.stats.late_results_discarded += 1
                self._pending = None
        self._compensated = False
        masks, handed_over = self._advance(image, i)
        if self.motion_estimator is not None and not self._compensated:
            self._compensate(image, masks)
        if handed_over is not None:  # the new segment carries nothing: the old segment's output of this frame stands
            return self._result(handed_over, i, stamp, frame_id, keyframe)
        return self._result(self._assign(masks), i, stamp, frame_id, keyframe)

    def _masks(self, raw: dict[int, object]) -> dict[int, CropMask]:
        """Segmenter output (CropMask or full-frame arrays) as CropMasks; a malformed one fails the segment."""
        assert self._size is not None
        try:
            return {int(lo): as_crop_mask(m, self._size) for lo, m in raw.items()}
        except (ValueError, TypeError) as exc:
            return self._segmenter_failed(exc)  # type: ignore[return-value]

    def _compensate(self, image: np.ndarray, masks: dict[int, CropMask]) -> None:
        """Warp the LIA bank by the camera motion since the previous frame (once per frame, before its
        first ``assign``)."""
        self._compensated = True
        prev, self._prev_image = self._prev_image, image
        if prev is None or self.lia is None:
            return
        try:
            self.lia.apply_motion(self.motion_estimator(prev, image, masks))  # type: ignore[misc]
        except Exception as exc:  # noqa: BLE001 - a failed estimate costs this frame's compensation only
            log.warning("camera motion estimate failed: %s; frame not compensated", exc)

    def _on_keyframe(self, i: int, image: np.ndarray, stamp: int) -> None:
        """``i``: the keyframe's index over all streams (the job's key, so a result of an earlier
        stream can never be taken for this one's)."""
        self.stats.keyframes += 1
        if self._next_phrases is not None:
            self._phrases, self._next_phrases = self._next_phrases, None
        once = getattr(self.segmenter, "prompted_once_with", None)
        if once is not None and once == self._phrases and self._segment >= 0 and self._tracking:
            return  # Native SAM3 (BL1): one session prompted once per stream, one segment while the query stands
        if self.calls.busy:
            self.stats.keyframes_skipped_busy += 1
            log.warning("keyframe %d skipped: the recognizer is still busy with an earlier keyframe", i)
            return
        self._pending = _Pending(i, list(self._phrases), deque([image]))
        if self._phrases:
            self.calls.submit(RecognizerJob(i, image, list(self._phrases), stamp))

    def _advance(self, image: np.ndarray, i: int) -> dict[int, object]:
        """Masks of frame ``i``: from a new segment if a keyframe result landed, else propagated."""
        pending = self._pending
        result: RecognizerResult | None = None
        if pending is not None:
            if not pending.phrases:  # no query: an empty segment starts at once (all tracks age)
                result = RecognizerResult(pending.keyframe_index)
            else:
                result = self.calls.poll()
                if result is not None and result.keyframe_index != pending.keyframe_index:
                    result = None  # an abandoned job finished; its keyframe is gone
        elif self.calls.busy is False:
            self.calls.poll()  # drop the result of a discarded (too late) job
        if result is None:
            return self._masks(self._track(image)), None
        self._pending = None
        handed_over = self._end_live_segment(image)
        masks = self._masks(self._start_segment(result, pending, i))
        if result.error is None and (masks or self._prompts):
            handed_over = None
        return masks, handed_over

    def _assign(self, masks: dict[int, CropMask]) -> list[Instance]:
        """LIA on one frame's masks of the live segment; the instances that got a global id."""
        assert self.lia is not None
        ratio = self.lia_config.max_mask_area_ratio
        # local id j + 1 is prompts[j]; ids above are objects the segmenter found itself (its
        # ``extra_prompts``: label, score), e.g. SAM3's own detections or a native session's live objects
        extra = getattr(self.segmenter, "extra_prompts", None) or {}
        described = {lo: self._prompts[lo - 1] if 1 <= lo <= len(self._prompts) else extra.get(lo) for lo in masks}
        boxes = {lo: valid_bbox(m, ratio) for lo, m in masks.items() if described[lo] is not None}
        segment = max(self._segment, 0)
        same_frame = self._assigned_frame == self.stats.frames  # the boundary frame's second call (new segment)
        self._assigned_frame = self.stats.frames
        gids = self.lia.assign(segment, boxes, same_frame=same_frame)
        instances: list[Instance] = []
        for lo, gid in gids.items():
            if gid < 0:
                continue
            p = described[lo]
            state = TrackState.NEW if gid in self.lia.new_ids else TrackState.ACTIVE
            instances.append(
                Instance(gid, lo, p.label, p.score, masks[lo], boxes[lo], state, self.lia.frames_seen(gid),  # type: ignore[arg-type]
                         p.scored)
            )
        return instances

    def _result(self, instances: list[Instance], i: int, stamp: int, frame_id: str, keyframe: bool) -> FrameResult:
        assert self.lia is not None and self._size is not None
        return FrameResult(
            frame_index=i,
            stamp=int(stamp),
            frame_id=frame_id,
            image_size=self._size,
            keyframe=keyframe,
            segment_index=max(self._segment, 0),
            instances=instances,
            active_tracks=len(self.lia.active_ids),
            lost_tracks=len(self.lia.lost_ids),
            tracks=self._lifecycle(instances, i),
        )

    def _lifecycle(self, instances: list[Instance], i: int) -> list[TrackStatus]:
        assert self.lia is not None
        out, self._reported = lifecycle_report(self.lia, instances, i, self._track_last, self._reported)
        return out
