"""GUIDED: go to the commanded point (DO_REPOSITION, go-to, a position target), then loiter there;
or hold a commanded heading (or turn rate) and speed while a companion keeps sending them.

The sub-modes are ArduPilot Rover's (mode_guided): a position target, heading-and-speed and
turn-rate-and-speed. The last two must be renewed: after ``VELOCITY_TIMEOUT_S`` without one the
boat says so in ArduPilot's words and, being a boat, loiters where it is. As there, the mode takes
its own targets and checks them (``goto``, ``set_velocity``); the vehicle only switches to GUIDED.
"""

from __future__ import annotations

import enum
import math

from marv_autopilot.core.events import Result
from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.mission.items import position_problem
from marv_autopilot.core.modes.base import Demand, Mode, ModeHost, ModeNumber, Steer
from marv_autopilot.core.modes.station import StationKeeper
from marv_autopilot.core.types import Severity, finite

VELOCITY_TIMEOUT_S = 3.0                  # ArduPilot Rover's guided heading/turn-rate time-out
HEADING_LEAD = math.radians(45.0)         # a turn-rate target never runs further ahead of the boat


class Target(enum.Enum):
    POSITION = "position"
    HEADING = "heading and speed"
    TURN_RATE = "turn rate and speed"


class Guided(Mode):
    number = ModeNumber.GUIDED
    requires_position = True

    def __init__(self) -> None:
        self.target: Point | None = None
        self.speed: float | None = None
        self._start: Point | None = None
        self.arrived = False
        self.behaviour = StationKeeper()
        self.kind = Target.POSITION
        self.heading = 0.0                # rad (HEADING and TURN_RATE)
        self.turn_rate = 0.0              # rad/s (TURN_RATE)
        self.target_speed = 0.0           # m/s (HEADING and TURN_RATE); negative (astern) is stopped
        self.updated_at = 0.0
        self._t: float | None = None

    def set_target(self, v: ModeHost, target: Point, speed: float | None) -> None:
        self.target, self.speed, self._start, self.arrived = target, speed, v.position, False
        self.kind = Target.POSITION
        self.behaviour.reset()

    def goto(self, v: ModeHost, lat: float, lon: float, speed: float | None) -> Result | None:
        """Aim at (lat, lon) at ``speed`` (m/s; None or <= 0: the cruise speed); why not, if refused."""
        if position_problem(lat, lon):
            return Result("DENIED", f"invalid position {lat}, {lon}")
        if speed is not None and not (finite(speed) and speed <= v.params["MARV_SPEED_MAX"]):
            return Result("DENIED", f"invalid speed {speed}")
        if not v.position_ok:
            return Result("FAILED", "GUIDED requires a position estimate")
        self.set_target(v, v.plan.frame.to_ned(lat, lon), speed if speed and speed > 0 else None)
        return None

    def set_velocity(self, v: ModeHost, heading: float, speed: float, turn_rate: float | None,
                     t: float) -> str | None:
        """Hold ``heading`` (rad) or turn at ``turn_rate`` (rad/s), at ``speed`` (m/s, at most the GUIDED
        speed as ArduPilot constrains it); why not, if refused."""
        if not finite(heading, speed, *((turn_rate,) if turn_rate is not None else ())):
            return "target is not finite"
        top = self.speed or v.params["CRUISE_SPEED"]
        self.target_speed, self.updated_at = clamp(float(speed), -top, top), t
        if turn_rate is None:
            self.kind, self.heading = Target.HEADING, wrap_pi(float(heading))
            return None
        if self.kind != Target.TURN_RATE:
            self.heading, self._t = v.nav.psi, t
        self.kind, self.turn_rate = Target.TURN_RATE, float(turn_rate)
        return None

    def enter(self, v: ModeHost, t: float) -> str | None:
        if self.target is None or not v.guided_target_fresh:
            self.set_target(v, v.position, self.speed)
            self.arrived = True
        v.guided_target_fresh = False
        return None

    def exit(self, v: ModeHost, t: float) -> None:
        self.target = None
        self.kind = Target.POSITION

    def update(self, v: ModeHost, t: float) -> Demand:
        if self.kind != Target.POSITION:
            if t - self.updated_at <= VELOCITY_TIMEOUT_S:
                return self._velocity(v, t)
            v.report("target not received last 3secs, stopping", Severity.WARNING)
            self.set_target(v, v.position, self.speed)
            self.arrived = True   # a boat loiters where it is
        assert self.target is not None
        speed = self.speed if self.speed else v.params["CRUISE_SPEED"]
        if not self.arrived:
            leg = Leg(self._start or v.position, self.target, speed, v.params["WP_RADIUS"])
            out = v.guidance.update(t, v.position, v.nav.psi, leg)
            if not out.finished:
                return Steer(out.speed_ref, out.heading_ref, out)
            self.arrived = True
            v.report_reached_target()
        return self.behaviour.update(v, t, self.target, v.params["LOIT_RADIUS"])

    def _velocity(self, v: ModeHost, t: float) -> Demand:
        if self.kind == Target.TURN_RATE:
            dt = 0.0 if self._t is None else max(t - self._t, 0.0)
            psi = v.nav.psi
            lead = wrap_pi(self.heading + self.turn_rate * dt - psi)
            self.heading = wrap_pi(psi + clamp(lead, -HEADING_LEAD, HEADING_LEAD))
        self._t = t
        return Steer(max(self.target_speed, 0.0), self.heading)
