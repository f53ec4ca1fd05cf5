"""The frame path's diagnostics: one report for node and replay (values, health level and message).

:class:`FrameDiagnostics` is a part of :class:`~aerotrack_ros.frames.FrameProcessor` (the stream's state
as of the frame the engine processed last).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from aerotrack_ros.core.recognizer import parse_query
from aerotrack_ros.frame_counters import FrameCounters
from aerotrack_ros.messages import DIAGNOSTICS_TYPE, MessageFactory

if TYPE_CHECKING:
    from aerotrack_ros.frames import FrameOutput

DIAG_OK, DIAG_WARN, DIAG_ERROR = 0, 1, 2
RECOGNIZER_ERROR_AFTER = 3  # failed keyframes in a row that raise the diagnostic to ERROR
SKIP_ERROR_AFTER = 30  # frames skipped in a row (none processed) that raise the diagnostic to ERROR


class FrameDiagnostics:
    """Diagnostics of a :class:`~aerotrack_ros.frames.FrameProcessor` (its engine, counters, staged query)."""

    engine: Any
    pipeline: Any
    counters: FrameCounters
    factory: MessageFactory
    geo: Any
    first_skip: str
    _engine_result: Any
    _staged: dict[str, Any]
    _staged_lock: Any

    def stream_values(self) -> dict[str, object]:
        """The stream's state as of the frame the engine processed last: engine counters, tracks, skips, query."""
        vals = self.counters.input_values()
        st = self.engine.stats
        r = self._engine_result
        vals.update({
            "segments": st.segments, "keyframes": st.keyframes, "late_results": st.late_results,
            "late_results_discarded": st.late_results_discarded, "keyframes_skipped_busy": st.keyframes_skipped_busy,
            "recognizer_errors": st.recognizer_errors, "recognizer_timeouts": st.recognizer_timeouts,
            "recognizer_failed_in_a_row": st.recognizer_failed_in_a_row, "segmenter_errors": st.segmenter_errors,
            "invalid_detections": st.invalid_detections, "stream_restarts": st.streams - 1,
            "active_tracks": r.active_tracks if r else 0, "lost_tracks": r.lost_tracks if r else 0,
            "query": self._query_text(),
        })
        if self.geo is not None:
            vals.update(self.geo.values())
        rec = self.pipeline.recognizer
        if hasattr(rec, "missing_stamps"):
            vals["keyframes_without_detections"] = rec.missing_stamps
        if hasattr(rec, "unmatched_detections"):  # detections whose label matched no query phrase
            vals["unmatched_detections"] = rec.unmatched_detections
        return vals

    def _health_state(self) -> tuple[bool, int, int, str]:
        st = self.engine.stats
        return (bool(getattr(self.engine.calls, "hung", False)), st.recognizer_failed_in_a_row, st.recognizer_ok,
                st.last_error)

    def diagnostic_values(self, at: FrameOutput | None = None) -> dict[str, object]:
        """Counts of input, engine and tracks. ``at``: the frame just emitted (replay: frames_in = frames read up
        to it, not the images read ahead) — deterministic for a given input; else the live values (node)."""
        return {"frames_in": self.counters.frames_in if at is None else at.frame.index + 1,
                "frames_out": self.counters.frames_out, **self.stream_values(), **self.counters.flat("built")}

    def _query_text(self) -> str:
        """The query in force from the next keyframe (a staged one included)."""
        with self._staged_lock:
            staged = self._staged.get("query")
        return ", ".join(parse_query(staged)) if staged is not None else ", ".join(self.engine.phrases)

    def health(self, new_problems: int, at: FrameOutput | None = None) -> tuple[int, str]:
        """(level, message) of the pipeline: ERROR when the Recognizer keeps failing or hangs. ``at``: replay's
        frame (its totals: no in-a-row skip ERROR)."""
        hung, failed, ok, last_error = self._health_state()
        if hung:
            return DIAG_ERROR, f"recognizer hung: no result within recognizer.timeout_s; {last_error}"
        if failed >= RECOGNIZER_ERROR_AFTER or (failed and ok == 0):
            return DIAG_ERROR, f"recognizer failed on {failed} keyframe(s) in a row: {last_error}"
        in_a_row = self.counters.skipped_in_a_row if at is None else 0  # live values only (replay: its totals)
        if in_a_row >= SKIP_ERROR_AFTER:
            return DIAG_ERROR, f"the last {in_a_row} frames were all skipped; first: {self.first_skip}"
        if failed or new_problems:
            v = self.stream_values()
            return DIAG_WARN, (f"{v['dropped_frames']} dropped, {v['skipped_frames']} frames and "
                               f"{v['skipped_other_inputs']} other inputs skipped in total"
                               + (f"; recognizer failed: {last_error}" if failed else ""))
        return DIAG_OK, "ok"

    def diagnostics_message(self, stamp_ns: int, name: str, hardware_id: str, values: dict[str, object],
                            new_problems: int, at: FrameOutput | None = None) -> bytes:
        level, message = self.health(new_problems, at)
        msg = self.factory.diagnostics(stamp_ns, name, level, message, values, hardware_id)
        self.counters.mark_built("diagnostics")
        return self.factory.serialize(msg, DIAGNOSTICS_TYPE)
