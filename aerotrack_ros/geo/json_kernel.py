"""``~/tracks/geojson``'s text written by one compiled loop (numba) into a byte buffer: the frame's cached
per-track texts (id, label, score, colour) and its numbers, in json.dumps' own forms.

Why written here: formatting the frame's ~240 numbers with Python's ``repr`` / ``%`` costs ~0.3 µs each,
most of issue 24's 0.5 ms budget for a frame's geo output. The numbers are the reference's
(``geo_frames.geojson_reference``): lon / lat rounded to 8 decimals and sigma / speed to 2 as numpy rounds
(``rint(v · 10^d) / 10^d``), written from the integer q = rint(|v| · 10^d) as digits with the trailing
zeros dropped (one decimal kept). That is ``float.__repr__``'s text of the rounded number (json.dumps'):
a decimal of at most 15 significant digits is the shortest text of its nearest double, and no shorter
decimal shares that double. Where that does not hold — a value below 1e-4 (repr's exponent form), too
many digits, or not finite — the writer returns -1 and the caller uses json.dumps (test_geo_encode).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _number(out: np.ndarray, pos: int, v: float, decimals: int, limit: float) -> int:
    """Write ``v`` rounded to ``decimals`` (repr's text) at ``pos``; the end, or -1 where repr's text differs
    (not finite, 0 < |rounded| < 1e-4, |v| >= ``limit``)."""
    if not math.isfinite(v):
        return -1
    a = abs(v)
    if a >= limit:
        return -1
    scale = 10.0 ** decimals
    q = np.int64(np.rint(a * scale))
    if q != 0 and q < 10.0 ** (decimals - 4):  # below 1e-4: repr writes an exponent
        return -1
    if math.copysign(1.0, v) < 0:  # -0.0 too, as repr
        out[pos] = 45  # "-"
        pos += 1
    p = np.int64(scale)
    ip, fp = q // p, q % p
    start = pos  # the integer part's digits, most significant first
    while True:
        out[pos] = 48 + ip % 10
        pos += 1
        ip //= 10
        if ip == 0:
            break
    end = pos - 1
    while start < end:
        out[start], out[end] = out[end], out[start]
        start += 1
        end -= 1
    out[pos] = 46  # "."
    pos += 1
    digits = decimals
    while digits > 1 and fp % 10 == 0:  # trailing zeros dropped, one decimal kept
        fp //= 10
        digits -= 1
    for k in range(digits - 1, -1, -1):
        out[pos + k] = 48 + fp % 10
        fp //= 10
    return pos + digits


@njit(cache=True)
def _copy(out: np.ndarray, pos: int, src: np.ndarray, a: int, b: int) -> int:
    for k in range(a, b):
        out[pos] = src[k]
        pos += 1
    return pos


@njit(cache=True)
def write(consts: np.ndarray, cut: np.ndarray, pieces: np.ndarray, offs: np.ndarray, lon: np.ndarray,
          lat: np.ndarray, cov: np.ndarray, vel: np.ndarray, ok: np.ndarray, out: np.ndarray) -> int:
    """The FeatureCollection into ``out`` (bytes); its length, or -1 (then json.dumps). ``consts`` holds the
    fixed texts, ``cut`` their ends (head, feature start, separator, speed key, feature end, foot);
    track i's properties text is ``pieces[offs[2i]:offs[2i+1]]``, its colour's ``pieces[offs[2i+1]:offs[2i+2]]``."""
    pos = _copy(out, 0, consts, 0, cut[0])
    for i in range(lon.shape[0]):
        if i:
            pos = _copy(out, pos, consts, cut[1], cut[2])
        pos = _copy(out, pos, consts, cut[0], cut[1])
        pos = _number(out, pos, lon[i], 8, 1e6)
        if pos < 0:
            return -1
        out[pos] = 44  # ","
        pos = _number(out, pos + 1, lat[i], 8, 1e6)
        if pos < 0:
            return -1
        pos = _copy(out, pos, pieces, offs[2 * i], offs[2 * i + 1])
        pos = _number(out, pos, math.sqrt(max(0.0, (cov[i, 0, 0] + cov[i, 1, 1]) / 2)), 2, 1e12)
        if pos < 0:
            return -1
        pos = _copy(out, pos, pieces, offs[2 * i + 1], offs[2 * i + 2])
        if ok[i]:
            pos = _copy(out, pos, consts, cut[2], cut[3])
            pos = _number(out, pos, math.hypot(vel[i, 0], vel[i, 1]), 2, 1e12)
            if pos < 0:
                return -1
        pos = _copy(out, pos, consts, cut[3], cut[4])
    return _copy(out, pos, consts, cut[4], cut[5])
