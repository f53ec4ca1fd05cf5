"""``~/tracks/geo`` and ``~/tracks/geojson`` written straight to CDR bytes (the frame path's pattern of
``aerotrack_ros.msg_encode``): the same bytes as rosbags' serialisation of ``geo_frames.geo_tracks_msg``, and a
``foxglove_msgs/GeoJSON`` holding ``geo_frames.geojson_reference``'s document (json.dumps' text but for the
coordinates' spelling: 8 fixed decimals, the same numbers once parsed; tested, test_geo_encode).

The tracks of a GeoTrackArray are one numpy structured array (one row per track, its label in a slot as
long as the frame's longest) whose bytes, less each row's unused label slot and alignment padding, are the
CDR sequence. The GeoJSON text is one ``%`` format of the frame's numbers into a template of the frame's
tracks (kept while the ids, labels and scores repeat; json.dumps' string forms; sigma and speed as
``float.__repr__`` of the 2-decimal number, cached), not a document of dicts through ``json.dumps``."""

from __future__ import annotations

import json
import math
import struct
from functools import lru_cache

import numpy as np

from aerotrack_ros.geo.stage import GeoFrame
from aerotrack_ros.msg_encode import CDR_LE, Cdr
from aerotrack_ros.overlay import id_colour

_U32 = struct.Struct("<I")
_CDR_LE = np.frombuffer(CDR_LE, dtype=np.uint8)
_POSE = struct.Struct("<5d")  # camera_latitude, camera_longitude, camera_altitude, height_above_ground, ground_altitude


@lru_cache(maxsize=64)
def _track_dtype(slot: int, pad: int = 4) -> np.dtype:
    """A GeoTrack row with a ``slot``-byte label slot (label, NUL, padding to 4), ``pad`` padding bytes after
    the score (4 where the float64s would not start 8-aligned otherwise), and the fields from latitude on."""
    names = ["id", "len", "label", "score", "f8", "ok", "f4"]
    formats = ["<u4", "<u4", f"S{slot}", "<f4", ("<f8", 14), "u1", ("<f4", 3)]
    # id, len, label at 8, score, padding, 14 float64 (latitude … velocity_north), bool, 3 padding, u v range
    b = 12 + slot + pad
    offsets = [0, 4, 8, 8 + slot, b, b + 112, b + 116]
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": b + 128})


@lru_cache(maxsize=1024)
def _label_bytes(label: str) -> tuple[bytes, int]:
    """(UTF-8 bytes, CDR length with the NUL) of a label."""
    b = label.encode()
    return b, len(b) + 1


_LABELS: list[tuple] = [([], 0, None, None, None)]  # the last frame's labels and their layout (one tuple)


def _layout(labels: list[str], start: int) -> tuple:
    """(labels, start, label bytes, lengths, bytes to keep per row or None when every row keeps all of its
    bytes but the first's padding) of a frame's labels, the first row starting ``start`` past 8-alignment;
    the last frame's when its labels were the same."""
    last = _LABELS[0]
    if labels == last[0] and start == last[1]:
        return last
    raw, lens = zip(*map(_label_bytes, labels))
    lens_a = np.array(lens, np.int64)
    a = (lens_a + 3) & ~3  # each label's bytes with its NUL, padded to 4
    slot = int(a[0])
    # A row starts 8-aligned (the one before it ends so) but the first, which starts where the sequence
    # length left off: per row its label's bytes (not the rest of the slot), the score, the 4 padding bytes
    # where the score ends 4 past 8-alignment, the rest.
    if (a == slot).all():
        keep = None
    else:
        slot = int(a.max())
        col = np.arange(144 + slot)
        keep = (col < 8 + a[:, None]) | (col >= 8 + slot)
        row_start = np.zeros(len(a), np.int64)
        row_start[0] = start
        keep[:, 12 + slot:16 + slot] = ((row_start + 12 + a) % 8 == 4)[:, None]
    last = (list(labels), start, raw, lens_a, keep, slot)
    _LABELS[0] = last
    return last


def geo_tracks_cdr(g: GeoFrame) -> bytes:
    """aerotrack_msgs/GeoTrackArray of ``g``."""
    c = Cdr()
    c.header(g.stamp, g.frame_id)
    c.u32(int(g.frame_index))
    p = g.pose
    c.put(_POSE, float(p.lat), float(p.lon), float(p.alt), float(p.height), float(p.ground_alt), align=8)
    n = len(g.ids)
    c.u32(n)
    if not n:
        return c.bytes()
    start = (len(c.buf) - 4) % 8
    _, _, raw, lens, keep, slot = _layout(g.labels, start)
    score_end = 12 + slot
    pad = 4 if keep is not None or score_end % 8 == 4 else 0  # the rows after the first (8-aligned starts)
    rec = np.zeros(n, _track_dtype(slot, pad))
    rec["id"] = g.ids
    rec["len"] = lens
    rec["label"] = raw
    rec["score"] = g.scores
    f8 = rec["f8"]
    f8[:, 0], f8[:, 1], f8[:, 2] = g.lat, g.lon, g.alt
    f8[:, 3:12] = g.covariance.reshape(n, 9)
    f8[:, 12:] = g.velocity
    rec["ok"] = g.velocity_valid
    f4 = rec["f4"]
    f4[:, :2] = g.pixel
    f4[:, 2] = g.range_m
    if keep is not None:
        c.buf += rec.view(np.uint8).reshape(n, -1)[keep].tobytes()
        return c.bytes()
    # every label the same length: the rows after the first alike, the first with its own padding
    data = rec.tobytes()
    pad0 = 4 if (start + score_end) % 8 == 4 else 0
    if pad0 == pad:
        c.buf += data
    elif pad0:
        c.buf += data[:score_end]
        c.buf += bytes(4)
        c.buf += data[score_end:]
    else:
        c.buf += data[:score_end]
        c.buf += data[score_end + 4:]
    return c.bytes()


