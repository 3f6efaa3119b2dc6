"""FOLLOW (Rover mode 6): keep a point offset from a lead boat, as ArduPilot's AP_Follow does, with what
a jet boat at speed needs besides.

As Rover: the point is the lead plus FOLL_OFS_X/Y (north/east, or forward/starboard of the lead's
heading with FOLL_OFS_TYPE 1; both 0: the offset the boat had on entering) and the boat sails at the
point's velocity plus FOLL_POS_P per metre it is off the point, capped by the limiter. Besides:

- the lead is predicted to now between reports (``core.follow``), and so is the point: with a
  forward/starboard offset it swings round with the lead's turn;
- the lead's velocity is the speed reference's feed-forward, so the surge LQR matches the lead's
  speed and the position error only trims it; the bow is laid off by the boat's own crab
  (``Guidance.crab``: course over ground minus heading) so that current and wind do not leave an
  offset, and leads by the heading prefilter's lag in the lead's turn (the bow goes where the boat
  sails: FOLL_YAW_BEHAVE is ignored, as Rover ignores it);
- never nearer than MARV_FOLL_SEP, whatever the offset: the point is kept ``SEP_POINT`` x that from
  the lead; the speed towards the lead is capped so that, should the lead brake at MARV_FOLL_DECEL
  or the boat have to, the boat still stops short of the line (``limits.approach_speed``, the line
  brought nearer by what the boat sails in the report's age); faster than that, or inside the line,
  the reverse bucket brakes and backs the boat off (a lead coming up from astern is sailed away from);
- a lead in the way to the point (the boat ahead of it, its point astern) is gone round, at
  ``DETOUR`` x its clearance, on the boat's side;
- the lead stopped (slower than the jet's steerage) with the boat near its point: station keeping
  there (``modes.station``), until the lead is under way again;
- a report older than MARV_FOLL_TMO: the speed falls, to zero at MARV_FOLL_HOLD; older: HOLD (and
  HOLD if FOLL_ENABLE is set to 0 meanwhile);
- a lead beyond FOLL_DIST_MAX: station keeping where the boat is until it is within 95 % again.
Entering is refused (DENIED, with the reason) with FOLL_ENABLE 0, no lead, or the lead too far.
"""

from __future__ import annotations

import enum
import math
from typing import TYPE_CHECKING

from marv_autopilot.core.follow import FollowState, LeadPrediction
from marv_autopilot.core.geo import bearing, distance, from_axes, to_axes, wrap_pi
from marv_autopilot.core.guidance.base import Point
from marv_autopilot.core.limits import approach_speed, clamp
from marv_autopilot.core.modes.base import (
    IDLE,
    Brake,
    Demand,
    Mode,
    ModeHost,
    ModeNumber,
    Steer,
)
from marv_autopilot.core.modes.station import StationKeeper
from marv_autopilot.core.types import Severity

if TYPE_CHECKING:
    from marv_autopilot.core.params import ParamStore

SEP_POINT = 1.5                                # the point is at least this many MARV_FOLL_SEP from the lead
STOPPED_BELOW = StationKeeper.STEERAGE         # m/s: a lead slower than this has stopped
UNDER_WAY = 1.5 * StationKeeper.STEERAGE       # m/s: a stopped lead faster than this is under way again
RESUME_SHARE = 0.95                            # back within this share of FOLL_DIST_MAX: follow again
CLOSING_MARGIN = 0.3                           # m/s above the allowed speed towards the lead: the bucket brakes
LINE_MARGIN = 1.0                              # m: the line kept is this beyond MARV_FOLL_SEP (an idling jet creeps)
CLEAR_M = 1.0                                  # m beyond the line: backing off ends
ESCAPE_SPEED = 3.0                             # m/s beyond the lead's own when it comes up from astern
DETOUR = 1.2                                   # a boat going round the lead aims this far out of SEP_POINT


class Phase(enum.Enum):
    TRACK = "track"
    STATION = "station"
    TOO_FAR = "too far"


