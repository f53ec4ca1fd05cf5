"""Timestamped pose samples (fix, attitude, gimbal, range) matched to image stamps.

One rule for every input: for an image stamp t, the samples just before and just after t count only
when they lie within ``tolerance`` of t. Both → interpolated (linear; quaternions by slerp); one →
that one; none → no pose: ``stale`` when the input has samples (all too far from t), ``missing`` when it
has none. The result depends only on the samples within ``t ± tolerance``, so a replay that has read
that far gets the same answer however the reading and the processing interleave.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .rotations import quat_matrix, slerp_floats

MAX_SAMPLES = 4096


class PoseUnavailable(Exception):
    """No pose for an image stamp; ``cause`` is ``stale_pose`` or ``missing_pose``, ``input`` which one."""

    def __init__(self, cause: str, input_name: str, detail: str) -> None:
        super().__init__(f"{input_name}: {detail}")
        self.cause = cause
        self.input = input_name


def _lerp(a: tuple[float, ...], b: tuple[float, ...], t: float) -> tuple[float, ...]:
    return tuple([x + (y - x) * t for x, y in zip(a, b, strict=True)])  # a few floats: plain Python is cheaper


class SampleBuffer:
    """Samples (stamp ns, value vector: a tuple of floats) of one input, kept sorted by stamp (thread-safe)."""

    def __init__(self, name: str, interpolate: Callable[[tuple, tuple, float], tuple] = _lerp,
                 max_samples: int = MAX_SAMPLES) -> None:
        self.name = name
        self.interpolate = interpolate
        self.max_samples = max_samples
        self._t: list[int] = []
        self._v: list[tuple[float, ...]] = []
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._t)

    def add(self, stamp_ns: int, value: np.ndarray) -> None:
        v = tuple(np.asarray(value, dtype=np.float64).ravel().tolist())
        with self._lock:
            if not self._t or stamp_ns > self._t[-1]:
                self._t.append(stamp_ns)
                self._v.append(v)
            else:
                i = bisect.bisect_left(self._t, stamp_ns)
                if i < len(self._t) and self._t[i] == stamp_ns:
                    self._v[i] = v
                else:
                    self._t.insert(i, stamp_ns)
                    self._v.insert(i, v)
            if len(self._t) > self.max_samples:
                del self._t[: len(self._t) - self.max_samples]
                del self._v[: len(self._v) - self.max_samples]

    def clear(self) -> None:
        with self._lock:
            self._t.clear()
            self._v.clear()

    def at(self, stamp_ns: int, tolerance_ns: int) -> tuple[float, ...]:
        """The value at ``stamp_ns`` (module rule); :class:`PoseUnavailable` when there is none."""
        with self._lock:
            if not self._t:
                raise PoseUnavailable("missing_pose", self.name, "no message received")
            i = bisect.bisect_right(self._t, stamp_ns)
            before = i - 1 if i > 0 and stamp_ns - self._t[i - 1] <= tolerance_ns else None
            after = i if i < len(self._t) and self._t[i] - stamp_ns <= tolerance_ns else None
            if before is not None and self._t[before] == stamp_ns:
                return self._v[before]
            if before is not None and after is not None:
                t0, t1 = self._t[before], self._t[after]
                return self.interpolate(self._v[before], self._v[after], (stamp_ns - t0) / (t1 - t0))
            if before is not None or after is not None:
                return self._v[before if before is not None else after]  # type: ignore[index]
            near = min(abs(self._t[j] - stamp_ns) for j in (i - 1, i) if 0 <= j < len(self._t))
            raise PoseUnavailable("stale_pose", self.name,
                                  f"nearest message {near / 1e9:.3f} s from the image (tolerance "
                                  f"{tolerance_ns / 1e9:.3f} s)")


@dataclass(frozen=True)
class GeoPose:
    """The camera at one image stamp: position (WGS84 lat/lon deg, ellipsoid alt m), the camera body's
    orientation in ENU (3x3, body FLU: x = optical axis), height above the ground (m), the ground's
    altitude, and the fix's horizontal covariance (east/north m², None when unknown)."""

    lat: float
    lon: float
    alt: float
    r_enu_camera: np.ndarray
    height: float
    ground_alt: float
    fix_cov: np.ndarray | None = None


class PoseInputs:
    """The pose inputs of one stream and how they combine into a :class:`GeoPose`.

    ``fix`` values: (lat, lon, alt, cov_ee, cov_en, cov_nn) — cov NaN when unknown; ``attitude``
    (vehicle body in ENU) and ``gimbal`` (camera body in ENU): quaternions (x, y, z, w); ``range``:
    height above ground (m). With ``use_gimbal`` the gimbal's orientation is the camera's, else the
    attitude composed with ``mount`` (camera body in vehicle body); with ``use_range`` the height is
    the range, else the fix altitude minus ``ground_altitude``.
    """

    def __init__(self, mount: np.ndarray, ground_altitude: float, tolerance_s: float, use_gimbal: bool = False,
                 use_range: bool = False) -> None:
        self.mount = np.asarray(mount, dtype=np.float64)
        self.ground_altitude = float(ground_altitude)
        self.tolerance_ns = round(float(tolerance_s) * 1e9)
        self.use_gimbal = use_gimbal
        self.use_range = use_range
        self.fix = SampleBuffer("fix")
        self.attitude = SampleBuffer("attitude", slerp_floats)
        self.gimbal = SampleBuffer("gimbal", slerp_floats)
        self.range = SampleBuffer("range")

    def pose_at(self, stamp_ns: int) -> GeoPose:
        """The camera's pose at ``stamp_ns``; :class:`PoseUnavailable` when an input has none."""
        tol = self.tolerance_ns
        fix = self.fix.at(stamp_ns, tol)
        if self.use_gimbal:
            r = quat_matrix(self.gimbal.at(stamp_ns, tol))
        else:
            r = quat_matrix(self.attitude.at(stamp_ns, tol)) @ self.mount
        if self.use_range:
            height = float(self.range.at(stamp_ns, tol)[0])
            ground = float(fix[2]) - height
        else:
            ground = self.ground_altitude
            height = float(fix[2]) - ground
        if not (math.isfinite(height) and height > 0):
            raise PoseUnavailable("bad_height", "fix" if not self.use_range else "range",
                                  f"height above ground {height:.2f} m is not > 0")
        fin = math.isfinite
        cov = np.array([[fix[3], fix[4]], [fix[4], fix[5]]]) if fin(fix[3]) and fin(fix[4]) and fin(fix[5]) else None
        return GeoPose(fix[0], fix[1], fix[2], r, height, ground, cov)
