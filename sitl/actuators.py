"""The two actuators between a DbW command and the jet: the NCU's steering stepper and the engine.

``SteeringActuator`` reproduces the NCU firmware loop (reference §4.2) rather than a generic
rate limit, because the heading controller's stability margins depend on its deadband and lag.
``ThrottleActuator`` is the TCU's APS output followed by a first-order engine/jet lag.
Both are stepped with the simulator's dt and keep their own internal timing.
"""

from __future__ import annotations

import math
from collections import deque
from itertools import islice

from marv_autopilot.core.limits import clamp

NCU_LOOP_S = 0.017
"""NCU main loop: one velocity command to the stepper driver per pass."""
NCU_SAMPLES_PER_LOOP = 5
"""The angle is sampled every 3.4 ms, 5 times per loop, into a 10-sample ring buffer."""
NCU_GAIN = 215.0
"""Stepper velocity per degree of error, microsteps/s/deg (43 x 5 in the firmware)."""
NCU_DEADBAND_DEG = 0.5
MICROSTEPS_PER_REV = 200 * 32
"""200-step motor at microstep resolution code 5 (1/32)."""
PULLEY_RATIO = 26.0 / 50.0
"""Handlebar turns per motor turn: the firmware's 50/26 pulley pair, motor on the small pulley.

The firmware defines the ratio without using it; we apply it because the resulting loop
(6.3 deg/s per deg of error, time constant 0.16 s, plus the ~24 ms feedback filter lag and the
17 ms loop) reproduces the ~0.25 s lag of the logged ``steering_angle`` behind ``steering_cmd``
in the autonomous segments; without it the servo would settle twice as fast.
"""
DEG_PER_MICROSTEP = 360.0 / MICROSTEPS_PER_REV * PULLEY_RATIO
"""Handlebar degrees per microstep (0.02925 deg)."""
DRIVER_ACCEL = 25000.0
"""Driver max acceleration/deceleration (motor configuration), read as microsteps/s^2: 731 deg/s^2
at the handlebar, so a 10 deg step is acceleration-limited for its first ~0.09 s."""
STEERING_LIMIT_DEG = 24.0
"""Nozzle travel, +/-24 deg (thesis table 3.3); the firmware itself has no angle limit."""
ENGINE_TAU_S = 0.25
"""Engine/jet time constant from APS to thrust (see ``ThrottleActuator``)."""


