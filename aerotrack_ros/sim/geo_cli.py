"""``aerotrack-generate-bag`` options of the camera geometry (sim/geo_camera.py)."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from .config import ScenarioConfig
from .geo_camera import GeoCamera

_FLOATS = {"altitude": "altitude", "heading": "heading_deg", "pitch": "pitch_deg", "focal": "focal_px",
           "speed": "speed_mps", "attitude_noise": "attitude_noise_deg", "turn": "yaw_deg"}


def add_geo_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("camera geometry (presets geo_nadir / geo_oblique have one; any of these adds one): "
                             "records NavSatFix, Imu, gimbal QuaternionStamped, CameraInfo and the objects' "
                             "ground positions in the GT")
    g.add_argument("--geo-origin", metavar="LAT,LON,ALT", help="WGS84 of the world's centre (ALT: ground, ellipsoid m)")
    g.add_argument("--altitude", type=float, help="camera height above ground, m (default 100)")
    g.add_argument("--heading", type=float, help="compass heading of flight and view, degrees")
    g.add_argument("--pitch", type=float, help="camera angle off nadir, degrees (0 = nadir, 30 = oblique)")
    g.add_argument("--focal", type=float, help="focal length, px (default altitude x ppm)")
    g.add_argument("--speed", type=float, help="flight speed, m/s (default 3)")
    g.add_argument("--turn", type=float, help="heading change over the clip, degrees")
    g.add_argument("--attitude-noise", type=float, help="recorded attitude noise, degrees per axis (default 0)")
    g.add_argument("--fix-gap", metavar="A:B", help="no NavSatFix for frames A..B-1 (a GPS outage)")


def geo_changes(args: argparse.Namespace, cfg: ScenarioConfig) -> dict[str, Any]:
    """ScenarioConfig changes for the given options ({} when none is given)."""
    changes: dict[str, Any] = {}
    for opt, fld in _FLOATS.items():
        if getattr(args, opt) is not None:
            changes[fld] = float(getattr(args, opt))
    if args.geo_origin:
        try:
            lat, lon, alt = (float(v) for v in args.geo_origin.split(","))
        except ValueError:
            raise ValueError(f"--geo-origin must be LAT,LON,ALT, got {args.geo_origin!r}") from None
        changes.update(lat=lat, lon=lon, ground_alt=alt)
    if args.fix_gap:
        try:
            a, b = (int(v) for v in args.fix_gap.split(":"))
        except ValueError:
            raise ValueError(f"--fix-gap must be A:B (frames), got {args.fix_gap!r}") from None
        changes["fix_gap"] = (a, b)
    if not changes:
        return {}
    cam = dataclasses.replace(cfg.geo or GeoCamera(seed=cfg.seed), **changes).validate()
    return {"geo": cam, "tilt_deg": cam.pitch_deg}
