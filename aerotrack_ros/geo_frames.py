"""Geo-referenced tracks in the frame path: pose input messages → :class:`~aerotrack_ros.geo.stage.GeoStage`,
its frames → ``~/tracks/geo`` (aerotrack_msgs/GeoTrackArray) and ``~/tracks/geojson`` (foxglove_msgs/GeoJSON).

No rclpy here (the node and replay both use it): inputs arrive as CDR bytes of their recorded / subscribed
type, outputs leave as rosbags objects serialised by the frame path. Off unless ``geo.fix_topic`` is set.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from aerotrack_ros.bag.names import (
    GEO_TRACK_TYPE,
    GEO_TRACKS_TYPE,
    GEOJSON_TYPE,
    IMU_TYPE,
    NAVSATFIX_TYPE,
    POSE_STAMPED_TYPE,
    QUATERNION_STAMPED_TYPE,
    RANGE_TYPE,
)
from aerotrack_ros.geo.config import GeoConfig
from aerotrack_ros.geo.stage import GeoFrame, GeoStage
from aerotrack_ros.geo_encode import geo_tracks_cdr, geojson_cdr, geojson_cdr_fast
from aerotrack_ros.overlay import id_colour

log = logging.getLogger("aerotrack_ros.geo")

GEO_OUTPUTS: dict[str, str] = {"tracks/geo": GEO_TRACKS_TYPE, "tracks/geojson": GEOJSON_TYPE}
# input kind → accepted message types (the first is what the node subscribes with when the graph says nothing)
INPUT_TYPES: dict[str, tuple[str, ...]] = {
    "fix": (NAVSATFIX_TYPE,),
    "attitude": (IMU_TYPE, POSE_STAMPED_TYPE),
    "gimbal": (QUATERNION_STAMPED_TYPE,),
    "range": (RANGE_TYPE,),
}


def geo_config(values: dict[str, Any]) -> GeoConfig:
    return GeoConfig.from_values(values)


def input_topics(cfg: GeoConfig) -> dict[str, str]:
    """Input kind → topic parameter value, for the inputs this configuration uses."""
    out = {"fix": cfg.fix_topic}
    if cfg.gimbal_topic:
        out["gimbal"] = cfg.gimbal_topic
    else:
        out["attitude"] = cfg.attitude_topic
    if cfg.range_topic:
        out["range"] = cfg.range_topic
    return out


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def sample_of(kind: str, msg: Any, msgtype: str) -> tuple[int, np.ndarray] | None:
    """(stamp ns, value) of one input message (module ``geo.poses`` value layouts); None when the message
    carries nothing usable (no fix, no orientation, range out of its limits); ValueError when malformed."""
    if kind == "fix":
        if int(msg.status.status) < 0:  # STATUS_NO_FIX
            return None
        vals = [float(msg.latitude), float(msg.longitude), float(msg.altitude)]
        if not all(math.isfinite(v) for v in vals) or abs(vals[0]) > 90 or abs(vals[1]) > 180:
            raise ValueError(f"NavSatFix position {vals} is not a position")
        c = np.asarray(msg.position_covariance, dtype=np.float64)
        cov = [c[0], c[1], c[4]] if int(msg.position_covariance_type) > 0 else [math.nan] * 3
        return _stamp(msg.header), np.array(vals + cov)
    if kind == "range":
        r = float(msg.range)
        if not math.isfinite(r) or r < float(msg.min_range) or r > float(msg.max_range):
            return None
        return _stamp(msg.header), np.array([r])
    if msgtype == IMU_TYPE:
        if float(msg.orientation_covariance[0]) == -1.0:  # REP-145: no orientation estimate
            return None
        q = msg.orientation
    elif msgtype == POSE_STAMPED_TYPE:
        q = msg.pose.orientation
    elif msgtype == QUATERNION_STAMPED_TYPE:
        q = msg.quaternion
    else:
        raise ValueError(f"{msgtype} is not a {kind} input (accepted: {', '.join(INPUT_TYPES[kind])})")
    v = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    n = float(np.linalg.norm(v))
    if not (math.isfinite(n) and abs(n - 1.0) < 0.1):
        raise ValueError(f"orientation quaternion {v.tolist()} is not normalised")
    return _stamp(msg.header), v


class GeoInputs:
    """Feeds raw input messages into a stage's pose buffers; bad ones are counted, never fatal."""

    def __init__(self, stage: GeoStage, store: Any) -> None:
        self.stage = stage
        self.store = store

    def add(self, kind: str, data: bytes, msgtype: str) -> bool:
        buf = getattr(self.stage.inputs, kind)
        try:
            msg = self.store.deserialize_cdr(bytes(data), msgtype)
            sample = sample_of(kind, msg, msgtype)
        except Exception as exc:  # noqa: BLE001 - a bad message is skipped and counted
            self.stage.count(f"bad_{kind}")
            log.debug("%s message skipped: %s", kind, exc)
            return False
        if sample is None:
            self.stage.count(f"unusable_{kind}")
            return False
        buf.add(*sample)
        self.stage.count(f"received_{kind}")
        return True


def build_stage(values: dict[str, Any]) -> GeoStage | None:
    """The geo stage of a stream from resolved parameter values, or None when geo output is off."""
    cfg = geo_config(values)
    return GeoStage(cfg) if cfg.enabled else None


