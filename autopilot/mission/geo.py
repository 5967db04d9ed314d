"""Geodetic <-> local ENU around home (pymap3d, WGS-84).

`to_geodetic` runs at the sample rate in the flight loop, where pymap3d's general iterative solver costs
~150 µs a call; it uses the same WGS-84 maths on floats instead (ENU -> ECEF by the origin's rotation, ECEF ->
geodetic by Bowring's closed form, sub-millimetre near the surface); tests check it against pymap3d.
"""

from __future__ import annotations

import math

import pymap3d

from autopilot.types import Vec3

_A = 6378137.0
_F = 1.0 / 298.257223563
_B = _A * (1.0 - _F)
_E2 = _F * (2.0 - _F)
_EP2 = (_A * _A - _B * _B) / (_B * _B)



class LocalFrame:
    """Local East-North-Up frame with its origin at home (lat, lon in degrees, alt AMSL in metres)."""

    __slots__ = ("lat0", "lon0", "alt0", "_ecef0", "_rot")

    def __init__(self, home: tuple[float, float, float]) -> None:
        self.lat0, self.lon0, self.alt0 = float(home[0]), float(home[1]), float(home[2])
        x0, y0, z0 = pymap3d.geodetic2ecef(self.lat0, self.lon0, self.alt0)
        self._ecef0 = (float(x0), float(y0), float(z0))
        sl, cl = math.sin(math.radians(self.lat0)), math.cos(math.radians(self.lat0))
        so, co = math.sin(math.radians(self.lon0)), math.cos(math.radians(self.lon0))
        # columns: east, north, up unit vectors in ECEF
        self._rot = ((-so, -sl * co, cl * co), (co, -sl * so, cl * so), (0.0, cl, sl))

    def to_enu(self, lat: float, lon: float, alt_amsl: float) -> Vec3:
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt_amsl, self.lat0, self.lon0, self.alt0)
        return (float(e), float(n), float(u))

    def to_geodetic(self, pos: Vec3) -> tuple[float, float, float]:
        """Latitude, longitude (deg) and altitude AMSL (m) of a local ENU position."""
        e, n, u = pos
        r, o = self._rot, self._ecef0
        x = o[0] + r[0][0] * e + r[0][1] * n + r[0][2] * u
        y = o[1] + r[1][0] * e + r[1][1] * n + r[1][2] * u
        z = o[2] + r[2][0] * e + r[2][1] * n + r[2][2] * u
        p = math.hypot(x, y)
        th = math.atan2(z * _A, p * _B)
        st, ct = math.sin(th), math.cos(th)
        lat = math.atan2(z + _EP2 * _B * st ** 3, p - _E2 * _A * ct ** 3)
        sl = math.sin(lat)
        nrad = _A / math.sqrt(1.0 - _E2 * sl * sl)
        alt = p / math.cos(lat) - nrad
        return (math.degrees(lat), math.degrees(math.atan2(y, x)), alt)

    def geodetic_params(self) -> tuple[float, ...]:
        """What `to_geodetic` uses, flat: the ECEF origin (3), the rotation row by row (9), then a, b, e'^2, e^2
        (for compiled copies of it, autopilot/control/compiled.py)."""
        return (*self._ecef0, *(v for row in self._rot for v in row), _A, _B, _EP2, _E2)

    def horizontal_enu(self, lat: float, lon: float) -> tuple[float, float]:
        """East, north of a point at home altitude (the altitude is taken from the item's frame)."""
        e, n, _ = pymap3d.geodetic2enu(lat, lon, self.alt0, self.lat0, self.lon0, self.alt0)
        return (float(e), float(n))
