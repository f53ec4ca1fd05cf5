"""Recognizer ``detections``: boxes from an external detector the drone already runs (CONTRACTS §1).

Detections arrive per image stamp (a topic, or a bag); ``detect`` returns those of the keyframe's
stamp whose label matches a query phrase (case-insensitive), labelled with the phrase as given. A
numeric class id is first turned into a name (a received ``vision_msgs/LabelInfo``, else
``class_names``), and ``label_aliases`` maps other labels to a phrase (``backends/labels.py``); the
detections matching no phrase are counted (``unmatched_detections``).
A detector that re-stamps its output (its own clock, a resampled camera) is matched with
``stamp_tolerance_s``: the stored stamp nearest the image's, if within the tolerance (0 = exact).
Detections are expected in stamp order (one detector): once detections stamped beyond the
tolerance window have arrived, the keyframe's can no longer come and ``detect`` stops waiting.
"""

from __future__ import annotations

import bisect
import logging
import threading
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aerotrack_ros.backends.labels import LabelMatcher, label_info_map, parse_aliases, parse_class_names
from aerotrack_ros.core.fields import check_fields, spec
from aerotrack_ros.core.types import Detection

log = logging.getLogger(__name__)


@dataclass
class DetectionsRecognizerConfig:
    """``recognizer.*`` parameters of the ``detections`` backend."""

    detections_topic: str = "detections"  # relative: resolves in the node's namespace
    wait_s: float = spec(0.5, lo=0.0)  # how long detect() waits for the keyframe's detections (live node)
    max_stamps: int = spec(512, lo=1)  # stamps kept; older ones are evicted (memory stays bounded)
    stamp_tolerance_s: float = spec(0.0, lo=0.0)  # detections stamped within this of the image match it (0 = exact)
    class_names: list[str] = field(default_factory=list)  # class id i (0-based) → class_names[i]
    label_info_topic: str = ""  # vision_msgs/LabelInfo (transient-local; wins over class_names); '' = none
    label_aliases: str = ""  # "car:vehicle, truck:vehicle": detector label → query phrase

    def __post_init__(self) -> None:
        self.class_names = parse_class_names(self.class_names)
        parse_aliases(self.label_aliases)  # a bad entry is refused here, naming the parameter
        check_fields(self, "recognizer.")

    @property
    def tolerance_ns(self) -> int:
        return round(self.stamp_tolerance_s * 1e9)


def nearest_stamp(stamps: Iterable[int], stamp: int, tolerance_ns: int) -> int | None:
    """The stamp of ``stamps`` nearest ``stamp`` if within ``tolerance_ns`` (ties: the earlier), else None."""
    best: int | None = None
    for s in stamps:
        d = abs(s - stamp)
        if d <= tolerance_ns and (best is None or d < abs(best - stamp) or (d == abs(best - stamp) and s < best)):
            best = s
    return best


def matched_stamps(stamps: Iterable[int], targets: Iterable[int], tolerance_ns: int) -> set[int]:
    """The ``stamps`` that have a ``targets`` stamp within ``tolerance_ns`` (exact when 0)."""
    ordered = sorted(set(targets))
    out = set()
    for s in stamps:
        i = bisect.bisect_left(ordered, s)
        if nearest_stamp(ordered[max(0, i - 1):i + 1], s, max(0, tolerance_ns)) is not None:
            out.add(s)
    return out


