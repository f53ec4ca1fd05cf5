"""Local ENU ↔ WGS84 geodetic with pymap3d.

pymap3d's ``enu2geodetic`` costs ~0.13 ms per call even for one point (its ``ecef2geodetic`` iterates),
its ``geodetic2enu`` ~0.04 ms for a whole array. :class:`LocalFrame` therefore inverts the cheap
direction: a first guess from the local derivatives at (or near) the origin, then one Newton step through
``geodetic2enu`` for all of a frame's points at once — equal to ``enu2geodetic`` within 1 mm up to
2 km from the origin (test_geo_core), at a third of its cost. Per frame, ``geodetic2enu`` runs as
pymap3d's own formulas with the origin's ECEF position and trigonometry computed once per frame
(:meth:`LocalFrame._enu`: equal to pymap3d's result bit for bit, tested), which halves its cost again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pymap3d

_STEP_DEG = 1e-4
# The last origin's derivatives are reused within ~100 m / 100 m of altitude (they change by < 2e-5
# relatively there; after the Newton step that leaves < 1e-6 m at 2 km).
_REUSE_DEG, _REUSE_M = 1e-3, 100.0
_JACOBIAN: list[tuple[float, float, float, np.ndarray] | None] = [None]
_EARTH_R = 6_371_000.0
WGS84 = pymap3d.Ellipsoid.from_name("wgs84")  # built once (pymap3d builds it per call otherwise)
_A, _B = WGS84.semimajor_axis, WGS84.semiminor_axis
_A2, _BA2 = _A**2, (_B / _A) ** 2


def _ecef(lat: np.ndarray | float, lon: np.ndarray | float, alt: np.ndarray | float) -> tuple:
    """pymap3d.geodetic2ecef (WGS84, degrees), its formulas and numpy functions in its order: equal bit for
    bit (test_geo_core), without its per-call set-up."""
    la, lo = np.radians(lat), np.radians(lon)
    cl, sl = np.cos(la), np.sin(la)
    n = _A2 / np.hypot(_A * cl, _B * sl)
    return (n + alt) * cl * np.cos(lo), (n + alt) * cl * np.sin(lo), (n * _BA2 + alt) * sl


@dataclass(frozen=True)
class LocalFrame:
    """An ENU frame with origin ``(lat, lon, alt)`` (degrees, degrees, metres above the WGS84 ellipsoid)."""

    lat: float
    lon: float
    alt: float
    _inv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        cached = _JACOBIAN[0]
        if cached is not None and abs(cached[0] - self.lat) < _REUSE_DEG and abs(cached[1] - self.lon) < _REUSE_DEG \
                and abs(cached[2] - self.alt) < _REUSE_M:
            object.__setattr__(self, "_inv", cached[3])  # a neighbour's: the Newton step absorbs the difference
            return
        e, n, _ = pymap3d.geodetic2enu(np.array([self.lat + _STEP_DEG, self.lat]),
                                       np.array([self.lon, self.lon + _STEP_DEG]),
                                       np.array([self.alt, self.alt]), self.lat, self.lon, self.alt, WGS84)
        jac = np.array([[e[0], e[1]], [n[0], n[1]]]) / _STEP_DEG  # d(E, N) / d(lat, lon)
        object.__setattr__(self, "_inv", np.linalg.inv(jac))
        _JACOBIAN[0] = (self.lat, self.lon, self.alt, self._inv)

    @cached_property
    def _inv_f(self) -> list[list[float]]:
        return self._inv.tolist()  # plain floats: the same products, no numpy scalar per use

    @cached_property
    def _origin(self) -> tuple:
        """The origin in ECEF and the sines / cosines of its latitude and longitude (pymap3d.uvw2enu's)."""
        la, lo = np.radians(self.lat), np.radians(self.lon)
        return (*_ecef(self.lat, self.lon, self.alt), np.cos(la), np.sin(la), np.cos(lo), np.sin(lo))

    def _enu(self, lat: np.ndarray | float, lon: np.ndarray | float, alt: np.ndarray | float) -> tuple:
        """pymap3d.geodetic2enu into this frame, bit for bit (its formulas), the origin's part computed once."""
        x0, y0, z0, cla, sla, clo, slo = self._origin
        x, y, z = _ecef(lat, lon, alt)
        u, v, w = x - x0, y - y0, z - z0
        t = clo * u + slo * v
        return -slo * u + clo * v, -sla * t + cla * w, cla * t + sla * w

    def to_geodetic(self, east: np.ndarray, north: np.ndarray, up: np.ndarray | float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU metres → (lat, lon, alt) arrays."""
        e = np.atleast_1d(np.asarray(east, dtype=np.float64))
        n = np.atleast_1d(np.asarray(north, dtype=np.float64))
        if e.size == 0:
            return e.copy(), e.copy(), e.copy()
        # a scalar height stays a scalar (the same values as broadcasting it, one array fewer)
        u = float(up) if isinstance(up, (int, float)) else np.broadcast_to(np.asarray(up, dtype=np.float64), e.shape)
        (i00, i01), (i10, i11) = self._inv_f
        lat = self.lat + i00 * e + i01 * n
        lon = self.lon + i10 * e + i11 * n
        alt = self.alt + u + (e * e + n * n) / (2 * _EARTH_R)  # the tangent plane rises over the ellipsoid
        e2, n2, u2 = self._enu(lat, lon, alt)
        de, dn = e - e2, n - n2
        return lat + i00 * de + i01 * dn, lon + i10 * de + i11 * dn, alt + (u - u2)

    def to_enu(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """One geodetic point → ENU metres in this frame (exact)."""
        e, n, u = self._enu(lat, lon, alt)
        return float(e), float(n), float(u)


def distance_m(lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray, lon2: np.ndarray) -> np.ndarray:
    """Horizontal distance between geodetic points (local ENU of the first, pymap3d), metres."""
    lat1, lon1 = np.atleast_1d(np.asarray(lat1, float)), np.atleast_1d(np.asarray(lon1, float))
    lat2, lon2 = np.atleast_1d(np.asarray(lat2, float)), np.atleast_1d(np.asarray(lon2, float))
    e, n, _ = pymap3d.geodetic2enu(lat2, lon2, np.zeros_like(lat2), lat1, lon1, np.zeros_like(lat1))
    return np.hypot(e, n)
