"""SIMPLE: the sticks point where to go, whatever the boat's heading (ArduPilot Rover's mode_simple):
throttle stick ahead means along the heading the mode was entered with (SIMPLE_TYPE 0) or north
(1), steering stick right means 90 deg clockwise of that; the deflection is the speed. Sticks
centred: stop."""

from __future__ import annotations

import math

from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.manual_input import speed_at_full_stick
from marv_autopilot.core.modes.base import IDLE, Demand, Mode, ModeHost, ModeNumber, Steer


class Simple(Mode):
    number = ModeNumber.SIMPLE
    requires_position = True
    piloted = True

    def __init__(self) -> None:
        self.reference = 0.0   # rad: the direction of "throttle stick ahead"

    def enter(self, v: ModeHost, t: float) -> str | None:
        self.reference = v.nav.psi if v.params.get_int("SIMPLE_TYPE") == 0 and v.nav is not None else 0.0
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        sticks = v.pilot_sticks
        if sticks is None or not v.armed or sticks.centred:
            return IDLE
        p = v.params
        deflection = min(math.hypot(sticks.throttle, sticks.steering), 1.0)
        heading = wrap_pi(self.reference + math.atan2(sticks.steering, sticks.throttle))
        speed = deflection * speed_at_full_stick(p["CRUISE_SPEED"], p["CRUISE_THROTTLE"], p["MARV_SPEED_MAX"])
        return Steer(speed, heading)
