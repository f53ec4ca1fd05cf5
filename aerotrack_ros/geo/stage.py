"""One frame's tracks → geo tracks: contact points, ground projection, WGS84, velocity, covariance.

Used by the frame path (``aerotrack_ros/geo_frames.py``) of the node and of replay. A frame gets no geo
output — counted under its cause, never guessed — when its pose is stale or missing, the camera is
uncalibrated, or the height above ground is not positive.
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from .camera import CameraModel
from .config import GeoConfig
from .poses import GeoPose, PoseInputs, PoseUnavailable
from .projection import project_to_ground
from .rotations import R_BODY_OPTICAL
from .velocity import VelocityTracker
from .wgs84 import LocalFrame


@dataclass
class GeoTrack:
    """One visible track on the ground: WGS84 position, ENU covariance (3x3, m²), ENU velocity (m/s)."""

    global_id: int
    label: str
    score: float
    lat: float
    lon: float
    alt: float
    covariance: np.ndarray
    velocity: tuple[float, float]
    velocity_valid: bool
    pixel: tuple[float, float]
    range_m: float


@dataclass
class GeoFrame:
    stamp: int
    frame_id: str
    frame_index: int
    pose: GeoPose
    tracks: list[GeoTrack] = field(default_factory=list)


def contact_points(instances: Sequence[object], contact: str = "centroid") -> tuple[list[int], np.ndarray]:
    """(indices of the instances with a mask, N x 2 contact pixels): the mask centroid, or the box's
    bottom-centre (pixel centres at integer coordinates, as OpenCV and CameraInfo's K)."""
    idx: list[int] = []
    pts: list[tuple[float, float]] = []
    for i, inst in enumerate(instances):
        mask = inst.mask  # type: ignore[attr-defined]
        if not mask.area:
            continue
        if contact == "bottom_centre":
            x1, _, x2, y2 = inst.box  # type: ignore[attr-defined]
            pts.append(((x1 + x2 - 1) / 2, y2 - 0.5))
        else:
            m = cv2.moments(mask.crop.view(np.uint8), binaryImage=True)
            pts.append((mask.x0 + m["m10"] / m["m00"], mask.y0 + m["m01"] / m["m00"]))
        idx.append(i)
    return idx, np.array(pts, dtype=np.float64).reshape(-1, 2)


class GeoStage:
    """The geo state of one stream: its pose inputs, the track histories (velocity), the counts."""

    def __init__(self, config: GeoConfig) -> None:
        self.config = config
        self.inputs = PoseInputs(config.mount, config.ground_altitude, config.pose_tolerance_s,
                                 use_gimbal=bool(config.gimbal_topic), use_range=bool(config.range_topic))
        self.velocity = VelocityTracker(config.velocity_window_s)
        self.counts: Counter = Counter()
        self._ref: LocalFrame | None = None  # the stream's fixed ENU frame (velocities)
        self._camera: tuple[int, tuple[int, int], CameraModel] | None = None
        self._lock = threading.Lock()

    def camera(self, camera_info: object | None, image_size: tuple[int, int]) -> CameraModel:
        if camera_info is None:
            raise ValueError("no CameraInfo received (camera_info_topic)")
        cached = self._camera
        if cached is None or cached[0] != id(camera_info) or cached[1] != tuple(image_size):
            model = CameraModel.from_camera_info(camera_info, image_size)
            self._camera = cached = (id(camera_info), tuple(image_size), model)  # type: ignore[assignment]
        return cached[2]  # type: ignore[index]

    def pose_at(self, stamp_ns: int) -> GeoPose | PoseUnavailable:
        try:
            return self.inputs.pose_at(stamp_ns)
        except PoseUnavailable as exc:
            return exc

    def count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self.counts[key] += n

    def compute(self, result: object, camera_info: object | None, pose: GeoPose | PoseUnavailable | None = None
                ) -> GeoFrame | None:
        """The geo tracks of ``result`` (a FrameResult); ``pose`` resolved already (replay) or looked up now."""
        r = result
        if pose is None:
            pose = self.pose_at(r.stamp)  # type: ignore[attr-defined]
        if isinstance(pose, PoseUnavailable):
            self.count(f"skipped.{pose.cause}")
            return None
        try:
            cam = self.camera(camera_info, r.image_size)  # type: ignore[attr-defined]
        except ValueError:
            self.count("skipped.no_camera_info")
            return None
        cfg = self.config
        insts = r.instances  # type: ignore[attr-defined]
        idx, px = contact_points(insts, cfg.contact)
        out = GeoFrame(r.stamp, r.frame_id, r.frame_index, pose)  # type: ignore[attr-defined]
        ground = LocalFrame(pose.lat, pose.lon, pose.ground_alt)
        if self._ref is None:
            self._ref = ground
        gp = project_to_ground(cam, px, pose.r_enu_camera @ R_BODY_OPTICAL, pose.height, cfg.pixel_sigma_px,
                               math.radians(cfg.attitude_sigma_deg), cfg.height_sigma_m)
        ok = np.flatnonzero(gp.valid)
        above = len(idx) - len(ok)
        if above:
            self.count("tracks_above_horizon", above)
        lat, lon, alt = ground.to_geodetic(gp.en[ok, 0], gp.en[ok, 1])
        de, dn, _ = self._ref.to_enu(pose.lat, pose.lon, pose.ground_alt)
        ids = [int(insts[idx[j]].global_id) for j in ok]
        vel, vok = self.velocity.update(r.stamp / 1e9, ids, gp.en[ok] + [de, dn])  # type: ignore[attr-defined]
        cov = gp.cov[ok]
        if pose.fix_cov is not None:
            cov = cov + pose.fix_cov
        zz = cfg.height_sigma_m ** 2
        for k, j in enumerate(ok):
            inst = insts[idx[j]]
            c3 = np.zeros((3, 3))
            c3[:2, :2] = cov[k]
            c3[2, 2] = zz
            out.tracks.append(GeoTrack(
                int(inst.global_id), str(inst.label), float(inst.score), float(lat[k]), float(lon[k]), float(alt[k]),
                c3, (float(vel[k, 0]), float(vel[k, 1])) if vok[k] else (math.nan, math.nan), bool(vok[k]),
                (float(px[j, 0]), float(px[j, 1])), float(gp.range_m[j])))
        with self._lock:
            self.counts["frames"] += 1
            self.counts["tracks"] += len(out.tracks)
        return out

    def reset_stream(self) -> None:
        self.velocity.reset()
        self._ref = None

    def values(self) -> dict[str, object]:
        """Diagnostics: ``geo.frames`` (frames with geo output), ``geo.tracks``, ``geo.skipped.<cause>``."""
        with self._lock:
            return {f"geo.{k}": v for k, v in sorted(self.counts.items())}
