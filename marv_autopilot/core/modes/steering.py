"""STEERING: as ACRO, but the steering stick asks for a lateral acceleration (TURN_MAX_G at full
stick), so the same stick turns tighter slow than fast, as in ArduPilot Rover's mode_steering.
The turn rate is a / u (u at least U_FLOOR), capped at ACRO_TURN_RATE."""

from __future__ import annotations

import math

from marv_autopilot.core.manual_input import PilotInput
from marv_autopilot.core.modes.acro import Acro
from marv_autopilot.core.modes.base import ModeHost, ModeNumber

G = 9.80665
U_FLOOR = 1.0   # m/s: below it the rate would grow without bound


class Steering(Acro):
    number = ModeNumber.STEERING

    def turn_rate(self, v: ModeHost, sticks: PilotInput) -> float:
        lateral = sticks.steering * v.params["TURN_MAX_G"] * G
        cap = math.radians(v.params["ACRO_TURN_RATE"])
        rate = lateral / max(abs(v.nav.u), U_FLOOR)
        return max(-cap, min(cap, rate))
