"""The geo stage's per-track arithmetic, compiled with numba: ground projection with its covariance, ENU →
WGS84, and the velocity fit, each one loop over a frame's tracks.

Why compiled: a frame's tracks are few (tens), so as numpy rows every step is a call on a handful of
values and the per-call overhead is the cost — about 150 numpy calls a frame (0.35 ms at 60 tracks on
the reference host, against issue 24's 0.5 ms budget for the whole geo output). Here each step is one
call. The formulas are those of ``projection.py`` (the Jacobians), ``wgs84.py`` (the Newton step) and
``velocity.py`` (the least-squares line), whose docstrings derive them, and the distortion model's derivative
(:func:`_derivative`, also ``CameraModel.pixel_derivative``'s); ``test_geo_fast.py`` and ``test_geo_core.py`` check the results against
per-track restatements and pymap3d. numba is imported only when a stream has geo output; ``cache=True``
keeps the compiled code beside this file (or in numba's user cache when that is not writable), so a
process compiles once per machine.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import wgs84

# distortion models (CameraModel.kernel_model)
PINHOLE, POLYNOMIAL, RATIONAL, GIVEN = 0, 1, 2, 3
# wgs84.py's meridian-plane position (pymap3d's geodetic2ecef formulas in floats), compiled as it is
_meridian = njit(cache=True)(wgs84._meridian)


@njit(cache=True)
def _derivative(x: float, y: float, model: int, coef: np.ndarray, fx: float, fy: float, skew: float,
                scale: float) -> tuple[float, float, float, float]:
    """d(normalised x, y) / d(pixel u, v) at the undistorted point (x, y), times ``scale``, as (dx/du, dx/dv,
    dy/du, dy/dv): PINHOLE's linear map (its skew), else the inverse of OpenCV's distortion model's
    derivative (POLYNOMIAL: k1 k2 p1 p2 k3, RATIONAL: with k4 k5 k6; OpenCV's undistortion uses no skew):
    pixels = (fx, fy) · distorted + centre, so the inverse of diag(fx, fy) · [[jxx, jxy], [jxy, jyy]] is
    [[jyy / fx, −jxy / fy], [−jxy / fx, jxx / fy]] / det."""
    if model == PINHOLE:
        return scale / fx, -skew / (fx * fy) * scale, 0.0, scale / fy
    k1, k2, p1, p2, k3, k4, k5, k6 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5], coef[6], coef[7]
    x2, y2 = x * x, y * y
    r2 = x2 + y2
    r4 = r2 * r2
    r6 = r4 * r2
    c = 1.0 + k1 * r2 + k2 * r4 + k3 * r6  # the radial factor and 2 dc / dr²
    dc2 = 2 * k1 + 4 * k2 * r2 + 6 * k3 * r4
    if model == RATIONAL:  # c = num / den
        den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6
        dden = 2 * k4 + 4 * k5 * r2 + 6 * k6 * r4
        dc2 = (dc2 * den - c * dden) / (den * den)
        c = c / den
    jxx = x2 * dc2 + c + 6 * p2 * x + 2 * p1 * y  # d(distorted) / d(x, y), with the tangential terms
    jyy = y2 * dc2 + c + 2 * p2 * x + 6 * p1 * y
    jxy = x * y * dc2 + 2 * p1 * x + 2 * p2 * y
    s = scale / (jxx * jyy - jxy * jxy)
    return jyy / fx * s, -jxy / fy * s, -jxy / fx * s, jxx / fy * s


@njit(cache=True)
def pixel_derivative(xy: np.ndarray, model: int, coef: np.ndarray, fx: float, fy: float, skew: float,
                     scale: float, out: np.ndarray) -> None:
    """:func:`_derivative` of every point of ``xy`` (2 x N) into ``out`` (2 x 2 x N: (x, y) x (u, v) x N)."""
    for i in range(xy.shape[1]):
        out[0, 0, i], out[0, 1, i], out[1, 0, i], out[1, 1, i] = _derivative(xy[0, i], xy[1, i], model, coef, fx,
                                                                             fy, skew, scale)


@njit(cache=True)
def project(xy: np.ndarray, r: np.ndarray, height: float, model: int, coef: np.ndarray, fx: float, fy: float,
            skew: float, dn_given: np.ndarray, pixel_sigma: float, attitude_sigma: float, height_sigma: float,
            sin_min: float, en: np.ndarray, rng: np.ndarray, cov: np.ndarray, valid: np.ndarray) -> bool:
    """``projection.ground_points`` for undistorted points ``xy`` (2 x N) of a camera oriented ``r`` (optical
    axes in ENU) ``height`` m above the ground: east/north into ``en`` (2 x N), slant ranges into ``rng``,
    the east/north covariance into ``cov`` (N x 2 x 2, may be a view), ``valid``; returns whether all are.
    ``model``: PINHOLE (``skew`` = K[0, 1]), POLYNOMIAL / RATIONAL (``coef`` = k1 k2 p1 p2 k3 k4 k5 k6), or
    GIVEN (``dn_given``: 2 x 2 x N d(normalised) / d(pixel), differentiated by the caller)."""
    all_valid = True
    j = np.zeros((2, 6))
    s_att = attitude_sigma * height
    for i in range(xy.shape[1]):
        x, y = xy[0, i], xy[1, i]
        dx = r[0, 0] * x + r[0, 1] * y + r[0, 2]
        dy = r[1, 0] * x + r[1, 1] * y + r[1, 2]
        dz = r[2, 0] * x + r[2, 1] * y + r[2, 2]
        norm = math.sqrt(dx * dx + dy * dy + dz * dz)
        down = -dz
        if not down > sin_min * norm:  # the ray misses the ground usefully: never guessed
            all_valid = False
            valid[i] = False
            en[0, i] = en[1, i] = rng[i] = math.nan
            cov[i, 0, 0] = cov[i, 0, 1] = cov[i, 1, 0] = cov[i, 1, 1] = math.nan
            continue
        valid[i] = True
        t = height / down
        e, n = dx * t, dy * t
        en[0, i], en[1, i], rng[i] = e, n, t * norm
        q0, q1 = dx / down, dy / down
        if pixel_sigma > 0:  # d ground / d pixel = t (R₂ + q r₂ᵀ) dn
            if model == GIVEN:
                d00, d01, d10, d11 = dn_given[0, 0, i], dn_given[0, 1, i], dn_given[1, 0, i], dn_given[1, 1, i]
            else:
                d00, d01, d10, d11 = _derivative(x, y, model, coef, fx, fy, skew, pixel_sigma)
            for b in range(2):
                nx, ny = (d00, d10) if b == 0 else (d01, d11)
                rz = r[2, 0] * nx + r[2, 1] * ny
                j[0, b] = t * (r[0, 0] * nx + r[0, 1] * ny + q0 * rz)
                j[1, b] = t * (r[1, 0] * nx + r[1, 1] * ny + q1 * rz)
        if s_att > 0:  # dd = e_k x d for the ENU axes: J = s [[xy, −(1+x²), −y], [1+y², −xy, x]]
            sq0, sq1 = q0 * s_att, q1 * s_att
            j[0, 2] = sq0 * q1
            j[1, 3] = -j[0, 2]
            j[0, 3] = -s_att - sq0 * q0
            j[1, 2] = sq1 * q1 + s_att
            j[0, 4] = -sq1
            j[1, 4] = sq0
        if height_sigma > 0:  # the ground point scales with the height
            j[0, 5] = e * (height_sigma / height)
            j[1, 5] = n * (height_sigma / height)
        for a in range(2):
            for b in range(2):
                acc = 0.0
                for k in range(6):
                    acc += j[a, k] * j[b, k]
                cov[i, a, b] = acc
    return all_valid


@njit(cache=True)
def enu_to_geodetic(en: np.ndarray, inv: np.ndarray, c: np.ndarray, up: float, lat: np.ndarray, lon: np.ndarray,
                    alt: np.ndarray) -> None:
    """``wgs84.LocalFrame.to_geodetic`` of ``en`` (2 x N) at height ``up``: the first guess from the origin's
    derivatives ``inv`` (d(lat, lon) / d(E, N)), then one Newton step through the forward map. ``c``: the
    origin's lat, lon (degrees), alt, λ (rad), ρ, z, sin φ, cos φ."""
    lat0, lon0, alt0, lam0, rho0, z0, s0, c0 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    for i in range(en.shape[1]):
        e, n = en[0, i], en[1, i]
        la = inv[0, 0] * e + inv[0, 1] * n + lat0
        lo = inv[1, 0] * e + inv[1, 1] * n + lon0
        h = (e * e + n * n) / (2 * wgs84._EARTH_R) + (alt0 + up)  # the tangent plane rises over the ellipsoid
        _, _, rho, z = _meridian(la, h)
        dl = math.radians(lo) - lam0
        g1 = rho * math.cos(dl) - rho0
        g2 = z - z0
        de, dn = e - rho * math.sin(dl), n - (-s0 * g1 + c0 * g2)
        lat[i] = la + (inv[0, 0] * de + inv[0, 1] * dn)
        lon[i] = lo + (inv[1, 0] * de + inv[1, 1] * dn)
        alt[i] = h + up - (c0 * g1 + s0 * g2)


@njit(cache=True)
def velocity_fit(ring: np.ndarray, rows: np.ndarray, counts: np.ndarray, last: np.ndarray, t_s: float,
                 positions: np.ndarray, window_s: float, min_span_s: float, vel: np.ndarray,
                 valid: np.ndarray) -> None:
    """``velocity.VelocityTracker.update``'s arithmetic: the sample (``t_s``, east, north) into each row's
    ring slot, then per row the least-squares line through the samples of the last ``window_s`` s (times
    relative to now); valid where a sample lies ``min_span_s`` or more before now (NaN otherwise)."""
    slots = ring.shape[2]
    for i in range(rows.shape[0]):
        row = rows[i]
        k = counts[row] % slots
        ring[0, row, k], ring[1, row, k], ring[2, row, k] = t_s, positions[0, i], positions[1, i]
        counts[row] += 1
        last[row] = t_s
        sw = st = stt = se = sn = ste = stn = 0.0
        old = False
        for k in range(slots):
            t = ring[0, row, k] - t_s
            if t >= -window_s:  # unset slots lie outside; every sample is <= now
                sw += 1.0
                st += t
                stt += t * t
                e, n = ring[1, row, k], ring[2, row, k]
                se += e
                sn += n
                ste += t * e
                stn += t * n
                old |= t <= -min_span_s
        valid[i] = old
        if old:  # then sw >= 2 and the determinant >= 0.04 s²
            den = sw * stt - st * st
            vel[i, 0] = (sw * ste - st * se) / den
            vel[i, 1] = (sw * stn - st * sn) / den
        else:
            vel[i, 0] = vel[i, 1] = math.nan


@njit(cache=True)
def mask_centroids(flat: np.ndarray, shapes: np.ndarray, out: np.ndarray) -> None:
    """Per mask the mean column and row of its set pixels (NaN for an empty one): ``flat`` holds every crop's
    pixels one after the other (row-major, 0 / 1 bytes), ``shapes`` their (h, w)."""
    o = 0
    for i in range(shapes.shape[0]):
        h, w = shapes[i, 0], shapes[i, 1]
        sx = sy = cnt = 0
        for r in range(h):
            row_sx = row_cnt = 0
            for c in range(w):  # branch-free: the compiler vectorises it
                v = np.int64(flat[o + c])
                row_sx += c * v
                row_cnt += v
            o += w
            sx += row_sx
            sy += r * row_cnt
            cnt += row_cnt
        if cnt:
            out[i, 0], out[i, 1] = sx / cnt, sy / cnt
        else:
            out[i, 0] = out[i, 1] = math.nan
