"""Geodetic <-> local NED about one reference point, on pymap3d (WGS84).

The vehicle plans in a flat local frame: mission items arrive as lat/lon, the estimator's fix
comes as lat/lon, and guidance works in metres. One ``LocalFrame`` per reference keeps both in
the same frame whatever reference the estimator happens to use.

``to_ned`` is pymap3d's ``geodetic2ned`` with what belongs to the reference worked out once:
the reference's ECEF position and the ECEF->NED rotation. Per call that leaves the closed-form
geodetic->ECEF of the point (the same WGS84 formula pymap3d evaluates) and one rotation, exact
to round-off (nanometres at 10 km) and several times cheaper, which matters at 50 Hz in the
lockstep SITL. The inverse stays pymap3d's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pymap3d

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_A = float(_WGS84.semimajor_axis)
_B = float(_WGS84.semiminor_axis)
_A2 = _A * _A
_B2_A2 = (_B / _A) ** 2


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt: float = 0.0) -> tuple[float, float, float]:
    """WGS84 ECEF (m) of a geodetic position: pymap3d's ``geodetic2ecef`` formula on floats."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    cl, sl = math.cos(lat), math.sin(lat)
    n = _A2 / math.hypot(_A * cl, _B * sl)   # radius of curvature in the prime vertical
    return (n + alt) * cl * math.cos(lon), (n + alt) * cl * math.sin(lon), (n * _B2_A2 + alt) * sl


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """A tangent plane at (lat0, lon0, alt0) in degrees and metres."""

    lat0: float
    lon0: float
    alt0: float = 0.0
    _rot: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat0) and math.isfinite(self.lon0) and -90 <= self.lat0 <= 90
                and -180 <= self.lon0 <= 180):
            raise ValueError(f"reference {self.lat0}, {self.lon0} is not a valid position")
        lat, lon = math.radians(self.lat0), math.radians(self.lon0)
        x0, y0, z0 = geodetic_to_ecef(self.lat0, self.lon0, self.alt0)
        object.__setattr__(self, "_rot", (x0, y0, z0, math.cos(lat), math.sin(lat), math.cos(lon), math.sin(lon)))

    def to_ned(self, lat: float, lon: float, alt: float = 0.0) -> tuple[float, float]:
        """(north, east) in metres of a geodetic position."""
        x, y, z = geodetic_to_ecef(lat, lon, alt)
        x0, y0, z0, clat, slat, clon, slon = self._rot
        dx, dy, dz = x - x0, y - y0, z - z0
        t = clon * dx + slon * dy
        return -slat * t + clat * dz, -slon * dx + clon * dy

    def to_geodetic(self, north: float, east: float, down: float = 0.0) -> tuple[float, float]:
        """(lat, lon) in degrees of a local position."""
        lat, lon, _ = pymap3d.ned2geodetic(north, east, down, self.lat0, self.lon0, self.alt0)
        return float(lat), float(lon)


def wrap_pi(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def to_axes(north: float, east: float, angle: float) -> tuple[float, float]:
    """A NED vector in the axes of heading ``angle`` (rad): (ahead, to starboard)."""
    c, s = math.cos(angle), math.sin(angle)
    return north * c + east * s, -north * s + east * c


def from_axes(ahead: float, starboard: float, angle: float) -> tuple[float, float]:
    """The NED vector (north, east) of (ahead, to starboard) in the axes of heading ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return ahead * c - starboard * s, ahead * s + starboard * c


def bearing(frm: tuple[float, float], to: tuple[float, float]) -> float:
    """NED bearing (rad, clockwise from north) from one local point to another."""
    return math.atan2(to[1] - frm[1], to[0] - frm[0])


def distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(b[0] - a[0], b[1] - a[1])
