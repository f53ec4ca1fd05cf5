"""Geo-referenced tracks: image contact points → flat ground → WGS84 (ROS-free, numpy + OpenCV + pymap3d).

- ``rotations``: quaternions, roll/pitch/yaw, the camera optical frame (REP-103);
- ``camera``: the calibrated camera of a ``sensor_msgs/CameraInfo`` (undistortion by OpenCV);
- ``projection``: rays onto the ground plane, with the covariance from pixel, attitude and height error;
- ``wgs84``: local ENU ↔ WGS84 (pymap3d);
- ``poses``: timestamped pose samples matched to image stamps (interpolation within a tolerance);
- ``velocity``: per-track ground velocity from the track history;
- ``stage``: one frame's tracks → geo tracks (what the node and replay publish).
"""
