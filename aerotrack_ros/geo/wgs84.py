"""Local ENU ↔ WGS84 geodetic (pymap3d's WGS84 ellipsoid and formulas; tested against pymap3d).

pymap3d's ``enu2geodetic`` costs ~0.13 ms per call even for one point (its ``ecef2geodetic`` iterates),
so :class:`LocalFrame` inverts the cheap direction: a first guess from the local derivatives at (or near)
the origin (pymap3d's ``geodetic2enu`` of two neighbours), then one Newton step through the forward map
geodetic → ECEF → ENU for all of a frame's points at once — equal to ``enu2geodetic`` within 1 mm up to
2 km from the origin (test_geo_core). The forward map is pymap3d's ``geodetic2ecef`` and ``uvw2enu``
written relative to the origin: east = ρ sin Δλ, and the origin's ECEF position subtracted in the
meridian plane (ρ cos Δλ − ρ₀, z − z₀), with ρ = (N + h) cos φ — the same quantities without the
cancellation of two ECEF coordinates of ~6·10⁶ m (pymap3d's ``geodetic2enu``: ~1e-9 m of rounding; this
form: ~1e-14 m), stacked so that a frame's points take a few numpy calls (the per-frame cost mattered:
issue 24's 0.5 ms budget for 60 tracks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

_STEP_DEG = 1e-4
# The last origin's derivatives are reused within ~100 m / 100 m of altitude (they change by < 2e-5
# relatively there; after the Newton step that leaves < 1e-6 m at 2 km).
_REUSE_DEG, _REUSE_M = 1e-3, 100.0
_JACOBIAN: list[tuple[float, float, float, np.ndarray] | None] = [None]
_EARTH_R = 6_371_000.0
# pymap3d's WGS84 semi-axes (test_geo_core checks them against pymap3d.Ellipsoid.from_name("wgs84")); pymap3d
# itself is imported only where it is called: it costs ~0.2 s at start-up, and most runs have no geo input
_A, _B = 6378137.0, 6356752.31424518
_A2, _BA2 = _A**2, (_B / _A) ** 2


def _meridian(lat: float, alt: float) -> tuple[float, float, float, float]:
    """(sin φ, cos φ, ρ = (N + h) cos φ, z) of a geodetic latitude (degrees) and height: the point's
    distance from the polar axis and its ECEF z (pymap3d.geodetic2ecef's formulas, in floats)."""
    phi = math.radians(lat)
    s, c = math.sin(phi), math.cos(phi)
    n = _A2 / math.hypot(_A * c, _B * s)
    return s, c, (n + alt) * c, (n * _BA2 + alt) * s


@dataclass(frozen=True)
class LocalFrame:
    """An ENU frame with origin ``(lat, lon, alt)`` (degrees, degrees, metres above the WGS84 ellipsoid)."""

    lat: float
    lon: float
    alt: float
    _inv: np.ndarray = field(init=False, repr=False, compare=False)
    _c: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s, c, rho, z = _meridian(self.lat, self.alt)
        # the forward map's constants: the origin's ρ, z, λ (rad), sin φ, cos φ, and (east, t, Δz) → ENU
        rot = np.array([[1.0, 0.0, 0.0], [0.0, -s, c], [0.0, c, s]])
        # (rows: origin latitude, longitude in degrees; 0 and its longitude in radians; its ρ and z), as columns
        # for in-place steps on rows of a frame's points
        cols = np.array([[self.lat], [self.lon], [0.0], [math.radians(self.lon)], [rho], [z]])
        object.__setattr__(self, "_c", (rho, z, math.radians(self.lon), s, c, rot, cols))
        cached = _JACOBIAN[0]
        if cached is not None and abs(cached[0] - self.lat) < _REUSE_DEG and abs(cached[1] - self.lon) < _REUSE_DEG \
                and abs(cached[2] - self.alt) < _REUSE_M:
            object.__setattr__(self, "_inv", cached[3])  # a neighbour's: the Newton step absorbs the difference
            return
        import pymap3d

        e, n, _ = pymap3d.geodetic2enu(np.array([self.lat + _STEP_DEG, self.lat]),
                                       np.array([self.lon, self.lon + _STEP_DEG]),
                                       np.array([self.alt, self.alt]), self.lat, self.lon, self.alt, _wgs84())
        jac = np.array([[e[0], e[1]], [n[0], n[1]]]) / _STEP_DEG  # d(E, N) / d(lat, lon)
        inv = np.linalg.inv(jac)  # d(lat, lon) / d(E, N)
        object.__setattr__(self, "_inv", inv)
        _JACOBIAN[0] = (self.lat, self.lon, self.alt, inv)

    def _forward(self, ll: np.ndarray, alt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """2 x N (lat, lon) degrees and N heights → (2 x N east/north, N up) in this frame."""
        rot, cols = self._c[5], self._c[6]
        ang = np.radians(ll)
        ang -= cols[2:4]  # (φ, Δλ)
        sn, cs = np.sin(ang), np.cos(ang)  # rows φ, Δλ
        n = np.hypot(_A * cs[0], _B * sn[0])
        np.divide(_A2, n, out=n)
        rho = n + alt
        rho *= cs[0]
        g = np.empty((3, len(alt)))  # ρ sin Δλ (east), t = ρ cos Δλ − ρ₀, Δz (in the meridian plane)
        np.multiply(rho, sn[1], out=g[0])
        np.multiply(rho, cs[1], out=g[1])
        n *= _BA2
        n += alt
        np.multiply(n, sn[0], out=g[2])
        g[1:] -= cols[4:]  # − (ρ₀, z₀)
        enu = rot @ g  # north = −sin φ₀ t + cos φ₀ Δz, up = cos φ₀ t + sin φ₀ Δz
        return enu[:2], enu[2]

    def to_geodetic(self, east: np.ndarray, north: np.ndarray | None = None, up: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU metres → (lat, lon, alt) arrays: ``east`` and ``north`` arrays, or ``east`` alone as 2 x N rows
        east, north; ``up`` one height for all (the ground plane: 0)."""
        if north is None:
            en = np.asarray(east, dtype=np.float64).reshape(2, -1)
        else:
            en = np.array((np.atleast_1d(np.asarray(east, dtype=np.float64)),
                           np.atleast_1d(np.asarray(north, dtype=np.float64))))
        if en.shape[1] == 0:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        u = float(up)
        inv = self._inv
        ll = inv @ en
        ll += self._c[6][:2]
        alt = en[0] * en[0]
        alt += en[1] * en[1]
        alt /= 2 * _EARTH_R  # the tangent plane rises over the ellipsoid
        alt += self.alt + u
        en2, u2 = self._forward(ll, alt)
        np.subtract(en, en2, out=en2)
        ll += inv @ en2  # one Newton step
        if u:
            alt += u
        alt -= u2
        return ll[0], ll[1], alt

    def to_enu(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """One geodetic point → ENU metres in this frame (floats; pymap3d's geodetic2enu within 1e-8 m)."""
        rho0, z0, lon0, s0, c0 = self._c[:5]
        _, _, rho, z = _meridian(lat, alt)
        dl = math.radians(lon) - lon0
        t, dz = rho * math.cos(dl) - rho0, z - z0
        return rho * math.sin(dl), -s0 * t + c0 * dz, c0 * t + s0 * dz


@lru_cache(maxsize=1)
def _wgs84() -> Any:
    """pymap3d's WGS84 ellipsoid, built once (pymap3d builds it per call otherwise)."""
    import pymap3d

    return pymap3d.Ellipsoid.from_name("wgs84")


def distance_m(lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray, lon2: np.ndarray) -> np.ndarray:
    """Horizontal distance between geodetic points (local ENU of the first, pymap3d), metres."""
    lat1, lon1 = np.atleast_1d(np.asarray(lat1, float)), np.atleast_1d(np.asarray(lon1, float))
    lat2, lon2 = np.atleast_1d(np.asarray(lat2, float)), np.atleast_1d(np.asarray(lon2, float))
    import pymap3d

    e, n, _ = pymap3d.geodetic2enu(lat2, lon2, np.zeros_like(lat2), lat1, lon1, np.zeros_like(lat1))
    return np.hypot(e, n)
