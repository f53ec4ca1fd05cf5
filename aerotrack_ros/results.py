"""Tracks → YouTube-VIS results (format and score: docs/interfaces.md, docs/paper_fidelity.md)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TextIO

from aerotrack_ros import rle
from aerotrack_ros.core.types import FrameResult


@dataclass
class _Track:
    label: str
    scores: list[float] = field(default_factory=list)
    segs: dict[int, dict] = field(default_factory=dict)  # frame slot → RLE


class YtvisResults:
    """Accumulates per-frame instances of one video; ``to_json`` gives the results list.

    ``category_id`` is the 1-based position of the phrase in the query; phrases that a later query
    adds get the next positions. Frames that were dropped stay ``null`` in every track.
    """

    def __init__(self, phrases: list[str], video_id: int = 1) -> None:
        self.video_id = video_id
        self.phrases: list[str] = []
        self.add_phrases(phrases)
        self.frames = 0
        self._tracks: dict[tuple[int, str], _Track] = {}

    def add_phrases(self, phrases: list[str]) -> None:
        known = {p.lower() for p in self.phrases}
        self.phrases += [p for p in phrases if p.lower() not in known]

    def category_id(self, label: str) -> int:
        low = [p.lower() for p in self.phrases]
        if label.lower() not in low:
            self.phrases.append(label)
            low.append(label.lower())
        return low.index(label.lower()) + 1

    def add(self, slot: int, result: FrameResult | None, encoded: dict[int, dict] | None = None) -> None:
        """Record frame ``slot`` (input frame index); ``None`` for a dropped frame.

        ``encoded`` may carry already-computed RLEs by global id (the replay encodes once for both
        the message and the results).
        """
        self.frames = max(self.frames, slot + 1)
        if result is None:
            return
        for inst in result.instances:
            t = self._tracks.setdefault((inst.global_id, inst.label), _Track(inst.label))
            t.scores.append(float(inst.score))
            t.segs[slot] = encoded[inst.global_id] if encoded and inst.global_id in encoded else rle.encode(inst.mask)

    def entries(self) -> Iterator[dict]:
        """The results entries one track at a time (each holds its dense per-frame list only while yielded)."""
        for (gid, label), t in sorted(self._tracks.items()):
            valid = len(t.segs)
            conf = sum(t.scores) / len(t.scores) if t.scores else 1.0
            score = conf * math.sqrt(valid / self.frames) if self.frames else 0.0
            yield {
                "video_id": self.video_id,
                "category_id": self.category_id(label),
                "label": label,
                "track_id": gid,
                "score": round(min(1.0, max(0.0, score)), 6),
                "segmentations": [t.segs.get(i) for i in range(self.frames)],
            }

    def to_json(self) -> list[dict]:
        return list(self.entries())

    def write(self, fh: TextIO) -> int:
        """Stream the results JSON list to ``fh`` track by track (memory: one track's list at a time);
        the same text as ``json.dumps(self.to_json())``. Returns the number of tracks."""
        fh.write("[")
        n = 0
        for n, entry in enumerate(self.entries(), 1):
            fh.write(", " if n > 1 else "")
            fh.write(json.dumps(entry))
        fh.write("]")
        return n

    @property
    def tracks(self) -> int:
        return len(self._tracks)

    def track_lengths(self) -> list[int]:
        """Valid frames per track, ascending."""
        return sorted(len(t.segs) for t in self._tracks.values())
