"""Scoring a simulated run against its mission: cross-track error, speed tracking, approaches.

Pure: it is fed the true simulated state and the active mission item at each control tick,
so that the figures are those of the boat, not of the estimator.
"""

from __future__ import annotations

import math

import numpy as np


def distance_to_segment(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    """Shortest distance from p to the segment a-b (all local NED, metres)."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    if length2 == 0.0:
        return math.hypot(p[0] - ax, p[1] - ay)
    s = max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2))
    return math.hypot(p[0] - ax - s * dx, p[1] - ay - s * dy)


class CourseScorer:
    """Accumulates XTE to the active leg, speed error and the closest approach to each waypoint."""

    def __init__(self, waypoints: dict[int, tuple[float, float]], start: tuple[float, float]) -> None:
        """``waypoints`` maps mission seq -> (north, east) of each NAV_WAYPOINT, in mission order."""
        self.order = list(waypoints)
        self.waypoints = waypoints
        self._leg_start = {}
        prev = start
        for seq in self.order:
            self._leg_start[seq] = prev
            prev = waypoints[seq]
        self._wp = np.array([waypoints[s] for s in self.order], dtype=float).reshape(-1, 2)
        self._min2 = np.full(len(self.order), np.inf)
        self._xte: list[float] = []
        self._speed_err: list[float] = []

    def sample(self, north: float, east: float, u: float, active_seq: int | None, speed_ref: float | None) -> None:
        if len(self._wp):
            d2 = (self._wp[:, 0] - north) ** 2 + (self._wp[:, 1] - east) ** 2
            np.minimum(self._min2, d2, out=self._min2)
        if active_seq in self.waypoints:
            self._xte.append(distance_to_segment((north, east), self._leg_start[active_seq],
                                                 self.waypoints[active_seq]))
            if speed_ref is not None and math.isfinite(speed_ref):
                self._speed_err.append(speed_ref - u)

    def result(self) -> dict:
        xte = np.asarray(self._xte) if self._xte else np.zeros(1)
        se = np.asarray(self._speed_err) if self._speed_err else np.zeros(1)
        return {
            "xte_rms_m": float(np.sqrt(np.mean(xte**2))),
            "xte_p95_m": float(np.percentile(xte, 95)),
            "xte_max_m": float(np.max(xte)),
            "speed_err_rms_mps": float(np.sqrt(np.mean(se**2))),
            "min_wp_distance_m": [round(math.sqrt(d), 3) if math.isfinite(d) else None for d in self._min2],
        }
