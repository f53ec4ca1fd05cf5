"""The ``geo.*`` parameters and their resolved form. Without ``geo.fix_topic`` geo output is off."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .rotations import rpy_matrix

CONTACTS = ("centroid", "bottom_centre")
# name → (default, meaning, lo, hi, choices): params.py turns them into its Param entries
GEO_PARAMS: dict[str, tuple[Any, str, float | None, float | None, tuple[str, ...]]] = {
    "geo.fix_topic": ("", ("sensor_msgs/NavSatFix of the vehicle (e.g. MAVROS global_position/global); "
                          "'' = no geo output"), None, None, ()),
    "geo.attitude_topic": ("", ("vehicle attitude in ENU: sensor_msgs/Imu or geometry_msgs/PoseStamped (e.g. MAVROS "
                               "imu/data or local_position/pose); composed with geo.mount_rpy"), None, None, ()),
    "geo.gimbal_topic": ("", ("geometry_msgs/QuaternionStamped: the camera body (x = optical axis, FLU) in ENU; "
                             "replaces attitude + mount ('' = none)"), None, None, ()),
    "geo.mount_rpy": ([0.0, 90.0, 0.0], ("camera body in the vehicle body (FLU), roll pitch yaw degrees; "
                                        "[0, 90, 0] = nadir"), None, None, ()),
    "geo.ground_altitude": (0.0, ("ground altitude in the fix's datum (WGS84 ellipsoid for NavSatFix), m; "
                                 "height above ground = fix altitude - this"), -1e4, 1e5, ()),
    "geo.range_topic": ("", "sensor_msgs/Range: height above ground directly (replaces geo.ground_altitude)",
                        None, None, ()),
    "geo.pose_tolerance_s": (0.2, ("a pose sample counts for an image only within this many seconds of its stamp; "
                                  "frames without one get no geo output (counted)"), 0.0, 60.0, ()),
    "geo.contact": ("centroid", ("ground contact point: mask centroid (vehicles from above) | bottom_centre of the "
                                "box (upright objects)"), None, None, CONTACTS),
    "geo.pixel_sigma_px": (2.0, "contact point standard error, px (covariance)", 0.0, 1e4, ()),
    "geo.attitude_sigma_deg": (1.0, "camera attitude standard error per axis, degrees (covariance)", 0.0, 90.0, ()),
    "geo.height_sigma_m": (0.5, "height above ground standard error, m (covariance)", 0.0, 1e4, ()),
    "geo.velocity_window_s": (1.0, "ground velocity: least-squares over this much track history, s", 0.05, 60.0, ()),
}


@dataclass(frozen=True)
class GeoConfig:
    fix_topic: str = ""
    attitude_topic: str = ""
    gimbal_topic: str = ""
    mount_rpy_deg: tuple[float, float, float] = (0.0, 90.0, 0.0)
    ground_altitude: float = 0.0
    range_topic: str = ""
    pose_tolerance_s: float = 0.2
    contact: str = "centroid"
    pixel_sigma_px: float = 2.0
    attitude_sigma_deg: float = 1.0
    height_sigma_m: float = 0.5
    velocity_window_s: float = 1.0

    @property
    def enabled(self) -> bool:
        return bool(self.fix_topic)

    @property
    def mount(self) -> np.ndarray:
        r, p, y = (math.radians(v) for v in self.mount_rpy_deg)
        return rpy_matrix(r, p, y)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> GeoConfig:
        """From resolved parameter values (``geo.*`` names); ValueError (one line) for an inconsistent set."""
        g = {k[4:]: v for k, v in values.items() if k.startswith("geo.")}
        rpy = g.get("mount_rpy", cls.mount_rpy_deg)
        try:
            rpy_t = tuple(float(v) for v in rpy)
        except (TypeError, ValueError):
            rpy_t = ()
        if len(rpy_t) != 3 or not all(math.isfinite(v) for v in rpy_t):
            raise ValueError(f"parameter geo.mount_rpy must be three numbers [roll, pitch, yaw] in degrees, got {rpy!r}")
        kw = {k: v for k, v in g.items() if k in cls.__dataclass_fields__ and k != "mount_rpy"}
        cfg = cls(mount_rpy_deg=rpy_t, **kw)  # type: ignore[arg-type]
        if cfg.contact not in CONTACTS:
            raise ValueError(f"parameter geo.contact must be one of {', '.join(CONTACTS)}, got {cfg.contact!r}")
        if cfg.enabled and not (cfg.attitude_topic or cfg.gimbal_topic):
            raise ValueError("geo.fix_topic is set but neither geo.attitude_topic nor geo.gimbal_topic: the camera "
                             "orientation is needed")
        return cfg
