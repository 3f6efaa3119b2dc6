"""GUIDED: go to the commanded point (DO_REPOSITION, go-to), then loiter there."""

from __future__ import annotations

from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.modes.base import Demand, LoiterBehaviour, Mode, ModeHost, ModeNumber, Steer



class Guided(Mode):
    number = ModeNumber.GUIDED
    requires_position = True

    def __init__(self) -> None:
        self.target: Point | None = None
        self.speed: float | None = None
        self._start: Point | None = None
        self.arrived = False
        self.behaviour = LoiterBehaviour()

    def set_target(self, v: ModeHost, target: Point, speed: float | None) -> None:
        self.target, self.speed, self._start, self.arrived = target, speed, v.position, False
        self.behaviour.reset()

    def enter(self, v: ModeHost, t: float) -> str | None:
        if self.target is None or not v.guided_target_fresh:
            self.set_target(v, v.position, self.speed)
            self.arrived = True
        v.guided_target_fresh = False
        return None

    def exit(self, v: ModeHost, t: float) -> None:
        self.target = None

    def update(self, v: ModeHost, t: float) -> Demand:
        assert self.target is not None
        speed = self.speed if self.speed else v.params["CRUISE_SPEED"]
        if not self.arrived:
            leg = Leg(self._start or v.position, self.target, speed, v.params["WP_RADIUS"])
            out = v.guidance.update(t, v.position, v.nav.psi, leg)
            if not out.finished:
                return Steer(out.speed_ref, out.heading_ref, out)
            self.arrived = True
            v.report_reached_target()
        return self.behaviour.update(v, t, self.target, v.params["LOIT_RADIUS"], v.params["LOIT_SPEED"])
