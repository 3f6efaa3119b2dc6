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
    """Accumulates XTE to the active leg, speed error and the closest approach to each waypoint.

    The closest approaches are worked out in blocks of positions rather than per sample: one
    numpy pass per few thousand samples instead of five per control tick, the same minima.
    """

    BLOCK = 4096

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
        self._track: list[tuple[float, float]] = []   # positions not yet in _min2
        self._xte: list[float] = []
        self._speed_err: list[float] = []
        self._demand_err: list[float] = []

    def sample(self, north: float, east: float, u: float, active_seq: int | None, speed_ref: float | None,
               speed_demand: float | None = None) -> None:
        """``speed_ref``: the reference the surge loop tracks; ``speed_demand``: the guidance's raw demand."""
        self._track.append((north, east))
        if len(self._track) >= self.BLOCK:
            self._closest()
        if active_seq in self.waypoints:
            self._xte.append(distance_to_segment((north, east), self._leg_start[active_seq],
                                                 self.waypoints[active_seq]))
            if speed_ref is not None and math.isfinite(speed_ref):
                self._speed_err.append(speed_ref - u)
            if speed_demand is not None and math.isfinite(speed_demand):
                self._demand_err.append(speed_demand - u)

    def _closest(self) -> None:
        track, self._track = self._track, []
        if len(self._wp) and track:
            pos = np.array(track, dtype=float)
            d2 = (self._wp[:, 0, None] - pos[:, 0]) ** 2 + (self._wp[:, 1, None] - pos[:, 1]) ** 2
            np.minimum(self._min2, d2.min(axis=1), out=self._min2)

    def result(self) -> dict:
        self._closest()
        xte = np.asarray(self._xte) if self._xte else np.zeros(1)
        se = np.asarray(self._speed_err) if self._speed_err else np.zeros(1)
        de = np.asarray(self._demand_err) if self._demand_err else np.zeros(1)
        return {
            "xte_rms_m": float(np.sqrt(np.mean(xte**2))),
            "xte_p95_m": float(np.percentile(xte, 95)),
            "xte_max_m": float(np.max(xte)),
            "speed_err_rms_mps": float(np.sqrt(np.mean(se**2))),
            "speed_demand_err_rms_mps": float(np.sqrt(np.mean(de**2))),
            "min_wp_distance_m": [round(math.sqrt(d), 3) if math.isfinite(d) else None for d in self._min2],
        }