def geo_tracks_msg(factory: Any, g: GeoFrame) -> object:
    t = factory.store.types
    track, arr = t[GEO_TRACK_TYPE], t[GEO_TRACKS_TYPE]
    cov = g.covariance.reshape(-1, 9)
    vel, ok, px = g.velocity.tolist(), g.velocity_valid.tolist(), g.pixel.tolist()
    tracks = [track(global_id=g.ids[k], label=g.labels[k], score=g.scores[k], latitude=lat, longitude=lon,
                    altitude=alt, position_covariance=cov[k], velocity_east=vel[k][0], velocity_north=vel[k][1],
                    velocity_valid=ok[k], u=px[k][0], v=px[k][1], range=rng)
              for k, (lat, lon, alt, rng) in enumerate(zip(g.lat.tolist(), g.lon.tolist(), g.alt.tolist(),
                                                             g.range_m.tolist(), strict=True))]
    p = g.pose
    return arr(header=factory.header(g.stamp, g.frame_id), frame_index=int(g.frame_index), camera_latitude=p.lat,
               camera_longitude=p.lon, camera_altitude=p.alt, height_above_ground=p.height,
               ground_altitude=p.ground_alt, tracks=tracks)


def geojson_text(g: GeoFrame) -> str:
    """A FeatureCollection (the text of :func:`geojson_message`)."""
    return geojson_message(g)[8:-1].decode()


def geojson_message(g: GeoFrame) -> bytes:
    """foxglove_msgs/GeoJSON (CDR) of :func:`geojson_reference`'s text: written directly by
    ``geo_encode.geojson_cdr_fast``, or from json.dumps where a number needs its other forms (the same bytes
    either way, tested)."""
    data = geojson_cdr_fast(g)
    return data if data is not None else geojson_cdr(geojson_reference(g))


def geojson_reference(g: GeoFrame) -> str:
    """A FeatureCollection: one Point per track ([lon, lat], GeoJSON order); properties ``id`` (global id),
    ``label``, ``score``, ``sigma_m`` (1-σ horizontal radius), ``speed_mps`` when known, ``name`` and a
    ``style`` colour (the id's colour in the overlay) for Foxglove's Map panel."""
    sigma = np.sqrt(np.maximum(0.0, (g.covariance[:, 0, 0] + g.covariance[:, 1, 1]) / 2)).round(2).tolist()
    speed = np.hypot(g.velocity[:, 0], g.velocity[:, 1]).round(2).tolist()
    ok = g.velocity_valid.tolist()
    feats = []
    for k, (lat, lon) in enumerate(zip(g.lat.round(8).tolist(), g.lon.round(8).tolist(), strict=True)):
        gid = g.ids[k]
        r, gr, b = id_colour(gid)
        props: dict[str, Any] = {"id": gid, "label": g.labels[k], "score": round(g.scores[k], 3),
                                 "name": f"#{gid} {g.labels[k]}", "sigma_m": sigma[k],
                                 "style": {"color": f"#{r:02x}{gr:02x}{b:02x}"}}
        if ok[k]:
            props["speed_mps"] = speed[k]
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
                      "properties": props})
    return json.dumps({"type": "FeatureCollection", "features": feats}, separators=(",", ":"))


def emit_geo(factory: Any, g: GeoFrame, emit: Callable[[str, bytes], None],
             wants: Callable[[str], bool]) -> None:
    """The frame's geo outputs that are consumed."""
    # written straight to CDR (geo_encode: the same bytes as serialising geo_tracks_msg / a GeoJSON message)
    if wants("tracks/geo"):
        emit("tracks/geo", geo_tracks_cdr(g))
    if wants("tracks/geojson"):
        emit("tracks/geojson", geojson_message(g))


MAX_HOLD_FRAMES = 64  # replay holds at most this many frames back waiting for their pose samples


class ReplayGeo:
    """Replay's geo inputs: the bag's pose topics feed the stage; each frame's pose is resolved once every
    sample within its stamp + tolerance has been read (so the result does not depend on threads)."""

    def __init__(self, stage: GeoStage, topics: dict[str, str], types: dict[str, str], store: Any) -> None:
        self.stage = stage
        self.by_topic = {t: k for k, t in topics.items()}
        self.types = types
        self.inputs = GeoInputs(stage, store)
        self.tol_ns = stage.inputs.tolerance_ns

    @classmethod
    def create(cls, values: dict[str, Any], bag_topics: dict[str, str], store: Any,
               resolve: Callable[[str], str]) -> ReplayGeo | None:
        """None when geo output is off; ValueError (one line) when a configured input is not in the bag."""
        stage = build_stage(values)
        if stage is None:
            return None
        topics = {k: resolve(t) for k, t in input_topics(stage.config).items()}
        for kind, topic in topics.items():
            if topic not in bag_topics:
                raise ValueError(f"geo {kind} topic {topic!r} is not in the bag (topics: {', '.join(bag_topics)})")
            if bag_topics[topic] not in INPUT_TYPES[kind]:
                raise ValueError(f"geo {kind} topic {topic!r} is recorded as {bag_topics[topic]}, not "
                                 f"{' or '.join(INPUT_TYPES[kind])}")
        return cls(stage, topics, {t: bag_topics[t] for t in topics.values()}, store)

    def feed(self, topic: str, data: bytes) -> bool:
        """Take the message if it is a geo input (True)."""
        kind = self.by_topic.get(topic)
        if kind is None:
            return False
        self.inputs.add(kind, data, self.types[topic])
        return True

    def ready(self, frame: Any, read_up_to_ns: int, held: int) -> bool:
        """Whether ``frame``'s pose can be resolved: the bag was read past its stamp + tolerance."""
        from aerotrack_ros.ros.msgtypes import cdr_stamp_ns

        stamp = cdr_stamp_ns(frame.data)
        return stamp is None or read_up_to_ns > stamp + self.tol_ns or held > MAX_HOLD_FRAMES

    def resolve(self, frame: Any) -> None:
        from aerotrack_ros.ros.msgtypes import cdr_stamp_ns

        stamp = cdr_stamp_ns(frame.data)
        if stamp is not None:
            frame.geo_pose = self.stage.pose_at(stamp)
