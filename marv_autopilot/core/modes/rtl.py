"""RTL: to home or the nearest rally point, then the mission-done behaviour (MIS_DONE_BEHAVE)."""

from __future__ import annotations

from marv_autopilot.core.geo import distance
from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.mission.sequencer import rtl_speed
from marv_autopilot.core.modes.base import IDLE, Demand, Mode, ModeHost, ModeNumber, Steer



class Rtl(Mode):
    number = ModeNumber.RTL
    requires_position = True
    allows_arming = False

    def __init__(self) -> None:
        self.target: Point | None = None
        self._start: Point | None = None

    def enter(self, v: ModeHost, t: float) -> str | None:
        candidates = v.rally_points() + ([v.home_point] if v.home_point is not None else [])
        if not candidates:
            return "no home position"
        pos = v.position
        self.target = min(candidates, key=lambda p: distance(pos, p))
        self._start = pos
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        assert self.target is not None
        leg = Leg(self._start or v.position, self.target, rtl_speed(v.params), v.params["WP_RADIUS"])
        out = v.guidance.update(t, v.position, v.nav.psi, leg)
        if out.finished:
            v.mission_done_behaviour(t, self.target, "RTL: arrived")
            return IDLE
        return Steer(out.speed_ref, out.heading_ref, out)
