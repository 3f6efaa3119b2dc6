"""The lead boat as FOLLOW sees it: its position reports kept, aged and predicted to now.

Pure and clock-driven. The MAVLink edge hands over each GLOBAL_POSITION_INT or FOLLOW_TARGET as a
``LeadReport``; ``LeadTracker.report`` keeps those of the lead (FOLL_SYSID, or with 0 the first other
system heard, as ArduPilot's AP_Follow; never this vehicle, nor with 0 its ground station, whose
FOLLOW_TARGET is QGroundControl's "stream GCS position" only when asked for by id) and ``predict``
carries the last one forward to a given time: along a circle at the lead's speed and turn rate
(reported by FOLLOW_TARGET, else the change of its heading or course over the last second).

How old a report is: a report stamped by the lead's clock (FOLLOW_TARGET's timestamp,
GLOBAL_POSITION_INT's time_boot_ms) is placed on the vehicle's clock by the smallest
(arrival - stamp) of the last ``OFFSET_WINDOW_S``: the quickest report's delay is taken as none,
and every later one's extra delay (a radio retry, a burst) is then known. A one-way link cannot
show the quickest report's own latency: MARV_FOLL_LAT adds it. A report without a stamp is
MARV_FOLL_LAT old when it arrives.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from marv_autopilot.core.geo import LocalFrame, wrap_pi
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.mission.items import position_problem
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import finite

OFFSET_WINDOW_S = 20.0   # the lead's clock is placed by the quickest report of this long
REBOOT_BACK_S = 1.0      # a stamp this much behind the last one: the lead restarted its clock
TURN_MIN_SPEED = 1.0     # m/s: slower, a course says nothing of a turn and none is predicted
TURN_MAX = 0.6           # rad/s: no rescue boat turns faster (34 deg/s); a noisy estimate is capped
TURN_GAIN = 0.5          # share of each new turn-rate estimate taken (the rest is the last one's)
TURN_MIN_DT = 0.05       # s between reports below which a heading change is noise
TURN_WINDOW_S = 1.0      # s: a turn is the heading change over this long (a heading's noise over 1 s, not 0.2)


@dataclass(frozen=True, slots=True)
class LeadReport:
    """One position report of another system, decoded at the edge (angles rad, speeds m/s)."""

    sysid: int
    source: str                     # the message (each has its own clock)
    lat: float
    lon: float
    vel_n: float | None = None      # over ground; None if not reported
    vel_e: float | None = None
    heading: float | None = None
    yaw_rate: float | None = None
    stamp: float | None = None      # s on the lead's own clock; None if none


@dataclass(frozen=True, slots=True)
class LeadPrediction:
    """The lead where it is predicted to be now, in the vehicle's local NED frame."""

    sysid: int
    north: float
    east: float
    vel_n: float
    vel_e: float
    heading: float      # rad: reported (or its course), turned on by the turn rate
    turn_rate: float    # rad/s
    age: float          # s since the lead measured the position it is predicted from

    @property
    def point(self) -> tuple[float, float]:
        return self.north, self.east

    @property
    def speed(self) -> float:
        return math.hypot(self.vel_n, self.vel_e)

    @property
    def course(self) -> float:
        return math.atan2(self.vel_e, self.vel_n) if self.speed > TURN_MIN_SPEED else self.heading


@dataclass(frozen=True, slots=True)
class FollowState:
    """What FOLLOW does this tick, for the signal log and the run report (local NED, m, m/s, rad, s)."""

    t: float
    phase: str
    lead_sysid: int
    lead_north: float
    lead_east: float
    lead_vel_n: float
    lead_vel_e: float
    lead_heading: float
    report_age: float
    target_north: float
    target_east: float
    separation: float      # from the boat to the predicted lead
    along_error: float     # target - boat along the lead's course (+: the boat is behind its point)
    cross_error: float     # target - boat across it (+: the point lies to starboard of the boat)


@dataclass(frozen=True, slots=True)
class _Fix:
    t: float                # when the lead measured it, on the vehicle's clock
    lat: float
    lon: float
    vel_n: float
    vel_e: float
    heading: float
    turn_rate: float


class LeadClock:
    """Places one message's stamps on the vehicle's clock (see the module's docstring)."""

    def __init__(self) -> None:
        self._offsets: deque[tuple[float, float]] = deque()   # (arrival, arrival - stamp)
        self._last_stamp: float | None = None

    def sample_time(self, arrival: float, stamp: float | None) -> float:
        if stamp is None or not math.isfinite(stamp):
            return arrival
        if self._last_stamp is not None and stamp < self._last_stamp - REBOOT_BACK_S:
            self._offsets.clear()
        self._last_stamp = stamp
        offsets = self._offsets
        offsets.append((arrival, arrival - stamp))
        while offsets[0][0] < arrival - OFFSET_WINDOW_S:
            offsets.popleft()
        return stamp + min(o for _, o in offsets)


