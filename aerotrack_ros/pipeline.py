"""Build the engine and its backends from parameters (shared by replay, node and the Python API)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from aerotrack_ros.core.detections_calls import DetectionsCalls
from aerotrack_ros.core.engine import AeroTrackEngine
from aerotrack_ros.core.protocols import Recognizer, Segmenter
from aerotrack_ros.core.recognizer_calls import InlineCalls, RecognizerCalls, ThreadedCalls
from aerotrack_ros.params import Settings, resolve


@dataclass
class Pipeline:
    settings: Settings
    recognizer: Recognizer
    segmenter: Segmenter
    engine: AeroTrackEngine


def make_backend(kind: str, name: str, params: Mapping[str, Any]) -> Any:
    """Construct backend ``name`` of ``kind`` from its ``recognizer.*``/``segmenter.*`` field values."""
    from aerotrack_ros.backends import make_recognizer, make_segmenter

    return (make_recognizer if kind == "recognizer" else make_segmenter)(name, dict(params))


def build_pipeline(params: Mapping[str, Any] | Settings | None = None, threaded: bool | None = None,
                   recognizer: Recognizer | None = None, segmenter: Segmenter | None = None,
                   live: bool = False) -> Pipeline:
    """Resolve parameters and construct Recognizer, Segmenter and engine.

    Where the Recognizer runs is decided here, once, and handed to the engine (``core/recognizer_calls.py``):
    ``threaded=None`` follows ``recognizer.threaded``; ``auto`` is a worker thread for model back-ends and
    inline for ``detections`` (whose lookup is instant) offline, and a worker thread for every back-end in the
    live node (``live=True``), where a ``detections`` Recognizer gets :class:`DetectionsCalls` (a late
    detector never holds frames up). ``recognizer``/``segmenter`` replace the configured backends (e.g. a
    test double wrapping a real backend).
    """
    settings = params if isinstance(params, Settings) else resolve(params)
    rec = recognizer or make_backend("recognizer", settings.recognizer_backend, settings.recognizer_params)
    seg = segmenter or make_backend("segmenter", settings.segmenter_backend, settings.segmenter_params)
    estimator = None
    if settings.lia.camera_motion:  # OpenCV global motion; the numpy-only core only receives the callable
        from aerotrack_ros.camera_motion import CameraMotionEstimator

        estimator = CameraMotionEstimator()
    engine = AeroTrackEngine(rec, seg, settings.engine, settings.recognizer, settings.lia, motion_estimator=estimator,
                             calls=recognizer_calls(settings, rec, threaded, live))
    return Pipeline(settings, rec, seg, engine)


def recognizer_calls(settings: Settings, rec: Recognizer, threaded: bool | None = None,
                     live: bool = False) -> RecognizerCalls:
    """Inline, worker-thread or (live, a Recognizer that can tell ``decided``) detections calls."""
    if threaded is None:
        mode = str(settings.node.get("recognizer.threaded", "auto")).lower()
        if mode == "auto":
            threaded = live or settings.recognizer_backend != "detections"
        else:
            threaded = mode in ("true", "1", "yes")
    timeout = settings.engine.recognizer_timeout_s
    if not threaded:
        return InlineCalls(rec, timeout)
    if live and callable(getattr(rec, "decided", None)):
        return DetectionsCalls(rec, timeout)
    return ThreadedCalls(rec, timeout)
