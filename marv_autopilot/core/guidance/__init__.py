"""Guidance laws (thesis pure pursuit, LOS, integral LOS), chosen live by MARV_GUIDANCE."""

from __future__ import annotations

import math

from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.guidance.base import Adaptation, GuidanceOutput, Leg, Point
from marv_autopilot.core.guidance.los import LosGuidance
from marv_autopilot.core.guidance.thesis import ThesisGuidance
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import NavState

THESIS, LOS, ILOS = 0, 1, 2
CRAB_TAU = 3.0                  # s, low-pass of the measured crab angle (waves swing it)
CRAB_MAX = math.radians(30.0)   # beyond this the estimate is not a crab angle
CRAB_MIN_SOG = 1.0              # m/s, below this course over ground means nothing
CRAB_MAX_R = 0.05               # rad/s, only straight running shows the crab (turns add sideslip)
NAMES = {THESIS: "thesis", LOS: "LOS", ILOS: "ILOS"}
# what a step reads: the law, its adaptation, lookahead and gains, and the heading prefilter's lag
SETTINGS_PARAMS = ("MARV_GUIDANCE", "MARV_U_MIN", "MARV_DELTA_T", "MARV_U_RATE", "MARV_V_DIFF", "MARV_U_HAIRPIN",
                   "MARV_LOS_LA", "MARV_ILOS_KI", "MARV_TURN_RATE", "MARV_H_REF_Z", "MARV_H_REF_W")


class Guidance:
    """Runs the law MARV_GUIDANCE names at each call, so a PARAM_SET switches it mid-mission."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self.laws = {THESIS: ThesisGuidance(), LOS: LosGuidance(integral=False), ILOS: LosGuidance(integral=True)}
        self.active = params.get_int("MARV_GUIDANCE")
        self.crab = 0.0
        self._crab_t: float | None = None
        self._p = params.view(SETTINGS_PARAMS)
        self._settings: tuple[int, tuple] | None = None   # (view version, what _read_settings gave)
        self.target: Point | None = None   # the last leg's end: NAV_CONTROLLER_OUTPUT measures to it live

    def _read_settings(self) -> tuple:
        """(law, adaptation, lookahead, ILOS gain, turn rate rad/s, heading lag), worked out again
        after a change of one of SETTINGS_PARAMS (a PARAM_SET), not at each of the 50 steps a second."""
        cached = self._settings
        if cached is not None and cached[0] == self._p.version:
            return cached[1]
        p = self.params
        settings = (p.get_int("MARV_GUIDANCE"), self.adaptation(), p["MARV_LOS_LA"], p["MARV_ILOS_KI"],
                    math.radians(p["MARV_TURN_RATE"]), self.heading_lag())
        self._settings = (self._p.version, settings)
        return settings

    def observe(self, nav: NavState) -> None:
        """Track the crab angle (course over ground minus heading) that current and wind cause."""
        dt = 0.0 if self._crab_t is None else clamp(nav.t - self._crab_t, 0.0, 1.0)
        self._crab_t = nav.t
        if nav.sog < CRAB_MIN_SOG or abs(nav.r) > CRAB_MAX_R or \
                not all(map(math.isfinite, (nav.vel_n, nav.vel_e, nav.psi, nav.r))):
            return
        beta = wrap_pi(math.atan2(nav.vel_e, nav.vel_n) - nav.psi)
        self.crab += dt / (CRAB_TAU + dt) * (beta - self.crab)
        self.crab = clamp(self.crab, -CRAB_MAX, CRAB_MAX)

    def adaptation(self) -> Adaptation:
        p = self.params
        return Adaptation(u_min=p["MARV_U_MIN"], delta_t=p["MARV_DELTA_T"], s_r=p["MARV_U_RATE"],
                          v_diff=math.radians(p["MARV_V_DIFF"]), u_hairpin=p["MARV_U_HAIRPIN"])

    def reset(self) -> None:
        for law in self.laws.values():
            law.reset()

    def update(self, t: float, p: Point, psi: float, leg: Leg) -> GuidanceOutput:
        kind, a, lookahead, ki, turn_rate, lag = self._read_settings()
        self.target = leg.end
        if kind != self.active:
            self.laws[kind].reset()
            self.active = kind
        if kind == THESIS:
            return self.laws[THESIS].update(t, p, psi, leg, a)
        return self.laws[kind].update(t, p, psi, leg, a, lookahead, ki, turn_rate, lag, self.crab)

    def heading_lag(self) -> float:
        """Mean delay of the heading reference prefilter, 2 zeta / omega (s)."""
        return 2.0 * self.params["MARV_H_REF_Z"] / self.params["MARV_H_REF_W"]


__all__ = ["Adaptation", "Guidance", "GuidanceOutput", "Leg", "LosGuidance", "NAMES", "ThesisGuidance",
           "THESIS", "LOS", "ILOS"]
