"""The one clock that drives the autopilot and the simulator.

Real time and lockstep differ only in how the clock advances: ``RealTimeClock`` follows the
wall clock scaled by a speed-up factor and sleeps until the next tick; ``LockstepClock``
advances by exactly one tick per call and never sleeps. Core logic only ever sees ``now()``.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Simulated (or boat) time in seconds since start."""

    def wait_until(self, t: float) -> None:
        """Block (real time) or jump (lockstep) until ``now() >= t``."""


class LockstepClock:
    """Advances only when told to: as fast as the work allows, fully deterministic."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = start

    def now(self) -> float:
        return self._t

    def wait_until(self, t: float) -> None:
        if t > self._t:
            self._t = t


class RealTimeClock:
    """Follows the wall clock, optionally faster (``speedup`` > 1) or slower."""

    def __init__(self, speedup: float = 1.0, start: float = 0.0,
                 monotonic=time.monotonic, sleep=time.sleep) -> None:
        if speedup <= 0:
            raise ValueError("speedup must be > 0 for a real-time clock; use LockstepClock for 0")
        self.speedup = speedup
        self._start = start
        self._monotonic = monotonic
        self._sleep = sleep
        self._wall0 = monotonic()

    def now(self) -> float:
        return self._start + (self._monotonic() - self._wall0) * self.speedup

    def wait_until(self, t: float) -> None:
        while True:
            remaining = (t - self.now()) / self.speedup
            if remaining <= 0:
                return
            self._sleep(min(remaining, 0.05))


def make_clock(speedup: float) -> Clock:
    """``--speedup 0`` means lockstep as fast as possible; anything else is scaled real time."""
    return LockstepClock() if speedup == 0 else RealTimeClock(speedup)