class SteeringActuator:
    """The NCU and its stepper: deadband, error-proportional stepper rate, lagged feedback.

    Every 17 ms loop the firmware takes e = target - filtered angle and commands the stepper at
    |215 e| microsteps/s (zero inside the 0.5 deg deadband). The filtered angle is the mean of
    the ring-buffer samples 5-9 back (17-30 ms old), so the loop acts on a lagged angle, which
    can make it overshoot a little. The driver ramps to the commanded
    velocity at its configured acceleration. The handlebar stops at the travel limits.
    """

    def __init__(self, angle_deg: float = 0.0, limit_deg: float = STEERING_LIMIT_DEG) -> None:
        if not (math.isfinite(angle_deg) and math.isfinite(limit_deg) and limit_deg > 0):
            raise ValueError(f"bad steering actuator set-up: angle={angle_deg!r} limit={limit_deg!r}")
        self.limit_deg = float(limit_deg)
        self._angle = clamp(float(angle_deg), -self.limit_deg, self.limit_deg)
        self._samples: deque[float] = deque([self._angle] * 2 * NCU_SAMPLES_PER_LOOP,
                                            maxlen=2 * NCU_SAMPLES_PER_LOOP)
        self._rate = 0.0          # handlebar deg/s now
        self._rate_cmd = 0.0      # deg/s commanded by the last loop
        self._sample_dt = NCU_LOOP_S / NCU_SAMPLES_PER_LOOP
        self._until_sample = 0.0
        self._sample_index = 0
        self.configure()

    def configure(self, fullstep_resolution: int = 200, max_acceleration: float = DRIVER_ACCEL) -> None:
        """Apply the driver's motor configuration (sent by the NCU at each 12 V Auto rise).

        The firmware's gain is in microsteps, so a different full-step resolution changes the
        handlebar rate per degree of error as well as the ramp.
        """
        if not (fullstep_resolution > 0 and max_acceleration > 0 and math.isfinite(max_acceleration)):
            raise ValueError(f"bad motor configuration: steps={fullstep_resolution!r} accel={max_acceleration!r}")
        self._deg_per_microstep = 360.0 / (fullstep_resolution * 32) * PULLEY_RATIO
        self._accel = max_acceleration * self._deg_per_microstep

    @property
    def angle_deg(self) -> float:
        """The true handlebar/nozzle angle (what the jet sees)."""
        return self._angle

    @property
    def rate_deg_s(self) -> float:
        """The handlebar's angular rate now (deg/s)."""
        return self._rate

    @property
    def measured_deg(self) -> float:
        """The NCU's filtered feedback angle (what log1NCU and the CAN status report)."""
        return sum(islice(self._samples, NCU_SAMPLES_PER_LOOP)) / NCU_SAMPLES_PER_LOOP

    def step(self, target_deg: float, dt: float) -> float:
        """Run the NCU for ``dt`` seconds towards ``target_deg``; return the true angle."""
        if not math.isfinite(target_deg):
            raise ValueError(f"steering target must be finite, got {target_deg!r}")
        if not dt >= 0.0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        remaining = dt
        until, angle, rate, rate_cmd = self._until_sample, self._angle, self._rate, self._rate_cmd
        accel, limit = self._accel, self.limit_deg
        while remaining > 1e-12:
            h = min(remaining, until)
            if rate or rate_cmd:   # at rest and told to stay (the deadband) nothing moves
                # the driver ramps the stepper towards the commanded rate at its acceleration
                dv = rate_cmd - rate
                if abs(dv) <= accel * h:
                    # reach the commanded rate within h: integrate the ramp, then the constant part
                    t_ramp = abs(dv) / accel
                    angle += rate * t_ramp + 0.5 * dv * t_ramp + rate_cmd * (h - t_ramp)
                    rate = rate_cmd
                else:
                    a = math.copysign(accel, dv)
                    angle += rate * h + 0.5 * a * h * h
                    rate += a * h
                if abs(angle) > limit:
                    angle = math.copysign(limit, angle)
                    rate = 0.0
            remaining -= h
            until -= h
            if until <= 1e-12:   # the next sample of the angle into the ring buffer
                self._samples.append(angle)
                until += self._sample_dt
                self._sample_index = index = (self._sample_index + 1) % NCU_SAMPLES_PER_LOOP
                if index == 0:   # every fifth sample the firmware's loop sets the stepper rate
                    e = target_deg - self.measured_deg
                    rate_cmd = 0.0 if abs(e) < NCU_DEADBAND_DEG else NCU_GAIN * e * self._deg_per_microstep
        self._until_sample, self._angle, self._rate, self._rate_cmd = until, angle, rate, rate_cmd
        return angle


class ThrottleActuator:
    """APS % command -> effective throttle of the jet, through a first-order lag.

    The TCU writes its APS output every 10 ms, so the electrical path is instantaneous at the
    simulator's rate; the lag is the engine spooling up and the jet's water column
    accelerating. tau = 0.25 s is what the two full-lever steps of the sea trials say: replaying
    ``dev_0623_accel_coast_1`` / ``_3`` with the throttle through this lag gives RMS u
    0.72 / 0.46 m/s at tau = 0, 0.60 / 0.29 at 0.2 s, 0.59 / 0.29 at 0.25 s, 0.59 / 0.32 at
    0.3 s and 0.70 / 0.60 at 0.5 s. Stepped exactly (exp(-dt/tau)), so any dt gives the same
    response.
    """

    def __init__(self, tau_s: float = ENGINE_TAU_S, throttle_pct: float = 0.0) -> None:
        if not (tau_s >= 0.0 and math.isfinite(tau_s)):
            raise ValueError(f"engine time constant must be >= 0, got {tau_s!r}")
        self.tau_s = float(tau_s)
        self._value = clamp(float(throttle_pct), 0.0, 100.0)

    @property
    def throttle_pct(self) -> float:
        return self._value

    def step(self, target_pct: float, dt: float) -> float:
        """Advance ``dt`` towards ``target_pct`` (clamped to 0-100 %); return the effective %."""
        if not math.isfinite(target_pct):
            raise ValueError(f"throttle target must be finite, got {target_pct!r}")
        if not dt >= 0.0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        target = clamp(target_pct, 0.0, 100.0)
        if self.tau_s == 0.0:
            self._value = target
        else:
            self._value += (1.0 - math.exp(-dt / self.tau_s)) * (target - self._value)
        return self._value