def _colour(gid: int) -> str:
    r, g, b = id_colour(gid)
    return f',"style":{{"color":"#{r:02x}{g:02x}{b:02x}"}}'


def _props(gid: int, label: str, score: float) -> str:
    """A track's text from the end of its coordinates to ``sigma_m``'s value (json.dumps' forms: the label
    escaped as it escapes)."""
    esc = json.dumps(label)[1:-1]  # JSON escapes character by character, so it concatenates
    return (f']}},"properties":{{"id":{gid},"label":"{esc}","score":{round(score, 3)!r},"name":"#{gid} {esc}",'
            '"sigma_m":')


_HEAD, _FEATURE = '{"type":"FeatureCollection","features":[', '{"type":"Feature","geometry":{"type":"Point","coordinates":['
# the writer's fixed texts one after the other, and their ends: head, feature start, separator, speed key,
# feature end, foot
_CONSTS_TEXT = (_HEAD, _FEATURE, ",", ',"speed_mps":', "}}", "]}")
_CONSTS = np.frombuffer("".join(_CONSTS_TEXT).encode(), dtype=np.uint8)
_CUT = np.cumsum([len(t) for t in _CONSTS_TEXT]).astype(np.int64)
_NUMBER_MAX = 16  # bytes of a written number at most (sign, 12 + 2 or 6 + 8 digits, point)
_PER_TRACK = len(_FEATURE) + 4 * _NUMBER_MAX + 1 + len(',"speed_mps":') + 2 + 1
_LAST: list[tuple] = [((), (), (), None)]  # the last frame's ids, labels, scores and their texts (one tuple:
# read and replaced whole, so threads never see a mix)


def _track_texts(g: GeoFrame) -> tuple[np.ndarray, np.ndarray] | None:
    """Per track its properties' text up to sigma_m and its colour's, as one byte array and their ends (the last
    frame's when its ids, labels and scores are the next one's, as they usually are); None when a score is not
    finite (json.dumps writes NaN: the reference then)."""
    last = _LAST[0]
    if g.ids != last[0] or g.labels != last[1] or g.scores != last[2]:
        texts = None
        if all(map(math.isfinite, g.scores)):
            parts = [t.encode() for pair in zip(map(_props, g.ids, g.labels, g.scores), map(_colour, g.ids),
                                                 strict=True) for t in pair]
            offs = np.zeros(len(parts) + 1, np.int64)
            np.cumsum([len(b) for b in parts], out=offs[1:])
            texts = (np.frombuffer(b"".join(parts), dtype=np.uint8), offs)
        last = (list(g.ids), list(g.labels), list(g.scores), texts)
        _LAST[0] = last
    return last[3]


def geojson_cdr_fast(g: GeoFrame) -> bytes | None:
    """foxglove_msgs/GeoJSON of ``geo_frames.geojson_reference(g)``'s text, byte for byte, written by one compiled
    loop (``geo.json_kernel``); None where json.dumps' text would differ (a number not finite, below 1e-4 or of
    too many digits: the caller then serialises the reference)."""
    from aerotrack_ros.geo import json_kernel  # numba: imported with the first geo frame, not at start-up

    texts = _track_texts(g) if g.ids else (np.zeros(0, np.uint8), np.zeros(1, np.int64))
    if texts is None:
        return None
    pieces, offs = texts
    n = len(g.ids)
    out = np.empty(8 + len(_CONSTS) + n * _PER_TRACK + len(pieces) + 1, np.uint8)
    end = json_kernel.write(_CONSTS, _CUT, pieces, offs, g.lon, g.lat, g.covariance, g.velocity, g.velocity_valid,
                            out[8:])
    if end < 0:
        return None
    out[:4] = _CDR_LE  # the encapsulation header, the string's length with its NUL, the text, the NUL
    out[4:8] = np.array([end + 1], "<u4").view(np.uint8)
    out[8 + end] = 0
    return out[:9 + end].tobytes()


def geojson_cdr(text: str) -> bytes:
    """foxglove_msgs/GeoJSON (one string field) holding ``text``: the encapsulation header, the length (with
    the NUL), the UTF-8 bytes, the NUL — one copy of the text's bytes."""
    b = text.encode()
    return b"".join((CDR_LE, _U32.pack(len(b) + 1), b, b"\x00"))
