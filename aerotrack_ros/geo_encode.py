"""``~/tracks/geo`` and ``~/tracks/geojson`` written straight to CDR bytes (the frame path's pattern of
``aerotrack_ros.msg_encode``): the same bytes as rosbags' serialisation of ``geo_frames.geo_tracks_msg`` and of
a ``foxglove_msgs/GeoJSON`` holding ``geo_frames.geojson_reference`` (tested byte for byte, test_geo_encode).

The tracks of a GeoTrackArray are one numpy structured array (one row per track, its label in a slot as
long as the frame's longest) whose bytes, less each row's unused label slot and alignment padding, are the
CDR sequence. The GeoJSON text is one ``%`` format of the frame's numbers (``json.dumps``' own number and
string forms: ``float.__repr__``, cached for the 2- and 3-decimal ones and for each track's id / label /
score / colour), not a document of dicts through ``json.dumps``.
"""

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
_HEAD = struct.Struct("<5d")  # camera_latitude, camera_longitude, camera_altitude, height_above_ground, ground_altitude
CACHE_MAX = 8192  # entries per text cache (cleared when full: a long stream's many tracks / values)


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
    c.put(_HEAD, float(p.lat), float(p.lon), float(p.alt), float(p.height), float(p.ground_alt), align=8)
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


_LAST: list[tuple] = [((), (), (), [], [])]  # the last frame's ids, labels, scores and their texts (one tuple:
# read and replaced whole, so threads never see a mix)


def _track_texts(g: GeoFrame) -> tuple[list[str], list[str]]:
    """Per track its properties' text up to sigma_m and its colour's (the last frame's when its ids, labels and
    scores are the next one's, as they usually are)."""
    last = _LAST[0]
    if g.ids != last[0] or g.labels != last[1] or g.scores != last[2]:
        last = (list(g.ids), list(g.labels), list(g.scores), list(map(_props, g.ids, g.labels, g.scores)),
                list(map(_colour, g.ids)))
        _LAST[0] = last
    return last[3], last[4]


_SIGMA: dict[float, str] = {}  # a 2-decimal number's json text (they repeat), for speed with its key
_SPEED: dict[float, str] = {}


def _numbers(values: list[float], cache: dict[float, str], prefix: str = "") -> list[str]:
    """``prefix + repr(value)`` of each value, through ``cache`` (rounded values repeat)."""
    out = list(map(cache.get, values))
    if None in out:
        if len(cache) >= CACHE_MAX:
            cache.clear()
        for k, v in enumerate(values):
            if out[k] is None:
                out[k] = cache[v] = prefix + repr(v)
    return out  # type: ignore[return-value]


def _rounded_texts(values: np.ndarray) -> list[str]:
    """``repr`` (json.dumps' form) of each of ``values``, numbers rounded to 8 decimals (``ndarray.round(8)``),
    in half the time of ``repr`` (shortest round-trip digits: ~0.3 µs a number) where 1 <= |v| < 1e7 for all:
    there the double nearest to a number of 8 decimals has that number's digits as its shortest repr (they
    are <= 15 significant digits, and two such numbers never share a double), which ``%.8f`` writes with
    trailing zeros — dropped here (one digit kept after the point, as repr keeps it). Other values
    (and NaN) through ``repr``."""
    vals = values.tolist()
    a = np.abs(values)
    if not (a.min(initial=1.0) >= 1.0 and a.max(initial=0.0) < 1e7):
        return list(map(float.__repr__, vals))
    texts = (("%.8f " * len(vals)) % tuple(vals)).split()
    return [t if t[-1] != "0" else _strip_zeros(t) for t in texts]  # ~1 in 10 ends in 0


def _strip_zeros(text: str) -> str:
    text = text.rstrip("0")
    return text + "0" if text[-1] == "." else text


_FEATURE = '{"type":"Feature","geometry":{"type":"Point","coordinates":['


def geojson_fast(g: GeoFrame) -> str | None:
    """``geo_frames.geojson_reference(g)``, character for character, formatted directly; None when a number is
    not finite (json.dumps writes NaN / Infinity: the caller then uses the reference)."""
    n = len(g.ids)
    cov = g.covariance
    sigma = np.sqrt(np.maximum(0.0, (cov[:, 0, 0] + cov[:, 1, 1]) / 2)).round(2)
    speed = np.hypot(g.velocity[:, 0], g.velocity[:, 1]).round(2)
    ok = g.velocity_valid
    all_ok = bool(ok.all())
    lonlat = np.array((g.lon, g.lat)).round(8)  # rows lon, lat
    speed_sum = speed.sum() if all_ok else speed.sum(where=ok)
    if not (math.isfinite(float(sigma.sum() + lonlat.sum() + speed_sum)) and math.isfinite(sum(g.scores))):
        return None  # a sum overflowing to inf also lands here: the reference, the same text
    if not n:
        return '{"type":"FeatureCollection","features":[]}'
    props, colours = _track_texts(g)
    # per feature: its start, lon, ",", lat, properties to sigma_m, sigma, colour, speed (or ""); the next
    # feature's start closes it
    parts = ["}}," + _FEATURE] * (8 * n)
    parts[0] = '{"type":"FeatureCollection","features":[' + _FEATURE
    coords = _rounded_texts(lonlat.ravel())
    parts[1::8], parts[2::8], parts[3::8] = coords[:n], [","] * n, coords[n:]
    parts[4::8] = props
    parts[5::8] = _numbers(sigma.tolist(), _SIGMA)
    parts[6::8] = colours
    if all_ok:
        parts[7::8] = _numbers(speed.tolist(), _SPEED, ',"speed_mps":')
    else:
        parts[7::8] = [""] * n
        for k, text in zip(np.flatnonzero(ok).tolist(), _numbers(speed[ok].tolist(), _SPEED, ',"speed_mps":'),
                           strict=True):
            parts[8 * k + 7] = text
    parts.append("}}]}")
    return "".join(parts)


def geojson_cdr(text: str) -> bytes:
    """foxglove_msgs/GeoJSON (one string field) holding ``text``: the encapsulation header, the length (with
    the NUL), the UTF-8 bytes, the NUL — one copy of the text's bytes."""
    b = text.encode()
    return b"".join((CDR_LE, _U32.pack(len(b) + 1), b, b"\x00"))
