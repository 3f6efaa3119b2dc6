"""Shore-side pilot input (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) as sticks, and how fresh it is.

Pure: the MAVLink edge (``mavlink.manual_control``) turns messages into a ``PilotInput`` with
``from_manual_control`` / ``from_rc_override``; the vehicle keeps the latest in ``PilotInputs``
and asks it each tick for the sticks still fresh (younger than RC_OVERRIDE_TIME). The axes are
ArduPilot Rover's: MANUAL_CONTROL ``y`` steers and ``z`` is the throttle, both -1000..1000 with 0
neutral and negative ``z`` astern (QGroundControl's virtual joystick and gamepads send a centred
throttle to a Rover); RC_CHANNELS_OVERRIDE channel 1 steers and channel 3 is the throttle
(RCMAP_ROLL 1, RCMAP_THROTTLE 3), 1100..1900 us around a 1500 us trim (RCn_MIN/MAX/TRIM defaults).
Sticks are -1..1 with positive steering to starboard and positive throttle ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marv_autopilot.core.limits import clamp
from marv_autopilot.core.types import ActuatorCommand

AXIS_FULL = 1000.0           # MANUAL_CONTROL full deflection
AXIS_UNUSED = 32767          # INT16_MAX: "this axis is not sent"
PWM_TRIM, PWM_HALF_RANGE = 1500.0, 400.0
PWM_RELEASE, PWM_IGNORE = 0, 65535   # RC_CHANNELS_OVERRIDE: give the channel back / leave it as it is
STEER_CHANNEL, THROTTLE_CHANNEL = 1, 3


@dataclass(frozen=True, slots=True)
class PilotInput:
    """The sticks at time ``t``: ``steering`` and ``throttle`` in -1..1 (starboard, ahead positive)."""

    steering: float
    throttle: float
    t: float
    source: str

    @property
    def centred(self) -> bool:
        return abs(self.steering) < 0.05 and abs(self.throttle) < 0.05

    def pwm(self, stick: float) -> int:
        """The stick as the RC pulse width RC_CHANNELS reports (1100..1900 us)."""
        return int(round(PWM_TRIM + PWM_HALF_RANGE * stick))


def _axis(value: int) -> float:
    if value == AXIS_UNUSED:
        return 0.0   # ArduPilot: an axis not sent is released (to neutral, as there is no radio)
    return clamp(value / AXIS_FULL, -1.0, 1.0)


def from_manual_control(y: int, z: int, t: float) -> PilotInput | None:
    """MANUAL_CONTROL's steering (y) and throttle (z); None for values that are not numbers."""
    if not all(isinstance(v, int) for v in (y, z)):
        return None
    return PilotInput(_axis(y), _axis(z), t, "MANUAL_CONTROL")


def _channel(pwm: int, previous: float) -> float | None:
    if pwm == PWM_IGNORE:
        return previous
    if pwm == PWM_RELEASE:
        return 0.0
    if not 800 <= pwm <= 2200:
        return None   # not a pulse width: refuse the message rather than guess
    return clamp((pwm - PWM_TRIM) / PWM_HALF_RANGE, -1.0, 1.0)


def from_rc_override(chan1: int, chan3: int, t: float, previous: PilotInput | None = None) -> PilotInput | None:
    """RC_CHANNELS_OVERRIDE's channel 1 (steering) and 3 (throttle); None if either is no pulse width."""
    steering = _channel(chan1, previous.steering if previous else 0.0)
    throttle = _channel(chan3, previous.throttle if previous else 0.0)
    if steering is None or throttle is None:
        return None
    return PilotInput(steering, throttle, t, "RC_CHANNELS_OVERRIDE")


def to_command(pilot: PilotInput, throttle_full: float, steering_full: float) -> ActuatorCommand:
    """MANUAL's direct drive: full stick is ``throttle_full`` % ahead (the bucket, 100 %, astern) and
    ``steering_full`` degrees (the limiter still enforces every limit)."""
    return ActuatorCommand(throttle_pct=max(pilot.throttle, 0.0) * throttle_full,
                           steering_deg=-pilot.steering * steering_full,   # + port on the DbW, + starboard on the stick
                           reverse_pct=max(-pilot.throttle, 0.0) * 100.0)


def speed_at_full_stick(cruise_speed: float, cruise_throttle: float, speed_max: float) -> float:
    """The speed a full throttle stick asks for in ACRO/STEERING/SIMPLE: CRUISE_SPEED scaled to 100 %
    throttle (ArduPilot's rule), at most MARV_SPEED_MAX."""
    if cruise_throttle <= 0.0:
        return min(cruise_speed, speed_max)
    return min(cruise_speed * 100.0 / cruise_throttle, speed_max)


class PilotInputs:
    """The latest shore-side input; fresh while younger than the timeout (RC_OVERRIDE_TIME)."""

    def __init__(self) -> None:
        self.last: PilotInput | None = None

    def update(self, pilot: PilotInput) -> None:
        if all(math.isfinite(v) for v in (pilot.steering, pilot.throttle, pilot.t)):
            self.last = pilot

    def fresh(self, t: float, timeout: float) -> PilotInput | None:
        last = self.last
        return last if last is not None and t - last.t <= timeout else None

    def lost(self, t: float, timeout: float) -> bool:
        """Input was coming and has fallen silent beyond the timeout."""
        return self.last is not None and t - self.last.t > timeout

    def clear(self) -> None:
        self.last = None
