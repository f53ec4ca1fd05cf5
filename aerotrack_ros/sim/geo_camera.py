"""A real camera over the generated world: GPS origin, altitude, heading, pitch, intrinsics — the
image is then the exact pinhole view of the flat ground, so the recorded NavSatFix / attitude / CameraInfo
and each object's ground position are the truth the geo outputs are measured against.

World pixels (x right, y down, ``ppm`` per metre) ↔ ENU metres: the world's centre is the ENU origin at
(``lat``, ``lon``, ``ground_alt``), east = +x, north = -y. The camera flies along ``heading_deg``
(compass: 0 north, 90 east) at ``speed_mps``; its view centre crosses the world's centre mid-clip. It
looks ``pitch_deg`` off nadir towards its heading (0 = nadir); the vehicle is level, the camera is
mounted with ``mount_rpy = [0, 90 - pitch_deg, 0]`` (roll, pitch, yaw degrees; FLU) — the recorded
gimbal orientation equals attitude ∘ mount.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from ..geo.rotations import R_BODY_OPTICAL, matrix_quat, rpy_matrix, small_rotation


@dataclass(frozen=True)
class GeoCamera:
    lat: float = 47.397742  # WGS84 degrees of the world's centre
    lon: float = 8.545594
    ground_alt: float = 488.0  # ground altitude, metres above the WGS84 ellipsoid (NavSatFix's datum)
    altitude: float = 100.0  # above ground, m
    heading_deg: float = 0.0
    pitch_deg: float = 0.0  # off nadir
    focal_px: float = 0.0  # 0 = altitude * ppm (the world's resolution straight below)
    speed_mps: float = 3.0
    yaw_deg: float = 0.0  # extra heading change over the clip (slow turn)
    attitude_noise_deg: float = 0.0  # recorded attitude = truth rotated by N(0, σ) about each axis, per message
    fix_gap: tuple[int, int] = (0, 0)  # frames [a, b) recorded without NavSatFix messages (outage)
    seed: int = 0

    def validate(self) -> GeoCamera:
        if not (abs(self.lat) <= 89 and abs(self.lon) <= 180):
            raise ValueError(f"geo origin {self.lat}, {self.lon} is not a latitude, longitude")
        if not 5 <= self.altitude <= 5000:
            raise ValueError(f"camera altitude must be within 5..5000 m, got {self.altitude}")
        if not 0 <= self.pitch_deg <= 60:
            raise ValueError(f"camera pitch (off nadir) must be within 0..60 degrees, got {self.pitch_deg}")
        if self.focal_px < 0 or self.attitude_noise_deg < 0 or self.speed_mps < 0:
            raise ValueError("focal length, attitude noise and speed must be >= 0")
        return self

    # -- the camera at time t ---------------------------------------------------------------------------
    def focal(self, ppm: float) -> float:
        return self.focal_px or self.altitude * ppm

    def k_matrix(self, ppm: float, width: int, height: int) -> np.ndarray:
        f = self.focal(ppm)
        return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])

    def heading_at(self, u: float) -> float:
        """Compass heading (deg) at clip fraction ``u`` in [0, 1]."""
        return self.heading_deg + self.yaw_deg * (u - 0.5)

    def vehicle_rotation(self, u: float) -> np.ndarray:
        """Vehicle body (FLU, level) in ENU: ENU yaw = 90° - compass heading."""
        return rpy_matrix(0.0, 0.0, math.radians(90.0 - self.heading_at(u)))

    @property
    def mount_rpy(self) -> tuple[float, float, float]:
        return (0.0, 90.0 - self.pitch_deg, 0.0)

    def camera_rotation(self, u: float) -> np.ndarray:
        """Camera body (FLU, x = optical axis) in ENU."""
        return self.vehicle_rotation(u) @ rpy_matrix(*(math.radians(v) for v in self.mount_rpy))

    def position(self, t: float, duration: float, u: float) -> np.ndarray:
        """Camera ENU position (m) at time ``t`` s of a clip of ``duration`` s (clip fraction ``u``)."""
        h = math.radians(self.heading_at(u))
        fwd = np.array([math.sin(h), math.cos(h)])
        centre = fwd * self.speed_mps * (t - duration / 2)
        nadir = centre - fwd * self.altitude * math.tan(math.radians(self.pitch_deg))
        return np.array([nadir[0], nadir[1], self.altitude])

    def homography(self, t: float, duration: float, u: float, world_wh: tuple[int, int], ppm: float,
                   size_wh: tuple[int, int]) -> np.ndarray:
        """3x3 world px → image px of the exact pinhole view at time ``t``."""
        ww, hw = world_wh
        c = self.position(t, duration, u)
        r_opt = self.camera_rotation(u) @ R_BODY_OPTICAL
        hm = self.k_matrix(ppm, *size_wh) @ r_opt.T @ np.array([[1.0, 0, -c[0]], [0, 1.0, -c[1]], [0, 0, -c[2]]])
        s = np.array([[1 / ppm, 0, -ww / (2 * ppm)], [0, -1 / ppm, hw / (2 * ppm)], [0, 0, 1.0]])
        out = hm @ s
        return out / out[2, 2]

    # -- truth ------------------------------------------------------------------------------------
    def world_to_enu(self, xy: np.ndarray, world_wh: tuple[int, int], ppm: float) -> np.ndarray:
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([(p[:, 0] - world_wh[0] / 2) / ppm, -(p[:, 1] - world_wh[1] / 2) / ppm])

    def enu_to_geodetic(self, en: np.ndarray, up: np.ndarray | float = 0.0) -> tuple[np.ndarray, ...]:
        en = np.asarray(en, dtype=np.float64).reshape(-1, 2)
        u = np.broadcast_to(np.asarray(up, dtype=np.float64), (len(en),))
        return pymap3d.enu2geodetic(en[:, 0], en[:, 1], u, self.lat, self.lon, self.ground_alt)

    def noisy(self, r: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``r`` as the recorded attitude: rotated by N(0, attitude_noise_deg) about each ENU axis."""
        if self.attitude_noise_deg <= 0:
            return r
        return small_rotation(rng.normal(0.0, math.radians(self.attitude_noise_deg), 3)) @ r

    @staticmethod
    def quaternion(r: np.ndarray) -> np.ndarray:
        return matrix_quat(r)


GEO_PRESETS: dict[str, GeoCamera] = {
    "nadir": GeoCamera(),
    "oblique": GeoCamera(pitch_deg=30.0, heading_deg=30.0),
}
