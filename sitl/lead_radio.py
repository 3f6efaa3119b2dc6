"""The lead's GNSS base-station unit and its telemetry radio, as the follower hears them.

The unit (thesis §2.8: dual-antenna RTK GNSS, position and heading) gives a fix ``rate_hz``
times a second with white position noise of ``noise_m`` (standard deviation per axis; heading,
velocity and yaw rate as the dual antenna and the fix's Doppler give them, untouched). Every
packet the radio carries arrives ``latency_s`` later or, with probability ``loss``, never. One
seeded generator draws noise and losses in the order packets are sent, so a lockstep run with a
seed hears the same reports every time. Pure: the caller passes the time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sitl.lead import LeadState

LEAD_SEED_STREAM = 0x1EAD   # keeps the radio's draws apart from the follower's own disturbances


@dataclass(frozen=True)
class RadioSettings:
    """What ``--lead-rate``, ``--lead-latency``, ``--lead-loss`` and ``--lead-noise`` set."""

    rate_hz: float = 5.0
    latency_s: float = 0.2
    loss: float = 0.0
    noise_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 50.0):
            raise ValueError(f"lead report rate {self.rate_hz!r} Hz: must be in (0, 50]")
        if not (math.isfinite(self.latency_s) and 0.0 <= self.latency_s <= 10.0):
            raise ValueError(f"lead latency {self.latency_s!r} s: must be in [0, 10]")
        if not (math.isfinite(self.loss) and 0.0 <= self.loss < 1.0):
            raise ValueError(f"lead loss {self.loss!r}: must be a fraction in [0, 1)")
        if not (math.isfinite(self.noise_m) and 0.0 <= self.noise_m <= 100.0):
            raise ValueError(f"lead position noise {self.noise_m!r} m: must be in [0, 100]")


class LeadRadio:
    """Fixes when due, noisy; packets delayed and lost; ``receive`` gives what has arrived by ``t``."""

    def __init__(self, settings: RadioSettings, seed: int = 0) -> None:
        self.settings = settings
        self._rng = np.random.default_rng([int(seed), LEAD_SEED_STREAM])
        self._next_fix = 0.0
        self._fixes = 0
        self._air: deque[tuple[float, Any]] = deque()   # (arrival time, packet), in sending order
        self.sent = self.lost = 0

    def fix_due(self, t: float) -> bool:
        """Whether the unit has a new fix at ``t`` (every 1 / rate_hz, counted, not summed)."""
        if t + 1e-9 < self._next_fix:
            return False
        self._fixes += 1
        self._next_fix = self._fixes / self.settings.rate_hz
        return True

    def fix(self, state: LeadState) -> LeadState:
        """The unit's fix of the true ``state``: its position with the GNSS noise."""
        sigma = self.settings.noise_m
        if sigma <= 0.0:
            return state
        dn, de = self._rng.normal(0.0, sigma, 2)
        return replace(state, north=state.north + float(dn), east=state.east + float(de))

    def send(self, t: float, packet: Any) -> None:
        """Put one packet on the air at ``t``: it arrives ``latency_s`` later, or is lost."""
        self.sent += 1
        if self.settings.loss > 0.0 and self._rng.random() < self.settings.loss:
            self.lost += 1
            return
        self._air.append((t + self.settings.latency_s, packet))

    def receive(self, t: float) -> list[Any]:
        """The packets that have arrived by ``t``, in order (one latency for all: no overtaking)."""
        out = []
        while self._air and self._air[0][0] <= t + 1e-9:
            out.append(self._air.popleft()[1])
        return out
