"""The one place actuator limits are enforced, whatever mode or law produced the command.

Between the vehicle's controllers and the CAN bridge: throttle saturation (MARV_THR_MAX),
steering angle limit (MARV_STEER_MAX) and slew rate (MARV_STEER_RATE), the reverse lever
(MARV_REV_MAX: how far the bucket may be lowered), the maximum speed reference (MARV_SPEED_MAX).
A non-finite command never reaches the boat: it becomes zero throttle with the steering held
where it was. FOLLOW's minimum separation is a limit too: ``approach_speed`` is the one rule for how
fast the boat may close on the lead. The rate at which commands are *sent*
(MARV_CAN_CMD_HZ / MARV_CAN_IDLE_HZ) is the CAN bridge's watchdog-safe sender's business.
"""

from __future__ import annotations

import math

from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, finite


def clamp(value: float, lo: float, hi: float) -> float:
    """``value`` within [lo, hi]: ``min(max(value, lo), hi)`` exactly (NaN stays NaN)."""
    value = lo if lo > value else value
    return hi if hi < value else value


def approach_speed(gap: float, decel: float, away: float = 0.0) -> float:
    """The fastest the boat may move towards something ``gap`` metres beyond the line it must not
    cross, which moves away at ``away`` m/s (negative: comes closer), if both can shed speed at
    ``decel`` m/s/s: should it brake, the boat still stops before the line. Negative: it comes
    faster than the boat could stop for; the boat must move off."""
    room = 2.0 * decel * gap if gap > 0.0 and decel > 0.0 else 0.0
    return math.sqrt(room + away * away) if away >= 0.0 else math.sqrt(room) + away


class Limiter:
    """Saturates and slews commands; keeps the last steering sent for the rate limit."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self.last_steering_deg = 0.0
        self.rejected = 0  # non-finite commands replaced by zero throttle
        self._p = params.view(("MARV_THR_MAX", "MARV_STEER_MAX", "MARV_STEER_RATE", "MARV_SPEED_MAX",
                               "MARV_REV_MAX"))

    def speed_ref(self, speed: float) -> float:
        """A speed reference within [0, MARV_SPEED_MAX]; NaN becomes 0."""
        if not finite(speed):
            return 0.0
        return clamp(speed, 0.0, self._p["MARV_SPEED_MAX"])

    def apply(self, command: ActuatorCommand, dt: float) -> ActuatorCommand:
        """The command as it may go to the DbW units, ``dt`` seconds after the previous one."""
        throttle, steering, reverse = command.throttle_pct, command.steering_deg, command.reverse_pct
        if not finite(throttle, steering, reverse):
            self.rejected += 1
            throttle, reverse = 0.0, 0.0
            steering = steering if finite(steering) else self.last_steering_deg
        p = self._p
        throttle_max, steer_max, steer_rate = p["MARV_THR_MAX"], p["MARV_STEER_MAX"], p["MARV_STEER_RATE"]
        throttle = clamp(throttle, 0.0, throttle_max)
        reverse = clamp(reverse, 0.0, p["MARV_REV_MAX"])
        if throttle > 0.0:
            reverse = 0.0  # the units take one of APS and RPS, never both
        steering = clamp(steering, -steer_max, steer_max)
        if finite(dt) and dt > 0.0:
            step = steer_rate * dt
            steering = clamp(steering, self.last_steering_deg - step, self.last_steering_deg + step)
        self.last_steering_deg = steering
        return ActuatorCommand(throttle, steering, reverse)
