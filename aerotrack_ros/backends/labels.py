"""Detector labels → query phrases for the ``detections`` Recognizer (CONTRACTS §9).

Standard detectors (isaac_ros_yolov8, yolo_ros, ...) publish ``vision_msgs/Detection2DArray`` with
``class_id`` = the class index as a string ("2"). A label becomes a phrase in three steps:

1. a numeric id is turned into a class name: ``vision_msgs/LabelInfo`` (received on
   ``recognizer.label_info_topic``) wins, then ``recognizer.class_names`` (0-based list, index → name);
   any other label is kept as it is;
2. the name (or the raw label) matches a query phrase when equal, case-insensitively;
3. else ``recognizer.label_aliases`` (``"car:vehicle, truck:vehicle"``) maps it to a phrase.

What matches no phrase is counted (``unmatched_detections`` on /diagnostics) and named in a throttled
WARN that says which parameter would map it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

log = logging.getLogger(__name__)

WARN_PERIOD_S = 10.0


def parse_class_names(value: Any) -> list[str]:
    """``recognizer.class_names``: a list of strings (a comma-separated string is accepted too)."""
    if isinstance(value, str):
        return [p.strip() for p in value.split(",")] if value.strip() else []
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"recognizer.class_names must be a list of strings (index = class id), got {value!r}")
    return [v.strip() for v in value]


def parse_aliases(value: Any) -> dict[str, str]:
    """``recognizer.label_aliases``: ``"car:vehicle, truck:vehicle"`` (or a list of ``label:phrase``) →
    {label (lower case): phrase (lower case)}."""
    items = value.split(",") if isinstance(value, str) else value
    if not isinstance(items, (list, tuple)):
        raise ValueError(f"recognizer.label_aliases must look like 'car:vehicle, truck:vehicle', got {value!r}")
    out: dict[str, str] = {}
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f"recognizer.label_aliases entries must be strings 'label:phrase', got {item!r}")
        if not item.strip():
            continue
        label, sep, phrase = item.rpartition(":")
        if not sep or not label.strip() or not phrase.strip():
            raise ValueError(f"recognizer.label_aliases entry {item.strip()!r} must look like label:phrase "
                             "(e.g. 'car:vehicle, truck:vehicle')")
        out[label.strip().lower()] = phrase.strip().lower()
    return out


def label_info_map(msg: Any) -> dict[str, str]:
    """A ``vision_msgs/LabelInfo`` message (rclpy or rosbags) → {class id as text: class name}."""
    return {str(int(c.class_id)): str(c.class_name) for c in msg.class_map}


def _id_key(label: str) -> str:
    """A numeric label in canonical form ("02" → "2"); others unchanged."""
    return str(int(label)) if label.isdigit() else label


class LabelMatcher:
    """Maps detector labels to query phrases and keeps the books on those that match none (thread-safe)."""

    def __init__(self, class_names: Sequence[str] = (), aliases: str = "") -> None:
        self._key: tuple = ()
        self._label_info: dict[str, str] = {}
        self.configure(class_names, aliases)
        self._lock = threading.Lock()
        self.unmatched = 0  # detections whose label matched no phrase
        self._seen: Counter[str] = Counter()  # their labels since the last WARN
        self._last_warn = -1e9
        self.warn: Callable[[str], None] = log.warning  # the node routes it to its ROS logger

    def configure(self, class_names: Sequence[str], aliases: str) -> None:
        """``recognizer.class_names`` and ``recognizer.label_aliases`` (again at run time: rebuilt when changed)."""
        key = (tuple(class_names), aliases)
        if key != self._key:
            self._class_names = {str(i): n for i, n in enumerate(class_names) if n}
            self._aliases = parse_aliases(aliases)
            self._key = key

    def set_label_info(self, names: Mapping[str, str]) -> None:
        """The class map of a received LabelInfo (wins over ``class_names``)."""
        with self._lock:
            self._label_info = {_id_key(str(k)): str(v) for k, v in names.items()}

    def name(self, label: str) -> str:
        label = label.strip()
        key = _id_key(label)
        with self._lock:
            return self._label_info.get(key) or self._class_names.get(key) or label

    def phrase(self, label: str, by_phrase: Mapping[str, str]) -> str | None:
        """The query phrase (as given) that ``label`` matches, or None; ``by_phrase``: lower case → phrase."""
        raw = label.strip()
        name = self.name(raw)
        for cand in (name.lower(), self._aliases.get(name.lower()), self._aliases.get(raw.lower())):
            if cand is not None and cand in by_phrase:
                return by_phrase[cand]
        return None

    def count_unmatched(self, labels: Iterable[str], phrases: Sequence[str]) -> None:
        """Count detections dropped for their ``labels`` (after the class-name map); WARN, throttled."""
        labels = list(labels)
        if not labels:
            return
        self.unmatched += len(labels)
        self._seen.update(labels)
        now = time.monotonic()
        if now - self._last_warn < WARN_PERIOD_S:
            return
        self._last_warn = now
        seen, self._seen = self._seen, Counter()
        self.warn(self._warning(seen, phrases))

    def _warning(self, seen: Counter[str], phrases: Sequence[str]) -> str:
        shown = ", ".join(f"{lab!r} x{n}" for lab, n in seen.most_common(8))
        if any(_id_key(lab).isdigit() for lab in seen):  # ids that no class-name map turned into names
            how = ("numeric class ids need a class-name map: set recognizer.class_names (0-based list, e.g. the "
                   "COCO names) or recognizer.label_info_topic (vision_msgs/LabelInfo); then ")
        else:
            how = ""
        return (f"{sum(seen.values())} detection(s) matched no query phrase ({', '.join(phrases)}); labels seen "
                f"(after the class-name map): {shown}; {how}map a label to a phrase with recognizer.label_aliases "
                "(e.g. 'car:vehicle, truck:vehicle') or add it to the query")
