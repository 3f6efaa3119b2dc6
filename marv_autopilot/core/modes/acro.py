"""ACRO: the steering stick asks for a turn rate (ACRO_TURN_RATE at full stick), the throttle stick
for a speed; centred steering holds the heading. After ArduPilot Rover's mode_acro, on MARV's
speed and heading regulators: the turn rate moves a heading target the heading loop holds."""

from __future__ import annotations

import math

from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.manual_input import PilotInput, speed_at_full_stick
from marv_autopilot.core.modes.base import IDLE, Demand, Mode, ModeHost, ModeNumber, Steer

HEADING_LEAD = math.radians(45.0)   # the target never runs further ahead of the boat than this


class Acro(Mode):
    number = ModeNumber.ACRO
    requires_position = True   # the heading and speed loops need the navigation state
    piloted = True

    def __init__(self) -> None:
        self.heading: float | None = None
        self._t: float | None = None

    def enter(self, v: ModeHost, t: float) -> str | None:
        self.heading, self._t = None, None
        return None

    def turn_rate(self, v: ModeHost, sticks: PilotInput) -> float:
        """rad/s asked for by the steering stick."""
        return sticks.steering * math.radians(v.params["ACRO_TURN_RATE"])

    def speed(self, v: ModeHost, sticks: PilotInput) -> float:
        p = v.params
        return max(sticks.throttle, 0.0) * speed_at_full_stick(p["CRUISE_SPEED"], p["CRUISE_THROTTLE"],
                                                               p["MARV_SPEED_MAX"])

    def update(self, v: ModeHost, t: float) -> Demand:
        sticks = v.pilot_sticks
        psi = v.nav.psi
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        if sticks is None or not v.armed:
            self.heading = None
            return IDLE
        if self.heading is None:
            self.heading = psi
        lead = wrap_pi(self.heading + self.turn_rate(v, sticks) * dt - psi)
        self.heading = wrap_pi(psi + clamp(lead, -HEADING_LEAD, HEADING_LEAD))
        return Steer(self.speed(v, sticks), self.heading)
