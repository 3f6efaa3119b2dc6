"""The geofence: inclusion/exclusion polygons and circles from the FENCE mission, in local NED.

The FENCE mission (MAV_CMD_NAV_FENCE_*) arrives as lat/lon items; a polygon is ``param1``
consecutive items of the same command (one per vertex), a circle one item with ``param1`` its
radius. The vehicle converts them once into its local frame and asks ``breach(position)`` each
tick, so the test is plain planar geometry in metres.

Semantics follow ArduPilot's polygon fence: the boat must be inside *every* inclusion zone and
outside *every* exclusion zone. ``margin`` (FENCE_MARGIN) shrinks the allowed water: closer
than that to an edge counts as a breach, so the boat stops before the line, not after it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.guidance.base import Point
from marv_autopilot.core.mission.items import (FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_POLYGON_EXCLUSION,
                                    FENCE_POLYGON_INCLUSION, FENCE_RETURN_POINT, MissionItem)


class FenceError(ValueError):
    """A FENCE mission that does not describe closed zones; the message says which item."""


@dataclass(frozen=True, slots=True)
class Polygon:
    vertices: tuple[Point, ...]
    inclusion: bool

    def contains(self, p: Point) -> bool:
        """Even-odd ray cast towards +east (points on an edge are inside)."""
        n, e = p
        inside = False
        verts = self.vertices
        for (n1, e1), (n2, e2) in zip(verts, verts[1:] + verts[:1]):
            if (n1 > n) != (n2 > n):
                e_cross = e1 + (n - n1) * (e2 - e1) / (n2 - n1)
                if e <= e_cross:
                    inside = not inside
        return inside

    def edge_distance(self, p: Point) -> float:
        """Distance from p to the nearest edge."""
        verts = self.vertices
        return min(_segment_distance(p, a, b) for a, b in zip(verts, verts[1:] + verts[:1]))


@dataclass(frozen=True, slots=True)
class Circle:
    center: Point
    radius: float
    inclusion: bool

    def contains(self, p: Point) -> bool:
        return math.dist(p, self.center) <= self.radius

    def edge_distance(self, p: Point) -> float:
        return abs(math.dist(p, self.center) - self.radius)


Zone = Polygon | Circle


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    ab = (b[0] - a[0], b[1] - a[1])
    length2 = ab[0] ** 2 + ab[1] ** 2
    s = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / length2))
    return math.dist(p, (a[0] + s * ab[0], a[1] + s * ab[1]))


@dataclass(frozen=True, slots=True)
class Fence:
    zones: tuple[Zone, ...] = ()
    return_point: Point | None = None

    @property
    def empty(self) -> bool:
        return not self.zones

    def breach(self, p: Point, margin: float = 0.0) -> str | None:
        """Why the position breaches the fence, or None when it is inside the allowed water."""
        if not all(math.isfinite(x) for x in p):
            return "position not finite"
        for i, zone in enumerate(self.zones, 1):
            kind = "polygon" if isinstance(zone, Polygon) else "circle"
            inside = zone.contains(p)
            near = margin > 0 and zone.edge_distance(p) < margin
            if zone.inclusion and (not inside or near):
                return f"outside inclusion {kind} {i}" if not inside else f"within {margin:g} m of inclusion {kind} {i}"
            if not zone.inclusion and (inside or near):
                return f"inside exclusion {kind} {i}" if inside else f"within {margin:g} m of exclusion {kind} {i}"
        return None

    @classmethod
    def from_items(cls, items: list[MissionItem], frame: LocalFrame) -> "Fence":
        """The zones of a FENCE mission (already item-validated), or FenceError naming the bad item."""
        zones: list[Zone] = []
        return_point = None
        i = 0
        while i < len(items):
            item = items[i]
            point = frame.to_ned(item.lat, item.lon)
            if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
                count = int(item.param1)
                group = items[i:i + count]
                if count < 3 or len(group) < count or any(
                        g.command != item.command or int(g.param1) != count for g in group):
                    raise FenceError(f"fence item {item.seq}: polygon of {item.param1:g} vertices is not "
                                     f"followed by {count - 1} more of the same kind")
                zones.append(Polygon(tuple(frame.to_ned(g.lat, g.lon) for g in group),
                                     item.command == FENCE_POLYGON_INCLUSION))
                i += count
                continue
            if item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
                if not (math.isfinite(item.param1) and item.param1 > 0):
                    raise FenceError(f"fence item {item.seq}: circle radius {item.param1} must be positive")
                zones.append(Circle(point, float(item.param1), item.command == FENCE_CIRCLE_INCLUSION))
            elif item.command == FENCE_RETURN_POINT:
                return_point = point
            else:
                raise FenceError(f"fence item {item.seq}: command {item.command} is not a fence item")
            i += 1
        return cls(tuple(zones), return_point)


@dataclass(slots=True)
class FenceMonitor:
    """Breaches as FENCE_STATUS reports them: whether the boat is outside now, how many times it went
    out, and when it last did (the vehicle's clock). Fed every tick, so a short breach is counted too."""

    breached: bool = False
    count: int = 0
    last_breach_t: float | None = None

    def update(self, t: float, breach: str | None) -> None:
        if breach is not None and not self.breached:
            self.count += 1
            self.last_breach_t = t
        self.breached = breach is not None