class LeadTracker:
    """The lead's last report and the rule choosing whose reports count; ``predict`` once per tick."""

    def __init__(self, params: ParamStore) -> None:
        self._p = params.view(("FOLL_SYSID", "SYSID_THISMAV", "SYSID_MYGCS", "MARV_FOLL_LAT", "MARV_FOLL_HOLD"))
        self.sysid: int | None = None
        self._fix: _Fix | None = None
        self._arrived = -math.inf
        self._clocks: dict[str, LeadClock] = {}
        self._headings: deque[tuple[float, float]] = deque()   # (t, heading) of the last TURN_WINDOW_S
        self._ned: tuple = (None, None, (0.0, 0.0))   # (fix, frame, point): converted once per fix and frame

    # --- whose reports --------------------------------------------------------------------------
    def _lead_of(self, sysid: int, t: float) -> bool:
        """Whether ``sysid``'s reports count now (choosing it with FOLL_SYSID 0 if none is followed)."""
        p = self._p
        wanted = int(p["FOLL_SYSID"])
        if sysid == int(p["SYSID_THISMAV"]):
            return False
        if wanted:
            chosen = sysid == wanted
        else:
            stale = t - self._arrived > p["MARV_FOLL_HOLD"]
            chosen = sysid != int(p["SYSID_MYGCS"]) and (self.sysid in (None, sysid) or stale)
        if chosen and sysid != self.sysid:
            self.sysid, self._fix, self._clocks = sysid, None, {}
            self._headings.clear()
        return chosen

    def report(self, t: float, r: LeadReport) -> bool:
        """Take ``r`` (arrived at ``t``) if it is the lead's and a position; True if taken."""
        values = [r.lat, r.lon] + [x for x in (r.vel_n, r.vel_e, r.heading, r.yaw_rate) if x is not None]
        if not finite(*values):
            return False
        if position_problem(r.lat, r.lon) is not None or not self._lead_of(r.sysid, t):
            return False
        sample = self._clocks.setdefault(r.source, LeadClock()).sample_time(t, r.stamp)
        last = self._fix
        if last is not None and sample <= last.t:
            return False   # late or repeated: the lead has already been seen since
        self._arrived = t
        self._fix = self._new_fix(sample, r, last)
        return True

    def _new_fix(self, t: float, r: LeadReport, last: _Fix | None) -> _Fix:
        gap = t - last.t if last is not None else math.inf
        vel_n, vel_e = r.vel_n, r.vel_e
        if vel_n is None or vel_e is None:   # a position only: its change since the last one
            vel_n = vel_e = 0.0
            if last is not None and TURN_MIN_DT <= gap <= self._p["MARV_FOLL_HOLD"]:
                frame = LocalFrame(last.lat, last.lon)
                dn, de = frame.to_ned(r.lat, r.lon)
                vel_n, vel_e = dn / gap, de / gap
        moving = math.hypot(vel_n, vel_e) > TURN_MIN_SPEED
        course = math.atan2(vel_e, vel_n) if moving else None
        heading = r.heading if r.heading is not None else (course if course is not None else
                                                             (last.heading if last is not None else 0.0))
        turn = self._turn_rate(t, heading, gap, moving, last)
        if r.yaw_rate is not None:
            turn = r.yaw_rate
        return _Fix(t, r.lat, r.lon, vel_n, vel_e, wrap_pi(heading),
                    clamp(turn, -TURN_MAX, TURN_MAX) if moving else 0.0)

    def _turn_rate(self, t: float, heading: float, gap: float, moving: bool, last: _Fix | None) -> float:
        """The heading's change over the last TURN_WINDOW_S, low-passed; 0 when slow or after a gap."""
        history = self._headings
        if last is None or not moving or gap > self._p["MARV_FOLL_HOLD"]:
            history.clear()
        history.append((t, heading))
        while len(history) > 2 and history[1][0] <= t - TURN_WINDOW_S:
            history.popleft()
        t0, h0 = history[0]
        if last is None or t - t0 < TURN_MIN_DT:
            return 0.0
        return last.turn_rate + TURN_GAIN * (wrap_pi(heading - h0) / (t - t0) - last.turn_rate)

    # --- where it is now ------------------------------------------------------------------------
    def age(self, t: float) -> float:
        """Seconds since the lead measured its last report (inf if none)."""
        fix = self._fix
        return math.inf if fix is None else t - fix.t + self._p["MARV_FOLL_LAT"]

    def missing(self, t: float) -> str:
        """Why there is no lead to follow, for a refusal."""
        if self.sysid is None:
            wanted = int(self._p["FOLL_SYSID"])
            return f"no position from system {wanted}" if wanted else "no other system publishes its position"
        return f"no position from system {self.sysid} for {self.age(t):.1f} s"

    def predict(self, t: float, frame: LocalFrame | None) -> LeadPrediction | None:
        """The lead at ``t``, carried on from its last report at most MARV_FOLL_HOLD; None if none."""
        fix = self._fix
        if fix is None or frame is None:
            return None
        if self._ned[0] is not fix or self._ned[1] is not frame:
            self._ned = (fix, frame, frame.to_ned(fix.lat, fix.lon))
        north, east = self._ned[2]
        age = self.age(t)
        dt = clamp(age, 0.0, self._p["MARV_FOLL_HOLD"])
        speed, course, turn = math.hypot(fix.vel_n, fix.vel_e), math.atan2(fix.vel_e, fix.vel_n), fix.turn_rate
        turned = turn * dt
        if abs(turned) < 1e-6:
            north, east = north + fix.vel_n * dt, east + fix.vel_e * dt
        else:
            north += speed / turn * (math.sin(course + turned) - math.sin(course))
            east += speed / turn * (math.cos(course) - math.cos(course + turned))
        vel_n, vel_e = speed * math.cos(course + turned), speed * math.sin(course + turned)
        return LeadPrediction(self.sysid, north, east, vel_n, vel_e, wrap_pi(fix.heading + turned), turn, age)
