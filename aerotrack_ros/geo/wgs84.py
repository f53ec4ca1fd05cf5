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
    _c: np.ndarray = field(init=False, repr=False, compare=False)
    _f: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s, c, rho, z = _meridian(self.lat, self.alt)
        # the forward map's constants: the origin's lat, lon, alt, λ (rad), ρ, z, sin φ, cos φ (an array for
        # kernels.enu_to_geodetic, floats for to_enu)
        consts = (self.lat, self.lon, self.alt, math.radians(self.lon), rho, z, s, c)
        object.__setattr__(self, "_c", np.array(consts))
        object.__setattr__(self, "_f", consts)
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

    def to_geodetic(self, east: np.ndarray, north: np.ndarray | None = None, up: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU metres → (lat, lon, alt) arrays: ``east`` and ``north`` arrays, or ``east`` alone as 2 x N rows
        east, north; ``up`` one height for all (the ground plane: 0). One compiled loop over the points
        (``kernels.enu_to_geodetic``: the first guess, the forward map and the Newton step above)."""
        from . import kernels  # numba: imported with the first geo frame, not at start-up

        if north is None:
            en = np.ascontiguousarray(np.asarray(east, dtype=np.float64).reshape(2, -1))
        else:
            en = np.array((np.atleast_1d(np.asarray(east, dtype=np.float64)),
                           np.atleast_1d(np.asarray(north, dtype=np.float64))))
        n = en.shape[1]
        lat, lon, alt = np.empty(n), np.empty(n), np.empty(n)
        if n:
            kernels.enu_to_geodetic(en, self._inv, self._c, float(up), lat, lon, alt)
        return lat, lon, alt

    def to_enu(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """One geodetic point → ENU metres in this frame (floats; pymap3d's geodetic2enu within 1e-8 m)."""
        lon0, rho0, z0, s0, c0 = self._f[3:]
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
