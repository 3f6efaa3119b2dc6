"""The INS trust decision: hysteresis on evidence, and the speed the boat can have reached.

Two pure pieces the navigator steps once per control tick:

- ``TrustLatch``: distrust at once on any reason, trust again only after the INS has been
  *consistent* (no reason, and its innovation below the lower threshold EST_INNOV_OK, not merely
  below EST_INNOV_MAX) for EST_RECOVER_S. A relapse soon after a return means the event was not
  over: each one doubles the time asked for, so an INS that flickers around a threshold causes
  one switch to the fallback, not one per flicker.
- ``SpeedBound``: the fastest the model can have made the boat go under the commanded throttle
  history (surge equation with the thrust scaled up and the drag down by EST_BOUND_K), plus
  EST_BOUND_MRG for current, wind and surfing. The INS kept solution mode 4 through a real GNSS
  outage while its velocity ran away to 22 m/s: speed beyond this bound is evidence against the
  INS, and no source may publish more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marv_autopilot.core.estimation.ins_sample import InsSample
from marv_autopilot.core.model import VesselModel

RELAPSE_S = 60.0
"""A distrust this soon after the INS was trusted again belongs to the same event (doubles the
time asked for next); a longer clean stretch forgets the event."""
RELAPSE_MAX = 8.0
"""The time asked for grows to at most this many EST_RECOVER_S."""
BOUND_STEP_S = 0.1
"""The bound's surge equation is integrated in Euler steps of at most this (it is stiff only near
15 m/s, where the drag's slope is ~1000 N per m/s against ~500 kg)."""


@dataclass
class TrustLatch:
    """Whether the INS is trusted: ``step(t, reason, consistent)`` once per tick."""

    trusted: bool = False
    _good_since: float | None = None
    _trusted_at: float = -math.inf   # when the INS was last trusted again
    _factor: float = 1.0             # the time asked for, in EST_RECOVER_S

    def step(self, t: float, reason: str, consistent: bool, recover_s: float, first: bool = False) -> bool:
        """The decision after this tick; True once when the INS became trusted (``first``: no
        source yet, so no wait)."""
        if reason:
            self._good_since = None
            if self.trusted:
                self.trusted = False
                relapse = t - self._trusted_at < RELAPSE_S
                self._factor = min(RELAPSE_MAX, 2.0 * self._factor) if relapse else 1.0
            return False
        if self.trusted:
            return False
        if not consistent:            # inside the hysteresis band: neither failing nor evidence
            self._good_since = None
            return False
        if self._good_since is None:
            self._good_since = t
        if first or t - self._good_since >= self._factor * recover_s:
            self.trusted = True
            self._trusted_at = -math.inf if first else t   # the first trust is no return from an event
            return True
        return False

    @property
    def wait_s_factor(self) -> float:
        """How many EST_RECOVER_S the next return asks for (1 outside an event)."""
        return self._factor


class SpeedBound:
    """The surge speed (m/s) the boat can have reached, from the commanded throttle history."""

    def __init__(self, model: VesselModel) -> None:
        self.model = model
        self._m_u = model.m_u         # the model is frozen: its surge mass, summed once
        self.u: float | None = None   # None until anchored to a first trusted speed
        self._t: float | None = None

    def anchor(self, t: float, speed: float) -> None:
        """Start from a speed known to be real (a trusted INS speed), if not running already."""
        if self.u is None:
            self.u = max(0.0, speed)
            self._t = t

    def forget(self) -> None:
        """The throttle history is unknown (the operator's lever drives): no bound until anchored."""
        self.u = None

    def step(self, t: float, throttle_pct: float, reversing: bool, k: float) -> None:
        """Carry the bound to ``t`` under the throttle commanded since the last call."""
        if self.u is None or t <= self._t:
            return
        m = self.model
        throttle = 0.0 if reversing else throttle_pct   # the bucket only brakes; the jet idles at most
        dt, u = t - self._t, self.u
        while dt > 1e-9:
            h = min(dt, BOUND_STEP_S)
            u = max(0.0, u + (k * m.thrust(throttle, u) - m.surge_drag(u) / k) / self._m_u * h)
            dt -= h
        self.u, self._t = u, t

    def limit(self, margin: float) -> float:
        """The highest plausible speed over ground (inf before the bound is anchored)."""
        return math.inf if self.u is None else self.u + margin


@dataclass
class InnovationLowPass:
    """Low-pass of the normalised INS innovation: noise averages out, a wild sample trips it."""

    value: float = 0.0
    _t: float | None = None

    def add(self, t: float, d: float, wild: float, tc: float) -> None:
        """Take the innovation ``d`` seen at ``t``; one of ``wild`` or more is acted on at once."""
        d = min(d, wild) if math.isfinite(d) else wild
        if self._t is None or d >= wild:
            self.value = max(d, self.value)
        else:
            self.value += min(1.0, (t - self._t) / tc) * (d - self.value)
        self._t = t

    def trip(self, t: float, wild: float) -> None:
        """A sample far outside the fallback's covariance (the screen's verdict)."""
        self.value = wild
        self._t = t

    def reset(self) -> None:
        self.value = 0.0


def distance_to_fix(ins: InsSample, lag: float, fix: tuple[float, float, float], antenna: tuple[float, float],
                    ins_sigma: float) -> float:
    """Normalised distance (per degree of freedom, as the EKF's) of the INS, carried ``lag`` s on
    and to the ``antenna``, from a raw GNSS ``fix`` (north, east, 1-sigma) of that antenna: the
    INS against the GNSS directly, with no model in between."""
    n, e, sigma = fix
    c, s = math.cos(ins.psi), math.sin(ins.psi)
    gx, gy = antenna
    dn = ins.north + c * gx - s * gy + ins.vel_n * lag - n
    de = ins.east + s * gx + c * gy + ins.vel_e * lag - e
    return math.hypot(dn, de) / math.sqrt(2.0 * (sigma**2 + ins_sigma**2))


def velocity_gap(ins: InsSample, psi: float, u: float, v: float) -> float:
    """|INS velocity - the fallback's (psi, u, v)| over ground (m/s)."""
    c, s = math.cos(psi), math.sin(psi)
    return math.hypot(ins.vel_n - (c * u - s * v), ins.vel_e - (s * u + c * v))
