"""``~/tracks/geo`` and ``~/tracks/geojson`` written straight to CDR bytes (the frame path's pattern of
``aerotrack_ros.msg_encode``): the same bytes as rosbags' serialisation of ``geo_frames.geo_tracks_msg`` and of
a ``foxglove_msgs/GeoJSON`` holding ``geo_frames.geojson_text`` (tested byte for byte, test_geo_encode).

Per track the float64 block (latitude … velocity_north) comes from one N x 14 array; the GeoJSON text is
formatted directly (``json.dumps``' own number and string forms), not through a document of dicts.
"""

from __future__ import annotations

import json
import struct
from functools import lru_cache

import numpy as np

from aerotrack_ros.geo.stage import GeoFrame
from aerotrack_ros.msg_encode import Cdr
from aerotrack_ros.overlay import id_colour

_HEAD = struct.Struct("<5d")  # camera_latitude, camera_longitude, camera_altitude, height_above_ground, ground_altitude
_F32 = struct.Struct("<f")
_TAIL = struct.Struct("<B3x3f")  # velocity_valid, padding, u, v, range (the bool follows 14 float64: 8-aligned)
_ROW = 14 * 8  # latitude, longitude, altitude, position_covariance[9], velocity_east, velocity_north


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
    rows = np.empty((n, 14), "<f8")
    rows[:, 0], rows[:, 1], rows[:, 2] = g.lat, g.lon, g.alt
    rows[:, 3:12] = g.covariance.reshape(n, 9)
    rows[:, 12:] = g.velocity
    block = rows.tobytes()
    ok, px, rng = g.velocity_valid.tolist(), g.pixel.tolist(), g.range_m.tolist()
    buf = c.buf
    for k in range(n):
        c.u32(int(g.ids[k]))
        c.string(g.labels[k])
        c.put(_F32, float(g.scores[k]))
        c.align(8)
        buf += block[k * _ROW:(k + 1) * _ROW]
        buf += _TAIL.pack(bool(ok[k]), px[k][0], px[k][1], rng[k])
    return c.bytes()


@lru_cache(maxsize=4096)
def _colour(gid: int) -> str:
    r, g, b = id_colour(gid)
    return f"#{r:02x}{g:02x}{b:02x}"


@lru_cache(maxsize=1024)
def _escaped(label: str) -> str:
    """``json.dumps(label)`` without its quotes (JSON escapes character by character, so it concatenates)."""
    return json.dumps(label)[1:-1]


def geojson_fast(g: GeoFrame) -> str | None:
    """``geo_frames.geojson_text(g)``, character for character, formatted directly; None when a number is
    not finite (json.dumps writes NaN / Infinity: the caller then uses the reference)."""
    sigma = np.sqrt(np.maximum(0.0, (g.covariance[:, 0, 0] + g.covariance[:, 1, 1]) / 2)).round(2)
    speed = np.hypot(g.velocity[:, 0], g.velocity[:, 1]).round(2)
    lat, lon = g.lat.round(8), g.lon.round(8)
    ok = g.velocity_valid.tolist()
    scores = [round(s, 3) for s in g.scores]
    if not (np.isfinite(sigma).all() and np.isfinite(lat).all() and np.isfinite(lon).all()
            and np.isfinite(speed[g.velocity_valid]).all() and np.isfinite(scores).all()):
        return None
    r = float.__repr__
    feats = []
    for k, (la, lo, sg, sp) in enumerate(zip(lat.tolist(), lon.tolist(), sigma.tolist(), speed.tolist(),
                                             strict=True)):
        gid, esc = int(g.ids[k]), _escaped(g.labels[k])
        tail = f',"speed_mps":{r(sp)}}}}}' if ok[k] else "}}"
        feats.append(f'{{"type":"Feature","geometry":{{"type":"Point","coordinates":[{r(lo)},{r(la)}]}},'
                     f'"properties":{{"id":{gid},"label":"{esc}","score":{r(scores[k])},"name":"#{gid} {esc}",'
                     f'"sigma_m":{r(sg)},"style":{{"color":"{_colour(gid)}"}}{tail}')
    return '{"type":"FeatureCollection","features":[' + ",".join(feats) + "]}"


def geojson_cdr(text: str) -> bytes:
    """foxglove_msgs/GeoJSON (one string field) holding ``text``."""
    c = Cdr()
    c.string(text)
    return c.bytes()
