"""SMART_RTL: home the way the boat came (the vehicle's breadcrumbs), then keep station there.

In an archipelago the straight line home may cross an island; the path sailed did not. The
route is taken when the mode starts: the crumbs newest first, each a leg at the RTL speed with
the next for turn anticipation. At home it loiters within LOIT_RADIUS as RTL does.
"""

from __future__ import annotations

from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.mission.sequencer import rtl_speed
from marv_autopilot.core.modes.base import Demand, Mode, ModeHost, ModeNumber, Steer
from marv_autopilot.core.modes.station import StationKeeper


class SmartRtl(Mode):
    number = ModeNumber.SMART_RTL
    requires_position = True
    allows_arming = False

    def __init__(self) -> None:
        self.route: list[Point] = []
        self.index = 0
        self._start: Point | None = None
        self.station = StationKeeper()

    @property
    def arrived(self) -> bool:
        return self.index >= len(self.route)

    @property
    def home(self) -> Point | None:
        return self.route[-1] if self.route else None

    def enter(self, v: ModeHost, t: float) -> str | None:
        route = v.breadcrumbs.route(v.position)
        if not route:
            return "no path recorded (SRTL_POINTS 0, or the path outgrew it)"
        self.route, self.index, self._start = route, 0, v.position
        self.station.reset()
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        p = v.params
        while not self.arrived:
            end = self.route[self.index]
            following = self.route[self.index + 1] if self.index + 1 < len(self.route) else None
            leg = Leg(self._start or v.position, end, rtl_speed(p), p["WP_RADIUS"], following)
            out = v.guidance.update(t, v.position, v.nav.psi, leg)
            if not (out.finished or out.reached):
                return Steer(out.speed_ref, out.heading_ref, out)
            self._start, self.index = end, self.index + 1
            if self.arrived:
                v.report_reached_target()
        assert self.home is not None
        return self.station.update(v, t, self.home, p["LOIT_RADIUS"])
