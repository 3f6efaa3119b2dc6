"""Local NED <-> WGS84 about a reference, exact (pymap3d) but cheap enough for 50 Hz at 100x.

``geodetic2ned`` is closed form: :class:`marv_autopilot.core.geo.LocalFrame` evaluates it as pymap3d
does, with the reference's ECEF position and the ECEF->NED rotation worked out once (exact to
round-off, no approximation). The inverse is iterative in pymap3d and would dominate the SITL's
run time, so :class:`NedToGeodetic` evaluates it exactly at an anchor and uses the local
derivatives within ``radius`` of it (second-order error below 1 mm at 50 m), re-anchoring as the
boat moves on.
"""

from __future__ import annotations

import functools
import math

import pymap3d

from marv_autopilot.core.geo import LocalFrame


@functools.lru_cache(maxsize=16)
def _frame(ref_lat: float, ref_lon: float) -> LocalFrame:
    return LocalFrame(ref_lat, ref_lon)


def geodetic_to_ned(lat: float, lon: float, ref_lat: float, ref_lon: float) -> tuple[float, float]:
    """North, east (m) of a WGS84 point about the reference, heights 0 (the boat is on the sea)."""
    return _frame(ref_lat, ref_lon).to_ned(lat, lon)


class NedToGeodetic:
    """North/east about a fixed reference back to (lat, lon) in degrees."""

    def __init__(self, ref_lat: float, ref_lon: float, radius: float = 50.0) -> None:
        self.ref = (ref_lat, ref_lon)
        self.radius = radius
        self._anchor: tuple[float, ...] | None = None

    def _exact(self, north: float, east: float) -> tuple[float, float]:
        lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, self.ref[0], self.ref[1], 0.0)
        return float(lat), float(lon)

    def __call__(self, north: float, east: float) -> tuple[float, float]:
        a = self._anchor
        if a is None or abs(north - a[0]) > self.radius or abs(east - a[1]) > self.radius:
            lat0, lon0 = self._exact(north, east)
            lat_n, lon_n = self._exact(north + 1.0, east)
            lat_e, lon_e = self._exact(north, east + 1.0)
            a = self._anchor = (north, east, lat0, lon0, lat_n - lat0, lon_n - lon0, lat_e - lat0, lon_e - lon0)
        dn, de = north - a[0], east - a[1]
        return a[2] + a[4] * dn + a[6] * de, a[3] + a[5] * dn + a[7] * de


def check_reference(lat: float, lon: float) -> None:
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise ValueError(f"reference position {lat}, {lon} is not a valid latitude/longitude")
