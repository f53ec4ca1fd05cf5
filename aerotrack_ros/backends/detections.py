"""Recognizer ``detections``: boxes from an external detector the drone already runs (CONTRACTS §1).

Detections arrive per image stamp (a topic, or a bag); ``detect`` returns those of the keyframe's
stamp whose label equals a query phrase (case-insensitive), labelled with the phrase as given.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aerotrack_ros.core.types import Detection

log = logging.getLogger(__name__)


@dataclass
class DetectionsRecognizerConfig:
    """``recognizer.*`` parameters of the ``detections`` backend."""

    detections_topic: str = "detections"  # relative: resolves in the node's namespace
    wait_s: float = 0.5  # how long detect() waits for the keyframe's detections to arrive (live node)
    max_stamps: int = 512  # stamps kept; older ones are evicted (memory stays bounded)

    def __post_init__(self) -> None:
        if not (self.wait_s >= 0):
            raise ValueError(f"recognizer.wait_s must be >= 0, got {self.wait_s!r}")
        if self.max_stamps < 1:
            raise ValueError(f"recognizer.max_stamps must be >= 1, got {self.max_stamps!r}")


class DetectionsRecognizer:
    """Matches externally computed detections to the query phrases, looked up by image stamp."""

    Config = DetectionsRecognizerConfig

    def __init__(self, config: DetectionsRecognizerConfig | None = None) -> None:
        self.config = config or DetectionsRecognizerConfig()
        self._store: OrderedDict[int, list[Detection]] = OrderedDict()
        self._cond = threading.Condition()
        self.missing_stamps = 0  # keyframes for which no detections arrived

    def add(self, stamp: int, detections: Sequence[Detection]) -> None:
        """Store the detections computed on the image stamped ``stamp`` (ns); thread-safe."""
        with self._cond:
            self._store[int(stamp)] = list(detections)
            self._store.move_to_end(int(stamp))
            while len(self._store) > self.config.max_stamps:
                self._store.popitem(last=False)
            self._cond.notify_all()

    def detect(self, image: np.ndarray, phrases: Sequence[str], stamp: int) -> list[Detection]:
        if not phrases:
            raise ValueError("no query phrases to match detections against")
        with self._cond:
            if stamp not in self._store and self.config.wait_s > 0:
                self._cond.wait_for(lambda: stamp in self._store, timeout=self.config.wait_s)
            dets = self._store.get(int(stamp))
        if dets is None:
            self.missing_stamps += 1
            log.debug("no detections for stamp %d", stamp)
            return []
        by_label = {p.lower(): p for p in phrases}
        out = []
        for d in dets:
            phrase = by_label.get(d.label.strip().lower())
            if phrase is not None:
                out.append(Detection(d.box, phrase, d.score))
        return out
