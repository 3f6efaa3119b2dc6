"""MANUAL: the operator rides; from shore, while armed, the sticks drive throttle and steering directly."""

from __future__ import annotations

from marv_autopilot.core.manual_input import to_command
from marv_autopilot.core.modes.base import IDLE, Demand, Direct, Mode, ModeHost, ModeNumber


class Manual(Mode):
    number = ModeNumber.MANUAL
    piloted = True

    def update(self, v: ModeHost, t: float) -> Demand:
        sticks = v.pilot_sticks
        if sticks is None or not v.armed:
            return IDLE
        return Direct(to_command(sticks, v.params["MARV_THR_MAX"], v.params["MARV_STEER_MAX"]))
