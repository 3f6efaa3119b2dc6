"""The path sailed, kept as breadcrumbs for SMART_RTL (after ArduPilot's AP_SmartRTL).

A point is dropped each time the boat is SRTL_ACCURACY from the last one. Where the path comes
back within SRTL_ACCURACY of itself, the loop between is cut (the way home from that spot is
already known). When SRTL_POINTS are used up the path is simplified (Ramer-Douglas-Peucker,
SRTL_ACCURACY tolerance); if it still fills them, the path is given up until it is reset:
a retrace that skips part of the way could cross the island it went round. Pure: positions in
the vehicle's local frame in, a route out.
"""

from __future__ import annotations

import math

import numpy as np

from marv_autopilot.core.guidance.base import Point


def _point_segment(p: Point, a: Point, b: Point) -> float:
    """Distance from ``p`` to the segment ``a``-``b``."""
    (pn, pe), (an, ae), (bn, be) = p, a, b
    dn, de = bn - an, be - ae
    length2 = dn * dn + de * de
    s = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((pn - an) * dn + (pe - ae) * de) / length2))
    return math.hypot(pn - an - s * dn, pe - ae - s * de)


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segment_distance(a: Point, b: Point, c: Point, d: Point) -> float:
    """Closest approach of the segments ``a``-``b`` and ``c``-``d`` (0 where they cross)."""
    d1, d2, d3, d4 = _cross(c, d, a), _cross(c, d, b), _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 and d2 and d3 and d4:
        return 0.0
    return min(_point_segment(a, c, d), _point_segment(b, c, d), _point_segment(c, a, b), _point_segment(d, a, b))


def simplify(points: list[Point], tolerance: float) -> list[Point]:
    """The points the path cannot do without: none left out is farther than ``tolerance`` from it."""
    if len(points) < 3:
        return list(points)
    keep = [False] * len(points)
    keep[0] = keep[-1] = True
    stack = [(0, len(points) - 1)]
    while stack:
        first, last = stack.pop()
        worst, index = -1.0, -1
        for i in range(first + 1, last):
            dist = _point_segment(points[i], points[first], points[last])
            if dist > worst:
                worst, index = dist, i
        if index > 0 and worst > tolerance:
            keep[index] = True
            stack += [(first, index), (index, last)]
    return [p for p, k in zip(points, keep) if k]


class Breadcrumbs:
    """The path from where it was reset (home) to the boat; ``record`` every tick the position is trusted.

    The crumbs live in an array (with each segment's length) so that the loop test of a new crumb
    is one pass over it: a tick drops at most one crumb, and the control loop has 20 ms for all."""

    def __init__(self, accuracy: float, capacity: int) -> None:
        self.accuracy, self.capacity = accuracy, capacity
        self._xy = np.zeros((0, 2))
        self._length = np.zeros(0)   # _length[i]: from crumb i to crumb i + 1
        self._n = 0
        self._last: Point | None = None
        self.usable = False

    @property
    def points(self) -> list[Point]:
        return [(n, e) for n, e in self._xy[:self._n].tolist()]

    def _store(self, points: list[Point]) -> None:
        self._n = len(points)
        self._xy[:self._n] = points if points else np.zeros((0, 2))
        if self._n > 1:
            self._length[:self._n - 1] = np.hypot(*np.diff(self._xy[:self._n], axis=0).T)
        self._last = points[-1] if points else None

    def reset(self, start: Point, accuracy: float, capacity: int) -> None:
        """A new path from ``start`` (home), with the parameters in force now."""
        self.accuracy, self.capacity = accuracy, capacity
        self._xy, self._length = np.zeros((capacity + 1, 2)), np.zeros(capacity + 1)
        self.usable = capacity > 0
        self._store([start] if self.usable else [])

    def record(self, pos: Point) -> str | None:
        """Drop a crumb if the boat has moved on; the reason if the path had to be given up."""
        last = self._last
        if not self.usable or last is None or math.dist(pos, last) < max(self.accuracy, 0.1):
            return None
        self._prune_loop(last, pos)
        n = self._n
        self._xy[n] = pos
        self._length[n - 1] = math.dist(self._last, pos)
        self._n, self._last = n + 1, pos
        if self._n >= self.capacity:
            self._store(simplify(self.points, self.accuracy))
            if self._n >= self.capacity:
                self._store([])
                self.usable = False
                return f"SmartRTL deactivated: path needs more than {self.capacity} points (SRTL_POINTS)"
        return None

    def _prune_loop(self, last: Point, pos: Point) -> None:
        """Cut the path back to the oldest segment the new leg comes within accuracy of.

        Only segments that can be that close are measured exactly: by the triangle inequality a
        segment within accuracy of the new leg starts within accuracy + both lengths of ``pos``."""
        old = self._n - 2   # segments 0..old-1; the last one joins the new leg: never a loop
        if old < 1:
            return
        xy = self._xy
        reach = np.hypot(xy[:old, 0] - pos[0], xy[:old, 1] - pos[1])
        near = np.flatnonzero(reach < self.accuracy + math.dist(last, pos) + self._length[:old])
        for i in near.tolist():
            a, b = (float(xy[i, 0]), float(xy[i, 1])), (float(xy[i + 1, 0]), float(xy[i + 1, 1]))
            if segment_distance(a, b, last, pos) < self.accuracy:
                self._n = i + 1
                self._last = a
                return

    def route(self, pos: Point) -> list[Point]:
        """The way back from ``pos``: the crumbs newest first, ending at the start (home)."""
        if not self.usable or not self._n:
            return []
        route = list(reversed(self.points))
        if len(route) > 1 and math.dist(pos, route[0]) < self.accuracy:
            route = route[1:]   # the boat is at the newest crumb already
        return route
