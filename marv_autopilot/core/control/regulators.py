"""The surge and heading regulators: LQR state feedback with back-calculation anti-windup.

Both follow thesis figures 4.1/4.2: a shaped reference, an error integral integrated by
forward Euler with the back-calculation term K_aw (u_raw - u_applied) of the previous step,
and a gain row from ``synthesis``. Gains may change at run time (re-synthesis, scheduling);
``set_gains`` then re-solves the integrator so that the output does not jump (bumpless).
The applied command comes back through ``applied`` because saturation lives in ``limits``.
"""

from __future__ import annotations

import math
from typing import Callable

from marv_autopilot.core.control.filters import LowPass, SecondOrderPrefilter
from marv_autopilot.core.geo import wrap_pi


class SurgeRegulator:
    """Surge speed u (m/s) -> throttle (%): throttle = K_i int(e) + K_p e + ff(r_u), e = r_u - u.

    ``feedforward`` (None: none) is the throttle that holds the shaped reference r_u: with it the
    integrator only makes up what the model gets wrong, instead of carrying the whole throttle
    through every change of speed.
    """

    def __init__(self, gains: tuple[float, float], k_aw: float, dt: float,
                 omega: float, zeta: float, rate: float,
                 feedforward: Callable[[float], float] | None = None) -> None:
        self.k_i, self.k_p = gains
        self.k_aw = k_aw
        self.dt = dt
        self.prefilter = SecondOrderPrefilter(omega, zeta, rate, dt)
        self.feedforward = feedforward
        self.ff = 0.0        # the feed-forward term of the last step
        self.integral = 0.0
        self.error = 0.0
        self.raw = 0.0
        self.excess = 0.0  # raw - applied of the previous step

    def reset(self, u: float, throttle: float = 0.0) -> None:
        """Engage from the measured speed with the integral carrying ``throttle`` (bumpless)."""
        self.prefilter.reset(u)
        self.error = 0.0
        self.ff = self._ff(u)
        self.integral = (throttle - self.ff) / self.k_i if self.k_i else 0.0
        self.raw = throttle
        self.excess = 0.0

    def set_gains(self, gains: tuple[float, float]) -> None:
        k_i, k_p = gains
        if k_i:
            self.integral = (self.raw - k_p * self.error - self.ff) / k_i
        self.k_i, self.k_p = k_i, k_p

    def _ff(self, ref: float) -> float:
        return self.feedforward(ref) if self.feedforward is not None else 0.0

    def take_over(self, old: "SurgeRegulator") -> None:
        """Continue from ``old`` (new gains, filters or feed-forward after a PARAM_SET or a new
        thrust scale): its shaped reference and state carried across, the integrator re-solved so
        that these gains and this feed-forward give its output."""
        self.prefilter.reset(old.prefilter.value, old.prefilter.rate)
        self.prefilter.limiter.reset(old.prefilter.limiter.value)
        self.error, self.raw, self.excess, self.integral = old.error, old.raw, old.excess, old.integral
        self.ff = self._ff(old.prefilter.value)
        self.set_gains((self.k_i, self.k_p))

    @property
    def reference(self) -> float:
        return self.prefilter.value

    def update(self, speed_ref: float, u: float) -> float:
        ref = self.prefilter.update(speed_ref)
        self.integral += self.dt * (self.error + self.k_aw * self.excess)
        self.error = ref - u
        self.ff = self._ff(ref)
        self.raw = self.k_i * self.integral + self.k_p * self.error + self.ff
        return self.raw

    def applied(self, throttle: float) -> None:
        self.excess = self.raw - throttle


class HeadingRegulator:
    """Heading psi (rad) -> steering (deg, + port): delta = K_i int(e) + K_psi e - K_r (r_f - r_ff).

    The reference is unwrapped before shaping and the error wrapped, so a turn through south
    goes the short way. ``rate_feedforward`` damps the yaw rate relative to the shaped
    reference's rate instead of to zero (False reproduces the boat's structure).
    """

    def __init__(self, gains: tuple[float, float, float], k_aw: float, dt: float, omega: float,
                 zeta: float, rate_rad_s: float, yaw_lpf: float, rate_feedforward: bool = True) -> None:
        self.k_i, self.k_psi, self.k_r = gains
        self.k_aw = k_aw
        self.dt = dt
        self.prefilter = SecondOrderPrefilter(omega, zeta, rate_rad_s, dt)
        self.yaw_filter = LowPass(yaw_lpf, dt)
        self.rate_feedforward = rate_feedforward
        self.integral = 0.0
        self.error = 0.0
        self.rate_term = 0.0
        self.raw = 0.0       # rad
        self.excess = 0.0    # rad

    def reset(self, psi: float, r: float, steering_deg: float = 0.0) -> None:
        self.prefilter.reset(psi)
        self.yaw_filter.reset(r)
        self.error = 0.0
        self.rate_term = r
        self.raw = math.radians(steering_deg)
        self.integral = (self.raw + self.k_r * r) / self.k_i if self.k_i else 0.0
        self.excess = 0.0

    def set_gains(self, gains: tuple[float, float, float]) -> None:
        k_i, k_psi, k_r = gains
        if k_i:
            self.integral = (self.raw - k_psi * self.error + k_r * self.rate_term) / k_i
        self.k_i, self.k_psi, self.k_r = k_i, k_psi, k_r

    def take_over(self, old: "HeadingRegulator") -> None:
        """Continue from ``old``: its shaped reference, yaw-rate filter and state carried across,
        the integrator re-solved so that these gains give its output (bumpless)."""
        self.prefilter.reset(old.prefilter.value, old.prefilter.rate)
        self.prefilter.limiter.reset(old.prefilter.limiter.value)
        self.yaw_filter.reset(old.yaw_filter.value)
        self.error, self.rate_term, self.raw, self.excess = old.error, old.rate_term, old.raw, old.excess
        self.set_gains((self.k_i, self.k_psi, self.k_r))

    @property
    def reference(self) -> float:
        return wrap_pi(self.prefilter.value)

    def update(self, heading_ref: float, psi: float, r: float) -> float:
        """Steering in degrees (+ port), before limits."""
        last = self.prefilter.limiter.value
        target = last + wrap_pi(heading_ref - last)  # unwrap next to the limiter's state
        ref = self.prefilter.update(target)
        r_f = self.yaw_filter.update(r)
        self.integral += self.dt * (self.error + self.k_aw * self.excess)
        self.error = wrap_pi(ref - psi)
        self.rate_term = r_f - (self.prefilter.rate if self.rate_feedforward else 0.0)
        self.raw = self.k_i * self.integral + self.k_psi * self.error - self.k_r * self.rate_term
        return math.degrees(self.raw)

    def applied(self, steering_deg: float) -> None:
        self.excess = self.raw - math.radians(steering_deg)
