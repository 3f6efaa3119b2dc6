"""Geodetic <-> local NED about one reference point, on pymap3d (WGS84).

The vehicle plans in a flat local frame: mission items arrive as lat/lon, the estimator's fix
comes as lat/lon, and guidance works in metres. One ``LocalFrame`` per reference keeps both in
the same frame whatever reference the estimator happens to use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """A tangent plane at (lat0, lon0, alt0) in degrees and metres."""

    lat0: float
    lon0: float
    alt0: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat0) and math.isfinite(self.lon0) and -90 <= self.lat0 <= 90
                and -180 <= self.lon0 <= 180):
            raise ValueError(f"reference {self.lat0}, {self.lon0} is not a valid position")

    def to_ned(self, lat: float, lon: float, alt: float = 0.0) -> tuple[float, float]:
        """(north, east) in metres of a geodetic position."""
        n, e, _ = pymap3d.geodetic2ned(lat, lon, alt, self.lat0, self.lon0, self.alt0)
        return float(n), float(e)

    def to_geodetic(self, north: float, east: float, down: float = 0.0) -> tuple[float, float]:
        """(lat, lon) in degrees of a local position."""
        lat, lon, _ = pymap3d.ned2geodetic(north, east, down, self.lat0, self.lon0, self.alt0)
        return float(lat), float(lon)


def wrap_pi(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def bearing(frm: tuple[float, float], to: tuple[float, float]) -> float:
    """NED bearing (rad, clockwise from north) from one local point to another."""
    return math.atan2(to[1] - frm[1], to[0] - frm[0])


def distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(b[0] - a[0], b[1] - a[1])
