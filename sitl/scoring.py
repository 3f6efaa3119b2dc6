"""Scoring a simulated run against its mission: cross-track error, speed tracking, approaches.

Pure: it is fed the true simulated state and the active mission item at each control tick,
so that the figures are those of the boat, not of the estimator.
"""

from __future__ import annotations

import math

import numpy as np


Leg = tuple[float, float, float, float, float]
"""A segment as ``distances_to_legs`` takes it: start (ax, ay), extent (dx, dy) and its squared length."""

NO_LEG = -1
"""A sample taken off any leg (not in AUTO, or on a loiter, RTL or delay item): no XTE."""
BLOCK = 4096
"""Samples kept before they are scored in one numpy pass: constant memory, a few passes a minute."""


def leg(a: tuple[float, float], b: tuple[float, float]) -> Leg:
    """The segment a-b for ``distances_to_legs``."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    return ax, ay, dx, dy, dx * dx + dy * dy


def distances_to_legs(points: np.ndarray, legs: np.ndarray) -> np.ndarray:
    """Shortest distance from each point (rows of x, y) to its segment (rows of ``Leg``), local NED, metres."""
    ax, ay, dx, dy, length2 = legs.T
    px, py = points[:, 0] - ax, points[:, 1] - ay
    along = np.divide(px * dx + py * dy, length2, out=np.zeros_like(px), where=length2 > 0.0)
    s = np.clip(along, 0.0, 1.0)   # a zero-length leg is its start point
    return np.hypot(px - s * dx, py - s * dy)


def distance_to_segment(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    """Shortest distance from p to the segment a-b (all local NED, metres)."""
    return float(distances_to_legs(np.array([p], dtype=float), np.array([leg(a, b)]))[0])


class ErrorStats:
    """RMS, maximum and percentiles of a non-negative error, in constant memory: running sums and a
    histogram of ``bin_m`` bins (anything beyond the last bin counts in it; the maximum stays exact).

    Samples are taken in blocks: ``add`` keeps one, and every ``BLOCK`` samples (or when a figure is
    read) they go into the sums and the histogram in one numpy pass.
    """

    def __init__(self, bin_m: float = 0.01, bins: int = 100_000) -> None:
        self.bin_m = bin_m
        self._hist = np.zeros(bins, dtype=np.int64)
        self._n = 0
        self._sq = 0.0
        self._max = 0.0
        self._pending: list[float] = []

    def add(self, x: float) -> None:
        self._pending.append(x)
        if len(self._pending) >= BLOCK:
            self._take_pending()

    def extend(self, xs: np.ndarray) -> None:
        """Take a block of samples at once."""
        if len(xs):
            self._take_pending()
            self._take(np.asarray(xs, dtype=float))

    def _take_pending(self) -> None:
        pending, self._pending = self._pending, []
        if pending:
            self._take(np.array(pending, dtype=float))

    def _take(self, xs: np.ndarray) -> None:
        bins = np.minimum((xs / self.bin_m).astype(np.int64), len(self._hist) - 1)
        self._hist += np.bincount(bins, minlength=len(self._hist))
        self._n += len(xs)
        self._sq = sum((xs * xs).tolist(), self._sq)   # summed in sample order, as one at a time
        self._max = max(self._max, float(xs.max()))

    @property
    def n(self) -> int:
        return self._n + len(self._pending)

    @property
    def max(self) -> float:
        self._take_pending()
        return self._max

    @property
    def rms(self) -> float:
        self._take_pending()
        return math.sqrt(self._sq / self._n) if self._n else 0.0

    def percentile(self, q: float) -> float:
        """The q-quantile of the samples, to the middle of its bin (never above the max)."""
        self._take_pending()
        if not self._n:
            return 0.0
        i = int(np.searchsorted(np.cumsum(self._hist), q * self._n))
        return min((i + 0.5) * self.bin_m, self._max)


class CourseScorer:
    """Accumulates XTE to the active leg, speed error and the closest approach to each waypoint.

    The leg is the one actually sailed: from the waypoint the boat sailed from (the start, first)
    to the active one, so that a DO_JUMP back to an earlier waypoint, or a cursor moved from the
    ground station, is scored against the line the sequencer steers, not the file's next leg.

    Each control tick only keeps its sample (position, speed, references and the leg sailed);
    every ``BLOCK`` samples one numpy pass works out their XTE, speed errors and the closest
    approaches. Memory stays constant however long the run (a soak flies for hours): RMS figures
    are running sums, and the XTE's 95th percentile comes from a histogram of 1 cm bins.
    """

    def __init__(self, waypoints: dict[int, tuple[float, float]], start: tuple[float, float]) -> None:
        """``waypoints`` maps mission seq -> (north, east) of each NAV_WAYPOINT, in mission order."""
        self.order = list(waypoints)
        self.waypoints = waypoints
        self._start = start
        self._legs: list[Leg] = []                            # every leg sailed so far
        self._leg_ids: dict[tuple[int | None, int], int] = {}  # (sailed from, towards) -> its place in _legs
        self._from: int | None = None    # the waypoint the active leg starts at (None: the start)
        self._towards: int | None = None
        self._leg = NO_LEG               # the active leg's place in _legs
        self._wp = np.array([waypoints[s] for s in self.order], dtype=float).reshape(-1, 2)
        self._min2 = np.full(len(self.order), np.inf)
        self._samples: list[tuple[float, float, float, int, float, float]] = []   # not yet scored
        self._xte = ErrorStats()    # 1 cm bins up to 1 km
        self._speed = [0, 0.0]      # samples, sum of squared errors against the tracked reference
        self._demand = [0, 0.0]     # ... against the guidance's raw demand

    def sample(self, north: float, east: float, u: float, active_seq: int | None, speed_ref: float | None,
               speed_demand: float | None = None) -> None:
        """``speed_ref``: the reference the surge loop tracks; ``speed_demand``: the guidance's raw demand
        (None, or not finite: not scored)."""
        if active_seq != self._towards and active_seq is not None:
            self._sail_towards(active_seq)
        on_leg = self._leg if active_seq is not None else NO_LEG
        self._samples.append((north, east, u, on_leg, math.nan if speed_ref is None else speed_ref,
                              math.nan if speed_demand is None else speed_demand))
        if len(self._samples) >= BLOCK:
            self._score()

    def _sail_towards(self, seq: int) -> None:
        """The active item changed: the new leg starts at the waypoint just sailed to."""
        if seq not in self.waypoints:   # a loiter, RTL or delay item: no leg to score
            self._leg = NO_LEG
            return
        if self._towards is not None:
            self._from = self._towards
        self._towards = seq
        key = (self._from, seq)
        found = self._leg_ids.get(key)
        if found is None:
            start = self._start if self._from is None else self.waypoints[self._from]
            found = self._leg_ids[key] = len(self._legs)
            self._legs.append(leg(start, self.waypoints[seq]))
        self._leg = found

    @property
    def xte_rms(self) -> float:
        """The XTE RMS so far (for progress lines during a run)."""
        self._score()
        return self._xte.rms

    def _score(self) -> None:
        """Score the samples kept so far: XTE and speed errors on a leg, approaches to every waypoint."""
        samples, self._samples = self._samples, []
        if not samples:
            return
        block = np.array(samples, dtype=float)
        pos = block[:, :2]
        if len(self._wp):
            d2 = (self._wp[:, 0, None] - pos[:, 0]) ** 2 + (self._wp[:, 1, None] - pos[:, 1]) ** 2
            np.minimum(self._min2, d2.min(axis=1), out=self._min2)
        sailing = block[block[:, 3] != NO_LEG]
        if not len(sailing):
            return
        legs = np.array(self._legs, dtype=float)[sailing[:, 3].astype(np.int64)]
        self._xte.extend(distances_to_legs(sailing[:, :2], legs))
        u = sailing[:, 2]
        for acc, reference in ((self._speed, sailing[:, 4]), (self._demand, sailing[:, 5])):
            scored = np.isfinite(reference)
            acc[0] += int(np.count_nonzero(scored))
            acc[1] = sum(((reference[scored] - u[scored]) ** 2).tolist(), acc[1])

    def result(self) -> dict:
        self._score()
        return {
            "xte_rms_m": self._xte.rms,
            "xte_p95_m": self._xte.percentile(0.95),
            "xte_max_m": self._xte.max,
            "speed_err_rms_mps": math.sqrt(self._speed[1] / self._speed[0]) if self._speed[0] else 0.0,
            "speed_demand_err_rms_mps": math.sqrt(self._demand[1] / self._demand[0]) if self._demand[0] else 0.0,
            "min_wp_distance_m": [round(math.sqrt(d), 3) if math.isfinite(d) else None for d in self._min2],
        }
