"""Tracks → YouTube-VIS results (format and score: docs/interfaces.md, docs/paper_fidelity.md).

Memory stays flat on long streams: each instance's RLE is appended to a temporary spill file as it
comes, as a record that links back to the track's previous record; a track keeps only its last
record's offset, its record count and a running score sum. The JSON is written track by track from
the spill (walking each chain once), so no tracks x frames table is ever built in memory.
"""

from __future__ import annotations

import json
import math
import struct
import tempfile
from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from typing import BinaryIO, TextIO

from aerotrack_ros import rle
from aerotrack_ros.core.types import FrameResult

_REC = struct.Struct("<qqi")  # spill record header: previous record of the track (-1), frame slot, JSON length


@dataclass
class _Track:
    label: str
    score_sum: float = 0.0  # over the scored records (a Recognizer confidence)
    n_scored: int = 0
    n: int = 0  # records (valid frames)
    last: int = -1  # spill offset of the track's newest record
    last_slot: int = -1  # frame slot of that record (a slot is recorded once per track)


class YtvisResults:
    """Accumulates per-frame instances of one video; ``write`` streams the results list, ``to_json`` returns it.

    ``category_id`` is the 1-based position of the phrase in the query; phrases that a later query
    adds get the next positions. Frames that were dropped stay ``null`` in every track.
    """

    def __init__(self, phrases: list[str], video_id: int = 1) -> None:
        self.video_id = video_id
        self.phrases: list[str] = []
        self.add_phrases(phrases)
        self.frames = 0
        self._tracks: dict[tuple[int, str], _Track] = {}
        self._spill: BinaryIO = tempfile.TemporaryFile()  # noqa: SIM115 - lives as long as the results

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

        ``encoded`` may carry already-computed RLEs by global id (replay encodes once for both the
        message and the results).
        """
        self.frames = max(self.frames, slot + 1)
        if result is None:
            return
        for inst in result.instances:
            t = self._tracks.setdefault((inst.global_id, inst.label), _Track(inst.label))
            if slot <= t.last_slot:  # frames come in order; a repeated slot keeps its first record
                continue
            if inst.scored:
                t.score_sum += float(inst.score)
                t.n_scored += 1
            t.n += 1
            seg = encoded[inst.global_id] if encoded and inst.global_id in encoded else rle.encode(inst.mask)
            data = json.dumps(seg).encode()
            off = self._spill.seek(0, 2)
            self._spill.write(_REC.pack(t.last, slot, len(data)) + data)
            t.last, t.last_slot = off, slot

    def _segments_json(self, t: _Track) -> Iterator[str]:
        """The track's per-frame JSON texts ("null" where absent) in frame order, read back from the spill."""
        chain = array("q")  # the track's record offsets, newest first (8 bytes each, for this track only)
        off = t.last
        while off >= 0:
            chain.append(off)
            self._spill.seek(off)
            off = _REC.unpack(self._spill.read(_REC.size))[0]
        nxt = 0
        for off in reversed(chain):
            self._spill.seek(off)
            _, slot, n = _REC.unpack(self._spill.read(_REC.size))
            yield from ("null" for _ in range(slot - nxt))
            yield self._spill.read(n).decode()
            nxt = slot + 1
        yield from ("null" for _ in range(self.frames - nxt))

    def _head(self, gid: int, label: str, t: _Track) -> dict:
        # as released (ytvis_utils): mean Recognizer confidence x sqrt(coverage); a track without any (SAM3's
        # own objects, Native SAM3) scores its coverage alone, valid frames / video frames
        coverage = t.n / self.frames if self.frames else 0.0
        score = t.score_sum / t.n_scored * math.sqrt(coverage) if t.n_scored else coverage
        return {"video_id": self.video_id, "category_id": self.category_id(label), "label": label,
                "track_id": gid, "score": round(min(1.0, max(0.0, score)), 6)}

    def entries(self) -> Iterator[dict]:
        """The results entries one track at a time (each holds its dense per-frame list only while yielded)."""
        for (gid, label), t in sorted(self._tracks.items()):
            yield {**self._head(gid, label, t),
                   "segmentations": [json.loads(s) for s in self._segments_json(t)]}

    def to_json(self) -> list[dict]:
        return list(self.entries())

    def write(self, fh: TextIO) -> int:
        """Stream the results JSON list to ``fh`` track by track, straight from the spill (memory: one
        track's texts at a time); the same text as ``json.dumps(self.to_json())``. Returns the track count."""
        fh.write("[")
        for n, ((gid, label), t) in enumerate(sorted(self._tracks.items()), 1):
            head = json.dumps({**self._head(gid, label, t), "segmentations": []})
            fh.write((", " if n > 1 else "") + head[:-2])  # up to and with the list's "["
            fh.writelines(", " + text if k else text for k, text in enumerate(self._segments_json(t)))
            fh.write("]}")
        fh.write("]")
        return len(self._tracks)

    @property
    def tracks(self) -> int:
        return len(self._tracks)

    def track_lengths(self) -> list[int]:
        """Valid frames per track, ascending."""
        return sorted(t.n for t in self._tracks.values())
