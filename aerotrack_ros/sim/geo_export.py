"""The recorded truth of a geo scene: NavSatFix, vehicle attitude (Imu), gimbal orientation
(QuaternionStamped), a downward rangefinder (Range), CameraInfo, and each visible object's exact ground
position for the GT.

Timing: attitude and gimbal at each image stamp, the fix half a frame after it (so a frame's position
is interpolated between two fixes, as a live GPS never lands on the image stamps), the CameraInfo once.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..bag.names import CAMERA_INFO_TYPE, IMU_TYPE, NAVSATFIX_TYPE, QUATERNION_STAMPED_TYPE, RANGE_TYPE
from .config import ScenarioConfig
from .generator import SimFrame

FIX_TOPIC = "/mavros/global_position/global"
IMU_TOPIC = "/mavros/imu/data"
GIMBAL_TOPIC = "/gimbal/camera_orientation"
CAMERA_INFO_TOPIC = "/camera/camera_info"
RANGE_TOPIC = "/mavros/rangefinder/rangefinder"


class GeoRecorder:
    """Writes the geo topics of ``scenario`` (which has a ``geo`` camera) into the open bag ``writer``."""

    def __init__(self, writer: Any, scenario: ScenarioConfig, frame_id: str = "camera") -> None:
        assert scenario.geo is not None
        self.w, self.cfg, self.cam = writer, scenario, scenario.geo
        self.ts = writer.typestore
        self.frame_id = frame_id
        self.world_wh = (int(scenario.width * scenario.world_scale), int(scenario.height * scenario.world_scale))
        self.duration = max(1, scenario.frames - 1) / scenario.fps
        self.rng = np.random.default_rng([self.cam.seed, scenario.seed, 0x6E0])
        for topic, msgtype in ((FIX_TOPIC, NAVSATFIX_TYPE), (IMU_TOPIC, IMU_TYPE), (GIMBAL_TOPIC, QUATERNION_STAMPED_TYPE),
                               (CAMERA_INFO_TOPIC, CAMERA_INFO_TYPE), (RANGE_TOPIC, RANGE_TYPE)):
            writer.add_topic(topic, msgtype)
        self._camera_info_written = False

    def _header(self, stamp_ns: int, frame_id: str) -> object:
        t = self.ts.types
        return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000,
                                                                             nanosec=stamp_ns % 1_000_000_000),
                                        frame_id=frame_id)

    def _quat(self, q: np.ndarray) -> object:
        return self.ts.types["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def camera_info(self, stamp_ns: int) -> object:
        c = self.cfg
        k = self.cam.k_matrix(c.ppm, c.width, c.height)
        p = np.zeros((3, 4))
        p[:, :3] = k
        t = self.ts.types
        return t[CAMERA_INFO_TYPE](
            header=self._header(stamp_ns, self.frame_id), height=c.height, width=c.width, distortion_model="plumb_bob",
            d=np.zeros(5), k=k.reshape(9), r=np.eye(3).reshape(9), p=p.reshape(12), binning_x=0, binning_y=0,
            roi=t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))

    def frame(self, f: SimFrame) -> None:
        """The pose messages belonging to frame ``f``."""
        t = self.ts.types
        if not self._camera_info_written:
            self.w.write(CAMERA_INFO_TOPIC, f.stamp_ns, self.camera_info(f.stamp_ns))
            self._camera_info_written = True
        cam, tt = self.cam, (f.stamp_ns - self.cfg.start_ns) / 1e9
        u = min(1.0, tt / self.duration)
        noise = cam.noisy(np.eye(3), self.rng)  # one draw per frame: attitude and gimbal agree
        rv, rc = noise @ cam.vehicle_rotation(u), noise @ cam.camera_rotation(u)
        var = math.radians(cam.attitude_noise_deg) ** 2
        none = np.zeros(9)
        none[0] = -1.0  # REP-145: not provided
        self.w.write(IMU_TOPIC, f.stamp_ns, t[IMU_TYPE](
            header=self._header(f.stamp_ns, "base_link"), orientation=self._quat(cam.quaternion(rv)),
            orientation_covariance=np.diag([var] * 3).reshape(9),
            angular_velocity=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0), angular_velocity_covariance=none,
            linear_acceleration=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            linear_acceleration_covariance=none.copy()))
        self.w.write(GIMBAL_TOPIC, f.stamp_ns, t[QUATERNION_STAMPED_TYPE](
            header=self._header(f.stamp_ns, "base_link"), quaternion=self._quat(cam.quaternion(rc))))
        self.w.write(RANGE_TOPIC, f.stamp_ns, t[RANGE_TYPE](  # a downward rangefinder over the flat ground
            header=self._header(f.stamp_ns, "rangefinder"), radiation_type=1, field_of_view=0.05, min_range=0.2,
            max_range=1000.0, range=float(cam.altitude), variance=0.0))
        a, b = cam.fix_gap
        if not a <= f.index < b:
            fix_ns = f.stamp_ns + round(0.5e9 / self.cfg.fps)
            pos = cam.position((fix_ns - self.cfg.start_ns) / 1e9, self.duration, u)
            lat, lon, alt = cam.enu_to_geodetic(pos[:2], pos[2])
            self.w.write(FIX_TOPIC, fix_ns, t[NAVSATFIX_TYPE](
                header=self._header(fix_ns, "base_link"), status=t["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
                latitude=float(lat[0]), longitude=float(lon[0]), altitude=float(alt[0]),
                position_covariance=np.zeros(9), position_covariance_type=0))

    def ground_truth(self, f: SimFrame) -> dict[int, list[float]]:
        """Track id → [lat, lon] of its footprint centre on the ground (WGS84 degrees)."""
        ids = [o.track_id for o in f.objects if o.track_id in f.ground_px]
        if not ids:
            return {}
        en = self.cam.world_to_enu(np.array([f.ground_px[i] for i in ids]), self.world_wh, self.cfg.ppm)
        lat, lon, _ = self.cam.enu_to_geodetic(en)
        return {i: [round(float(a), 9), round(float(b), 9)] for i, a, b in zip(ids, lat, lon, strict=True)}

    def info(self) -> dict[str, Any]:
        """The GT's ``info.geo``: how the truth was recorded (and the parameters that match it)."""
        c, cam = self.cfg, self.cam
        return {"origin": [cam.lat, cam.lon, cam.ground_alt], "altitude_m": cam.altitude, "heading_deg": cam.heading_deg,
                "pitch_deg": cam.pitch_deg, "focal_px": cam.focal(c.ppm), "speed_mps": cam.speed_mps,
                "attitude_noise_deg": cam.attitude_noise_deg, "fix_gap": list(cam.fix_gap),
                "topics": {"fix": FIX_TOPIC, "attitude": IMU_TOPIC, "gimbal": GIMBAL_TOPIC, "camera_info": CAMERA_INFO_TOPIC,
                           "range": RANGE_TOPIC},
                "params": {"geo.fix_topic": FIX_TOPIC, "geo.attitude_topic": IMU_TOPIC,
                           "geo.mount_rpy": list(cam.mount_rpy), "geo.ground_altitude": cam.ground_alt,
                           "camera_info_topic": CAMERA_INFO_TOPIC},
                "note": "annotations[].ground_positions: [lat, lon] of each object's footprint centre per frame"}
