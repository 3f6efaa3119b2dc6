"""Scoring a simulated run against its mission: cross-track error, speed tracking, approaches.

Pure: it is fed the true simulated state and the active mission item at each control tick,
so that the figures are those of the boat, not of the estimator.
"""

from __future__ import annotations

import math

import numpy as np

from marv_autopilot.core.limits import clamp


Leg = tuple[float, float, float, float, float]
"""A segment as ``distance_to_leg`` takes it: start (ax, ay), extent (dx, dy) and its squared length."""


def leg(a: tuple[float, float], b: tuple[float, float]) -> Leg:
    """The segment a-b for ``distance_to_leg``."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    return ax, ay, dx, dy, dx * dx + dy * dy


def distance_to_leg(x: float, y: float, segment: Leg) -> float:
    """Shortest distance from (x, y) to the segment (all local NED, metres)."""
    ax, ay, dx, dy, length2 = segment
    px, py = x - ax, y - ay
    if length2 == 0.0:
        return math.hypot(px, py)
    s = clamp((px * dx + py * dy) / length2, 0.0, 1.0)
    return math.hypot(px - s * dx, py - s * dy)


def distance_to_segment(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    """Shortest distance from p to the segment a-b (all local NED, metres)."""
    return distance_to_leg(p[0], p[1], leg(a, b))


class ErrorStats:
    """RMS, maximum and percentiles of a non-negative error, in constant memory: running sums and a
    histogram of ``bin_m`` bins (anything beyond the last bin counts in it; the maximum stays exact)."""

    def __init__(self, bin_m: float = 0.01, bins: int = 100_000) -> None:
        self.bin_m = bin_m
        self._hist = [0] * bins
        self.n = 0
        self._sq = 0.0
        self.max = 0.0

    def add(self, x: float) -> None:
        bin_ = int(x / self.bin_m)
        last = len(self._hist) - 1
        self._hist[min(bin_, last)] += 1
        self.n += 1
        self._sq += x * x
        if x > self.max:   # max() as a comparison: 50 times a second
            self.max = x

    @property
    def rms(self) -> float:
        return math.sqrt(self._sq / self.n) if self.n else 0.0

    def percentile(self, q: float) -> float:
        """The q-quantile of the samples, to the middle of its bin (never above the max)."""
        if not self.n:
            return 0.0
        rank = q * self.n
        seen = 0
        for i, count in enumerate(self._hist):
            seen += count
            if seen >= rank:
                return min((i + 0.5) * self.bin_m, self.max)
        return self.max


class CourseScorer:
    """Accumulates XTE to the active leg, speed error and the closest approach to each waypoint.

    The leg is the one actually sailed: from the waypoint the boat sailed from (the start, first)
    to the active one, so that a DO_JUMP back to an earlier waypoint, or a cursor moved from the
    ground station, is scored against the line the sequencer steers, not the file's next leg.

    The closest approaches are worked out in blocks of positions rather than per sample: one
    numpy pass per few thousand samples instead of five per control tick, the same minima.
    Memory stays constant however long the run (a soak flies for hours): RMS figures are running
    sums, and the XTE's 95th percentile comes from a histogram of 1 cm bins.
    """

    BLOCK = 4096

    def __init__(self, waypoints: dict[int, tuple[float, float]], start: tuple[float, float]) -> None:
        """``waypoints`` maps mission seq -> (north, east) of each NAV_WAYPOINT, in mission order."""
        self.order = list(waypoints)
        self.waypoints = waypoints
        self._start = start
        self._legs: dict[tuple[int | None, int], Leg] = {}   # (sailed from, towards) -> the leg
        self._from: int | None = None    # the waypoint the active leg starts at (None: the start)
        self._towards: int | None = None
        self._leg: Leg | None = None
        self._wp = np.array([waypoints[s] for s in self.order], dtype=float).reshape(-1, 2)
        self._min2 = np.full(len(self.order), np.inf)
        self._track: list[tuple[float, float]] = []   # positions not yet in _min2
        self._xte = ErrorStats()    # 1 cm bins up to 1 km
        self._speed = [0, 0.0]      # samples, sum of squared errors against the tracked reference
        self._demand = [0, 0.0]     # ... against the guidance's raw demand

    def sample(self, north: float, east: float, u: float, active_seq: int | None, speed_ref: float | None,
               speed_demand: float | None = None) -> None:
        """``speed_ref``: the reference the surge loop tracks; ``speed_demand``: the guidance's raw demand."""
        track = self._track
        track.append((north, east))
        if len(track) >= self.BLOCK:
            self._closest()
        if active_seq != self._towards and active_seq is not None:
            self._sail_towards(active_seq)
        active = self._leg if active_seq is not None else None
        if active is not None:
            self._xte.add(distance_to_leg(north, east, active))
            if speed_ref is not None and math.isfinite(speed_ref):   # written out: 50 times a second
                acc = self._speed
                acc[0] += 1
                acc[1] += (speed_ref - u) ** 2
            if speed_demand is not None and math.isfinite(speed_demand):
                acc = self._demand
                acc[0] += 1
                acc[1] += (speed_demand - u) ** 2

    def _sail_towards(self, seq: int) -> None:
        """The active item changed: the new leg starts at the waypoint just sailed to."""
        if seq not in self.waypoints:   # a loiter, RTL or delay item: no leg to score
            self._leg = None
            return
        if self._towards is not None:
            self._from = self._towards
        self._towards = seq
        key = (self._from, seq)
        found = self._legs.get(key)
        if found is None:
            start = self._start if self._from is None else self.waypoints[self._from]
            found = self._legs[key] = leg(start, self.waypoints[seq])
        self._leg = found

    @property
    def xte_rms(self) -> float:
        """The XTE RMS so far (cheap: for progress lines during a run)."""
        return self._xte.rms

    def _closest(self) -> None:
        track, self._track = self._track, []
        if len(self._wp) and track:
            pos = np.array(track, dtype=float)
            d2 = (self._wp[:, 0, None] - pos[:, 0]) ** 2 + (self._wp[:, 1, None] - pos[:, 1]) ** 2
            np.minimum(self._min2, d2.min(axis=1), out=self._min2)

    def result(self) -> dict:
        self._closest()
        return {
            "xte_rms_m": self._xte.rms,
            "xte_p95_m": self._xte.percentile(0.95),
            "xte_max_m": self._xte.max,
            "speed_err_rms_mps": math.sqrt(self._speed[1] / self._speed[0]) if self._speed[0] else 0.0,
            "speed_demand_err_rms_mps": math.sqrt(self._demand[1] / self._demand[0]) if self._demand[0] else 0.0,
            "min_wp_distance_m": [round(math.sqrt(d), 3) if math.isfinite(d) else None for d in self._min2],
        }