class Follow(Mode):
    number = ModeNumber.FOLLOW
    requires_position = True

    def __init__(self) -> None:
        self.phase = Phase.TRACK
        self.state: FollowState | None = None     # this tick's, for the signal log; None outside FOLLOW
        self.keeper = StationKeeper()
        self.late = False                         # the lead's report is older than MARV_FOLL_TMO
        self.backing = False                      # inside MARV_FOLL_SEP (or closing too fast): backing off
        self._entry_offset: Point = (0.0, 0.0)
        self._hold_at: Point = (0.0, 0.0)

    # --- entering ---------------------------------------------------------------------------------
    def denied(self, v: ModeHost, t: float) -> str | None:
        p = v.params
        if not p.get_int("FOLL_ENABLE"):
            return "FOLL_ENABLE is 0"
        lead = v.lead.predict(t, v.plan.frame)
        if lead is None or lead.age > p["MARV_FOLL_HOLD"]:
            return f"no lead: {v.lead.missing(t)}"
        away = distance(v.position, lead.point)
        if away > p["FOLL_DIST_MAX"]:
            return f"lead {away:.0f} m away, beyond FOLL_DIST_MAX {p['FOLL_DIST_MAX']:g} m"
        return None

    def enter(self, v: ModeHost, t: float) -> str | None:
        refusal = self.denied(v, t)
        if refusal:
            return refusal
        lead = v.lead.predict(t, v.plan.frame)
        assert lead is not None
        dn, de = v.position[0] - lead.north, v.position[1] - lead.east
        if v.params.get_int("FOLL_OFS_TYPE") == 1:   # into the lead's forward/starboard axes
            dn, de = to_axes(dn, de, lead.heading)
        self._entry_offset = (dn, de)
        self.phase, self.late, self.backing = Phase.TRACK, False, False
        self.keeper.reset()
        v.report(f"FOLLOW: following system {lead.sysid}")
        return None

    def exit(self, v: ModeHost, t: float) -> None:
        self.state = None

    # --- each tick --------------------------------------------------------------------------------
    def update(self, v: ModeHost, t: float) -> Demand:
        p = v.params
        lead = v.lead.predict(t, v.plan.frame)
        if not p.get_int("FOLL_ENABLE"):
            v.fall_back(ModeNumber.HOLD, t, "FOLLOW: FOLL_ENABLE set to 0: HOLD")
            return IDLE
        if lead is None or lead.age > p["MARV_FOLL_HOLD"]:
            v.fall_back(ModeNumber.HOLD, t, f"FOLLOW: lead lost, no report for {v.lead.age(t):.1f} s: HOLD")
            return IDLE
        point, point_vel = self.target(lead, p)
        separation = distance(v.position, lead.point)
        demand = self._slowed(v, lead, self._demand(v, t, lead, point, point_vel, separation))
        demand = self._keep_apart(v, lead, separation, demand)
        self.state = self._record(v, t, lead, point, separation)
        return demand

    def target(self, lead: LeadPrediction, p: ParamStore) -> tuple[Point, Point]:
        """The point to keep and its velocity (NED): the lead plus the offset, never inside SEP_POINT x
        MARV_FOLL_SEP of it."""
        x, y = p["FOLL_OFS_X"], p["FOLL_OFS_Y"]
        if x == 0.0 and y == 0.0:
            x, y = self._entry_offset
        relative = p.get_int("FOLL_OFS_TYPE") == 1
        if relative:
            x, y = from_axes(x, y, lead.heading)
        least = SEP_POINT * p["MARV_FOLL_SEP"]
        length = math.hypot(x, y)
        if length < least:
            if length < 1e-3:   # no offset at all: astern of the lead
                x, y, length = -math.cos(lead.course), -math.sin(lead.course), 1.0
            x, y = x * least / length, y * least / length
        swing = lead.turn_rate if relative else 0.0   # a forward/starboard offset turns with the lead
        return (lead.north + x, lead.east + y), (lead.vel_n - swing * y, lead.vel_e + swing * x)

    def _demand(self, v: ModeHost, t: float, lead: LeadPrediction, point: Point, point_vel: Point,
                separation: float) -> Demand:
        p = v.params
        pos = v.position
        radius = p["LOIT_RADIUS"]
        dist_max = p["FOLL_DIST_MAX"]
        if separation > dist_max or (self.phase == Phase.TOO_FAR and separation > RESUME_SHARE * dist_max):
            if self.phase != Phase.TOO_FAR:
                self.phase, self._hold_at = Phase.TOO_FAR, pos
                self.keeper.reset()
                v.report(f"FOLLOW: lead {separation:.0f} m away, beyond FOLL_DIST_MAX {dist_max:g} m: holding",
                         Severity.WARNING)
            return self.keeper.update(v, t, self._hold_at, radius)
        if self.phase == Phase.TOO_FAR:
            self.phase = Phase.TRACK
            v.report("FOLLOW: lead within FOLL_DIST_MAX again, following")
        error_n, error_e = point[0] - pos[0], point[1] - pos[1]
        stopped = lead.speed < (UNDER_WAY if self.phase == Phase.STATION else STOPPED_BELOW)
        if stopped and (self.phase == Phase.STATION or math.hypot(error_n, error_e) < radius):
            if self.phase != Phase.STATION:
                self.phase = Phase.STATION
                self.keeper.reset()
            return self.keeper.update(v, t, point, radius)
        self.phase = Phase.TRACK
        v.guidance.target = point
        aim = self._round_the_lead(pos, lead, point, SEP_POINT * p["MARV_FOLL_SEP"])
        gain = p["FOLL_POS_P"]
        vel_n, vel_e = point_vel[0] + gain * (aim[0] - pos[0]), point_vel[1] + gain * (aim[1] - pos[1])
        course = math.atan2(vel_e, vel_n)
        # less the crab current and wind cause, ahead by the heading prefilter's lag in the lead's turn
        ahead = lead.turn_rate * v.guidance.heading_lag()
        return Steer(math.hypot(vel_n, vel_e), wrap_pi(course - v.guidance.crab + ahead))

    @staticmethod
    def _round_the_lead(pos: Point, lead: LeadPrediction, point: Point, clear: float) -> Point:
        """Where to make for: the point, or, if the lead lies within ``clear`` of the way there, the
        place ``DETOUR`` x ``clear`` abeam of the lead on the boat's side of it (a boat ahead of the lead
        with its point astern goes round the lead, not through it)."""
        dn, de = point[0] - pos[0], point[1] - pos[1]
        ln, le = lead.north - pos[0], lead.east - pos[1]
        length2 = dn * dn + de * de
        along = (ln * dn + le * de) / length2 if length2 > 0.0 else 0.0
        if not 0.0 < along < 1.0:
            return point
        side_n, side_e = dn * along - ln, de * along - le     # from the lead to the nearest place on the way
        off = math.hypot(side_n, side_e)
        if off >= clear:
            return point
        if off < 1e-3:   # the way runs through the lead: pass it to starboard of the way
            side_n, side_e, off = -de, dn, math.sqrt(length2)
        return lead.north + side_n / off * DETOUR * clear, lead.east + side_e / off * DETOUR * clear

    def _slowed(self, v: ModeHost, lead: LeadPrediction, demand: Demand) -> Demand:
        """Beyond MARV_FOLL_TMO without a report the speed falls, to zero at MARV_FOLL_HOLD."""
        p = v.params
        slow_from, hold_at = p["MARV_FOLL_TMO"], p["MARV_FOLL_HOLD"]
        late = lead.age > slow_from
        if late and not self.late:
            v.report(f"FOLLOW: no lead report for {lead.age:.1f} s, slowing", Severity.WARNING)
        elif self.late and not late:
            v.report("FOLLOW: lead reports again")
        self.late = late
        if late and isinstance(demand, Steer):
            share = clamp((hold_at - lead.age) / max(hold_at - slow_from, 1e-3), 0.0, 1.0)
            return Steer(demand.speed_ref * share, demand.heading_ref, demand.guidance)
        return demand

    def _keep_apart(self, v: ModeHost, lead: LeadPrediction, separation: float, demand: Demand) -> Demand:
        """MARV_FOLL_SEP whatever else is asked: cap the speed towards the lead, brake, back off."""
        p = v.params
        nav = v.nav
        to_lead = bearing(v.position, lead.point)
        c, s = math.cos(to_lead), math.sin(to_lead)
        towards = nav.vel_n * c + nav.vel_e * s               # the boat's speed towards the lead
        # the line, less what the boat sails before it hears of a change (the report's age)
        gap = separation - p["MARV_FOLL_SEP"] - LINE_MARGIN
        lead_away = lead.vel_n * c + lead.vel_e * s
        allowed = approach_speed(gap - max(towards, 0.0) * lead.age, p["MARV_FOLL_DECEL"], lead_away)
        self.backing = gap <= (CLEAR_M if self.backing else 0.0) or towards > allowed + CLOSING_MARGIN
        if self.backing:
            if abs(wrap_pi(to_lead - nav.psi)) > math.pi / 2:   # the lead is astern: sail away, faster than it comes
                return Steer(max(-lead_away, 0.0) + ESCAPE_SPEED, wrap_pi(to_lead + math.pi))
            return Brake(p["MARV_REV_MAX"]) if p["MARV_REV_MAX"] > 0.0 else IDLE
        if isinstance(demand, Steer):
            along = math.cos(demand.heading_ref - to_lead)
            if along > 0.0 and demand.speed_ref * along > allowed:
                return Steer(max(allowed, 0.0) / along, demand.heading_ref, demand.guidance)
        return demand

    def _record(self, v: ModeHost, t: float, lead: LeadPrediction, point: Point, separation: float) -> FollowState:
        along, across = to_axes(point[0] - v.position[0], point[1] - v.position[1], lead.course)
        phase = "back off" if self.backing else ("slowing" if self.late else self.phase.value)
        return FollowState(t, phase, lead.sysid, lead.north, lead.east, lead.vel_n, lead.vel_e, lead.heading,
                           lead.age, point[0], point[1], separation, along, across)
