"""Scoring a FOLLOW run against the lead's true state: offset error, separation, report age.

Pure. At each control tick in FOLLOW it is given the boat's true position, the lead's true
state and the station the FOLL_OFS parameters put beside that true lead (the mode's own rule,
applied to the truth rather than to what the radio said), and the age of the newest report the
boat has heard. The offset error is split along and across the lead's track (its course over
ground, its heading when stopped), with FOLLOW's signs: along + when the boat is behind its
station, across + when the station lies to starboard of the boat. Separation is the true
distance between the two boats' centres, counted in every mode once the lead is out. ``last``
holds the tick's figures for the signal log. With ``warmup_s`` the offset error is scored only from
that time of the run on: the catching up after a start from rest is then apart from how well the
boat keeps its station.
"""

from __future__ import annotations

import math

from marv_autopilot.core.geo import to_axes
from sitl.lead import LeadState
from sitl.scoring import ErrorStats


def offset_error(boat: tuple[float, float], station: tuple[float, float], track: float) -> tuple[float, float]:
    """(along, across) of station - boat in the axes of ``track`` (rad): along it, and to its starboard."""
    return to_axes(station[0] - boat[0], station[1] - boat[1], track)


class FollowScorer:
    """Accumulates the offset error in FOLLOW (from ``warmup_s`` on), the closest separation and the report ages."""

    def __init__(self, warmup_s: float = 0.0) -> None:
        self.warmup_s = warmup_s
        self._error = ErrorStats()
        self._along_sq = self._across_sq = 0.0
        self.separation_min = math.inf
        self._age_max = 0.0
        self._age_sum = 0.0
        self._age_n = 0
        self.following_s = 0.0
        self.last: tuple[float, float, float, float | None] | None = None   # along, across, separation, age

    def sample(self, t: float, dt: float, boat: tuple[float, float], lead: LeadState,
               station: tuple[float, float] | None, age: float | None) -> None:
        """One control tick; ``station`` None when the boat is not in FOLLOW (only separation counts)."""
        separation = math.hypot(boat[0] - lead.north, boat[1] - lead.east)
        if separation < self.separation_min:
            self.separation_min = separation
        along = across = math.nan
        if station is not None:
            along, across = offset_error(boat, station, lead.course)
        if station is not None and t >= self.warmup_s:
            self._error.add(math.hypot(along, across))
            self._along_sq += along * along
            self._across_sq += across * across
            self.following_s += dt
            if age is not None:
                self._age_n += 1
                self._age_sum += age
                self._age_max = max(self._age_max, age)
        self.last = (along, across, separation, age)

    def result(self) -> dict:
        n = self._error.n
        return {
            "follow_time_s": round(self.following_s, 3),
            "follow_err_rms_m": self._error.rms,
            "follow_err_p95_m": self._error.percentile(0.95),
            "follow_err_max_m": self._error.max,
            "follow_along_rms_m": math.sqrt(self._along_sq / n) if n else 0.0,
            "follow_across_rms_m": math.sqrt(self._across_sq / n) if n else 0.0,
            "follow_sep_min_m": self.separation_min if math.isfinite(self.separation_min) else None,
            "follow_age_mean_s": self._age_sum / self._age_n if self._age_n else None,
            "follow_age_max_s": self._age_max if self._age_n else None,
        }
