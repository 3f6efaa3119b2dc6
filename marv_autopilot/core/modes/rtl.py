"""RTL: to home or the nearest rally point, then keep station there, as ArduPilot boats do.

The mode stays RTL on arrival ("Reached destination") and loiters at the point within
LOIT_RADIUS (``modes.station``): a boat that holds there drifts off with the current.
"""

from __future__ import annotations

from marv_autopilot.core.geo import distance
from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.mission.sequencer import rtl_speed
from marv_autopilot.core.modes.base import Demand, Mode, ModeHost, ModeNumber, Steer
from marv_autopilot.core.modes.station import StationKeeper


class Rtl(Mode):
    number = ModeNumber.RTL
    requires_position = True
    allows_arming = False

    def __init__(self) -> None:
        self.target: Point | None = None
        self._start: Point | None = None
        self.arrived = False
        self.station = StationKeeper()

    def enter(self, v: ModeHost, t: float) -> str | None:
        home = v.plan.home_point
        candidates = v.plan.rally_points() + ([home] if home is not None else [])
        if not candidates:
            return "no home position"
        pos = v.position
        self.target = min(candidates, key=lambda p: distance(pos, p))
        self._start, self.arrived = pos, False
        self.station.reset()
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        assert self.target is not None
        if not self.arrived:
            leg = Leg(self._start or v.position, self.target, rtl_speed(v.params), v.params["WP_RADIUS"])
            out = v.guidance.update(t, v.position, v.nav.psi, leg)
            if not out.finished:
                return Steer(out.speed_ref, out.heading_ref, out)
            self.arrived = True
            v.report_reached_target()
        return self.station.update(v, t, self.target, v.params["LOIT_RADIUS"])
