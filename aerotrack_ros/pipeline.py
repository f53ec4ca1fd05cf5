"""Build the engine and its backends from parameters (shared by replay, node and the Python API)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from aerotrack_ros.core.engine import AeroTrackEngine
from aerotrack_ros.core.protocols import Recognizer, Segmenter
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
                   recognizer: Recognizer | None = None, segmenter: Segmenter | None = None) -> Pipeline:
    """Resolve parameters and construct Recognizer, Segmenter and engine.

    ``threaded=None`` follows ``recognizer.threaded`` (auto: a worker thread for model backends,
    inline for ``detections``, whose lookup is instant). ``recognizer``/``segmenter`` replace the
    configured backends (e.g. a test double wrapping a real backend).
    """
    settings = params if isinstance(params, Settings) else resolve(params)
    rec = recognizer or make_backend("recognizer", settings.recognizer_backend, settings.recognizer_params)
    seg = segmenter or make_backend("segmenter", settings.segmenter_backend, settings.segmenter_params)
    if threaded is None:
        mode = str(settings.node.get("recognizer.threaded", "auto")).lower()
        threaded = settings.recognizer_backend != "detections" if mode == "auto" else mode in ("true", "1", "yes")
    estimator = None
    if settings.lia.camera_motion:  # OpenCV global motion; the numpy-only core only receives the callable
        from aerotrack_ros.camera_motion import CameraMotionEstimator

        estimator = CameraMotionEstimator()
    engine = AeroTrackEngine(rec, seg, settings.engine, settings.recognizer, settings.lia, threaded=threaded,
                             motion_estimator=estimator)
    return Pipeline(settings, rec, seg, engine)
