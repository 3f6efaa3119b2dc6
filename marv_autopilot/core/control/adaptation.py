"""Online adaptation of the model's jet thrust: which thrust scale control should use now.

The fallback EKF learns s_t (thrust = (1 + s_t) x the model's) all the time; the thrust changes
from day to day (the day fits differ by up to 40 % in k_ft) and the surge LQR and feed-forward
are only as good as the thrust they assume. The estimate is used only while it means something:
not while the EKF runs without GNSS (nothing corrects it), with the bucket down (the model's
bucket is its least known part, and the EKF lets u walk five times faster then), in the planing
hump (where the model's own drag changes steeply, so a drag error reads as thrust), while turning
(turn drag and banking are not thrust), or while its variance is large. Frozen, the scale in use
stays what it was; after a freeze, SETTLE_S of clean running before it is used again. The scale
in use moves only when the estimate is MARV_ADAPT_STEP away from it, so the LQR is re-synthesised
now and then, not every tick, and it is always inside MARV_ADAPT_MIN..MAX.

Pure and clock-driven: ``update`` takes the time and the evidence, and returns the scale to use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from marv_autopilot.core.limits import clamp
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore

ADAPT_PARAMS = frozenset({"MARV_ADAPT", "MARV_ADAPT_MIN", "MARV_ADAPT_MAX", "MARV_ADAPT_STEP",
                          "MARV_ADAPT_SIG", "MARV_ADAPT_RATE"})
SETTLE_S = 3.0   # s of running free of every freeze before the estimate is acted on again

# Why the scale is frozen: bits of ``Adaptation.frozen`` (the signal log's ``adapt_frozen``)
DISABLED = 1     # MARV_ADAPT = 0: the model's thrust as declared
INS = 2          # INS degraded: the EKF runs without GNSS (or the INS is not the source)
REVERSE = 4      # the bucket is down
HUMP = 8         # the speed is in the model's planing hump
VARIANCE = 16    # the estimate's 1-sigma is over MARV_ADAPT_SIG
TURN = 32        # |r| over MARV_ADAPT_RATE
SETTLING = 64    # a freeze ended less than SETTLE_S ago
REASONS = {DISABLED: "disabled", INS: "INS degraded", REVERSE: "reversing", HUMP: "planing hump",
           VARIANCE: "variance", TURN: "turning", SETTLING: "settling"}


@dataclass(frozen=True, slots=True)
class ThrustEvidence:
    """What the adaptation judges by, one control tick's worth."""

    estimate: float        # the EKF's thrust scale (thrust = estimate x model)
    variance: float        # its variance
    gnss_aided: bool       # the EKF has taken a GNSS (or INS) fix lately and the INS is the source
    reversing: bool        # the bucket is down (the reverse lever pulled)
    u: float               # m/s, surge speed
    r: float               # rad/s, yaw rate


def hump_band(model: VesselModel) -> tuple[float, float] | None:
    """(low, high) m/s of the model's planing hump, u_hump -+ w_hump; None for a model without one
    (the thesis's cubic): there the model's drag is no less reliable at one speed than another."""
    if model.x_hump <= 0.0:
        return None
    return model.u_hump - model.w_hump, model.u_hump + model.w_hump


class Adaptation:
    """The thrust scale control uses: ``update`` once per control tick."""

    def __init__(self, params: ParamStore, model: VesselModel) -> None:
        self._p = params.view(ADAPT_PARAMS)
        self.hump = hump_band(model)
        self.scale = 1.0                 # in use
        self.frozen = DISABLED           # REASONS bits of the last update; 0 while adapting
        self._clean_since: float | None = None

    def freeze_reasons(self, evidence: ThrustEvidence) -> int:
        """The REASONS bits that hold the scale where it is (DISABLED and SETTLING aside)."""
        p, e = self._p, evidence
        bits = 0
        if not e.gnss_aided:
            bits |= INS
        if e.reversing:
            bits |= REVERSE
        if self.hump is not None and self.hump[0] <= abs(e.u) <= self.hump[1]:
            bits |= HUMP
        if not (math.isfinite(e.estimate) and e.variance <= p["MARV_ADAPT_SIG"] ** 2):
            bits |= VARIANCE
        if abs(e.r) > math.radians(p["MARV_ADAPT_RATE"]):
            bits |= TURN
        return bits

    def update(self, t: float, evidence: Callable[[], ThrustEvidence]) -> float:
        """The scale to use from now on (x the model's jet thrust); ``evidence`` is asked for only
        while MARV_ADAPT is on (off, the EKF's numbers would be gathered every tick for nothing)."""
        p = self._p
        if not p.get_int("MARV_ADAPT"):
            self.scale, self.frozen, self._clean_since = 1.0, DISABLED, None
            return self.scale
        evidence = evidence()
        bits = self.freeze_reasons(evidence)
        if bits:
            self._clean_since = None
        elif self._clean_since is None:
            self._clean_since = t
        if not bits and t - self._clean_since < SETTLE_S:
            bits = SETTLING
        self.frozen = bits
        if not bits:
            target = clamp(evidence.estimate, p["MARV_ADAPT_MIN"], p["MARV_ADAPT_MAX"])
            if abs(target - self.scale) >= p["MARV_ADAPT_STEP"]:
                self.scale = target
        # a bound changed by PARAM_SET applies to the scale in use at once
        self.scale = clamp(self.scale, p["MARV_ADAPT_MIN"], p["MARV_ADAPT_MAX"])
        return self.scale
