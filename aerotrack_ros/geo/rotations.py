"""Rotations: quaternions (x, y, z, w), roll/pitch/yaw (ROS fixed-axis XYZ), the optical frame.

Frames (REP-103 / REP-105): the world is ENU (x east, y north, z up); a vehicle or camera *body* is
FLU (x forward, y left, z up); the camera *optical* frame is x right, y down, z forward (image axes).
A camera body's x axis is its optical axis.
"""

from __future__ import annotations

import math

import numpy as np

# Columns: the optical frame's axes in the camera body frame (x_opt = -y_body, y_opt = -z_body, z_opt = x_body).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), radians (tf2's setRPY): a body rotated by these angles."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of quaternion ``q`` = (x, y, z, w) (normalised here; ValueError for a zero one)."""
    x, y, z, w = map(float, q)
    n = x * x + y * y + z * z + w * w
    if not n > 1e-12 or not math.isfinite(n):
        raise ValueError(f"quaternion {tuple(q)} is not a rotation (norm {math.sqrt(max(n, 0.0)):.3g})")
    s = 2.0 / n
    return np.array([[1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
                     [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
                     [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)]])


def matrix_quat(r: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w), w >= 0, of rotation matrix ``r``."""
    m = np.asarray(r, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + m[i, i] - m[j, j] - m[k, k]))
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    out = np.array(q)
    return -out if out[3] < 0 else out


def slerp_floats(q0: object, q1: object, t: float) -> tuple[float, float, float, float]:
    """:func:`slerp` as a tuple of floats (4 floats: plain Python is faster than numpy)."""
    ax, ay, az, aw = map(float, q0)  # type: ignore[call-overload]
    bx, by, bz, bw = map(float, q1)  # type: ignore[call-overload]
    na, nb = math.sqrt(ax * ax + ay * ay + az * az + aw * aw), math.sqrt(bx * bx + by * by + bz * bz + bw * bw)
    ax, ay, az, aw = ax / na, ay / na, az / na, aw / na
    bx, by, bz, bw = bx / nb, by / nb, bz / nb, bw / nb
    d = ax * bx + ay * by + az * bz + aw * bw
    if d < 0:  # the shortest way
        bx, by, bz, bw, d = -bx, -by, -bz, -bw, -d
    if d > 0.9995:  # nearly the same: linear, normalised
        x, y, z, w = ax + t * (bx - ax), ay + t * (by - ay), az + t * (bz - az), aw + t * (bw - aw)
        n = math.sqrt(x * x + y * y + z * z + w * w)
        return x / n, y / n, z / n, w / n
    th = math.acos(min(1.0, d))
    wa, wb = math.sin((1 - t) * th) / math.sin(th), math.sin(t * th) / math.sin(th)
    return wa * ax + wb * bx, wa * ay + wb * by, wa * az + wb * bz, wa * aw + wb * bw


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation from ``q0`` (t = 0) to ``q1`` (t = 1), shortest way, normalised."""
    return np.array(slerp_floats(q0, q1, t))


def small_rotation(axis_angle: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    v = np.asarray(axis_angle, dtype=np.float64)
    th = float(np.linalg.norm(v))
    if th < 1e-15:
        return np.eye(3)
    k = v / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * (kx @ kx)
