"""Reference shaping and measurement filters, discretised exactly at the loop period.

The thesis prints the prefilter as w^2/(s^2 + zeta w s + w^2); the boat's FIR shapers (their
impulse-response centroids, 0.44 s at 3.6 rad/s and 1.3 s at 3 rad/s) are the standard
w^2/(s^2 + 2 zeta w s + w^2), which is what is used here.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from marv_autopilot.core.limits import clamp


class RateLimiter:
    """Limits how fast a signal may move (units per second)."""

    def __init__(self, rate: float, value: float = 0.0) -> None:
        self.rate = rate
        self.value = value

    def reset(self, value: float) -> None:
        self.value = value

    def update(self, target: float, dt: float) -> float:
        step = self.rate * dt
        self.value += clamp(target - self.value, -step, step)
        return self.value


class SecondOrderPrefilter:
    """Rate limit then w^2/(s^2 + 2 zeta w s + w^2); gives the shaped value and its rate."""

    def __init__(self, omega: float, zeta: float, rate_limit: float, dt: float, value: float = 0.0) -> None:
        self.dt = dt
        self.limiter = RateLimiter(rate_limit, value)
        A = np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]])
        B = np.array([[0.0], [omega**2]])
        M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * dt)
        # the discrete system as plain floats: numpy's per-call overhead on a 2-vector would be
        # most of the control loop's cost at 50 Hz
        (self._a00, self._a01, self._b0), (self._a10, self._a11, self._b1) = M[:2].tolist()
        self.value, self.rate = float(value), 0.0

    def reset(self, value: float, rate: float = 0.0) -> None:
        self.limiter.reset(value)
        self.value, self.rate = float(value), float(rate)

    def update(self, target: float) -> float:
        limited = self.limiter.update(target, self.dt)
        x0, x1 = self.value, self.rate
        self.value = self._a00 * x0 + self._a01 * x1 + self._b0 * limited
        self.rate = self._a10 * x0 + self._a11 * x1 + self._b1 * limited
        return self.value


class LowPass:
    """First-order low-pass w/(s + w), exact at the sample period."""

    def __init__(self, omega: float, dt: float, value: float = 0.0) -> None:
        self.alpha = 1.0 - math.exp(-omega * dt)
        self.value = value

    def reset(self, value: float) -> None:
        self.value = value

    def update(self, x: float) -> float:
        self.value += self.alpha * (x - self.value)
        return self.value