class DetectionsRecognizer:
    """Matches externally computed detections to the query phrases, looked up by image stamp."""

    Config = DetectionsRecognizerConfig

    def __init__(self, config: DetectionsRecognizerConfig | None = None) -> None:
        self.config = config or DetectionsRecognizerConfig()
        self._store: OrderedDict[int, list[Detection]] = OrderedDict()
        self._sorted: list[int] = []  # the stored stamps, sorted (nearest-stamp look-up)
        self._latest: int | None = None  # the stamp added last (a looped source restarts it)
        self._looked_up: int | None = None  # the image stamp detect() was asked for last
        self._cond = threading.Condition()
        self.missing_stamps = 0  # keyframes for which no detections arrived
        self.labels = LabelMatcher(self.config.class_names, self.config.label_aliases)

    @property
    def unmatched_detections(self) -> int:
        """Detections of the keyframes so far whose label matched no query phrase (/diagnostics)."""
        return self.labels.unmatched

    def set_label_info(self, msg: Any) -> None:
        """A ``vision_msgs/LabelInfo`` message (or a {class id: name} mapping): its names win over class_names."""
        self.labels.set_label_info(msg if isinstance(msg, dict) else label_info_map(msg))

    def add(self, stamp: int, detections: Sequence[Detection]) -> None:
        """Store the detections computed on the image stamped ``stamp`` (ns); thread-safe."""
        stamp = int(stamp)
        with self._cond:
            if stamp not in self._store:
                bisect.insort(self._sorted, stamp)
            self._store[stamp] = list(detections)
            self._store.move_to_end(stamp)
            while len(self._store) > self.config.max_stamps:
                self._evict()
            self._latest = stamp
            self._cond.notify_all()

    def _evict(self) -> None:
        """Caller holds the lock: drop one stamp. Once an image was looked up: those older than it first
        (images come in stamp order: they will not match again), oldest first; then the one furthest ahead.
        So a flood of detections whose stamps match no image (far past or future) cannot push out the ones
        the next images need."""
        if self._looked_up is None:  # no image asked for yet: the earliest added
            old = next(iter(self._store))
        else:
            floor = self._looked_up - self.config.tolerance_ns
            old = self._sorted[0] if self._sorted[0] < floor else self._sorted[-1]
        del self._store[old]
        del self._sorted[bisect.bisect_left(self._sorted, old)]

    def _lookup(self, stamp: int) -> int | None:
        """Caller holds the lock: the stored stamp matching ``stamp``, or None."""
        if stamp in self._store:
            return stamp
        tol = self.config.tolerance_ns
        if tol <= 0:
            return None
        i = bisect.bisect_left(self._sorted, stamp)
        return nearest_stamp(self._sorted[max(0, i - 1):i + 1], stamp, tol)

    def decided(self, stamp: int) -> bool:
        """True when ``detect(…, stamp)`` would answer without waiting: the stamp's detections are in,
        or a later stamp beyond the tolerance has arrived (so they will not come)."""
        with self._cond:
            return self._decided(int(stamp))

    def _decided(self, stamp: int) -> bool:
        return self._lookup(stamp) is not None or (
            self._latest is not None and self._latest > stamp + self.config.tolerance_ns)

    def matched_stamp(self, stamp: int) -> int | None:
        """The stored detection stamp that an image stamped ``stamp`` would use, or None."""
        with self._cond:
            return self._lookup(int(stamp))

    def detect(self, image: np.ndarray, phrases: Sequence[str], stamp: int) -> list[Detection]:
        if not phrases:
            raise ValueError("no query phrases to match detections against")
        stamp = int(stamp)
        with self._cond:
            if not self._decided(stamp) and self.config.wait_s > 0:
                self._cond.wait_for(lambda: self._decided(stamp), timeout=self.config.wait_s)
            key = self._lookup(stamp)
            dets = self._store.get(key) if key is not None else None
            self._looked_up = stamp
        if dets is None:
            self.missing_stamps += 1
            log.debug("no detections for stamp %d", stamp)
            return []
        self.labels.configure(self.config.class_names, self.config.label_aliases)  # runtime changes (node)
        by_phrase = {p.lower(): p for p in phrases}
        out, unmatched = [], []
        for d in dets:
            phrase = self.labels.phrase(d.label, by_phrase)
            if phrase is not None:
                out.append(Detection(d.box, phrase, d.score))
            else:
                unmatched.append(self.labels.name(d.label))
        self.labels.count_unmatched(unmatched, phrases)
        return out
