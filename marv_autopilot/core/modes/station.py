"""Station keeping as ArduPilot boats loiter: drift inside the circle, motor back when pushed out.

A jet ski cannot hover: with the throttle at idle it has no steerage, so it holds a point by
drifting and returning. Inside LOIT_RADIUS of the point it drifts (zero throttle, steering
centred). Pushed beyond LOIT_RADIUS it sails back bow first (the bow then faces the current
and wind that pushed it out), at LOIT_SPEED_GAIN per metre beyond a third of the radius, at
least ``STEERAGE`` and at most LOIT_SPEED, until it is within a third of the radius again.
A boat still running when it should drift (arriving from RTL, overshooting the point) lowers
the reverse bucket to stop, unless LOIT_TYPE is 1 or MARV_REV_MAX is 0.
"""

from __future__ import annotations

import enum

from marv_autopilot.core.geo import distance
from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.modes.base import IDLE, Brake, Demand, ModeHost, Steer


class Phase(enum.Enum):
    DRIFT = "drift"
    RETURN = "return"
    BRAKE = "brake"


class StationKeeper:
    """One loiter: ``update`` once per tick with the point and radius; ``reset`` for a new point."""

    INNER = 1.0 / 3.0     # the return ends within this share of the radius
    STEERAGE = 1.0        # m/s: slower than this the jet barely steers
    BRAKE_ABOVE = 1.5     # m/s over ground: faster than a current or the wind drifts the boat
    BRAKE_UNTIL = 0.5     # m/s: the bucket goes up again below this

    def __init__(self) -> None:
        self.phase = Phase.DRIFT
        self._start: Point | None = None

    def reset(self) -> None:
        self.phase, self._start = Phase.DRIFT, None

    def update(self, v: ModeHost, t: float, center: Point, radius: float) -> Demand:
        p = v.params
        pos, u = v.position, v.nav.u
        v.guidance.target = center   # what NAV_CONTROLLER_OUTPUT measures to, drifting or not
        d = distance(pos, center)
        inner = max(radius * self.INNER, 0.5)
        if self.phase != Phase.RETURN and d > radius:
            self.phase, self._start = Phase.RETURN, pos
        if self.phase == Phase.RETURN:
            out = v.guidance.update(t, pos, v.nav.psi, Leg(self._start or pos, center, p["LOIT_SPEED"], inner))
            if not out.finished and d > inner:
                law = min(max(p["LOIT_SPEED_GAIN"] * (d - inner), self.STEERAGE), p["LOIT_SPEED"])
                return Steer(min(out.speed_ref, law), out.heading_ref, out)
            self.phase = Phase.DRIFT
        may_brake = p.get_int("LOIT_TYPE") == 0 and p["MARV_REV_MAX"] > 0.0
        if self.phase == Phase.DRIFT and u > self.BRAKE_ABOVE and may_brake:
            self.phase = Phase.BRAKE
        if self.phase == Phase.BRAKE:
            if u > self.BRAKE_UNTIL and may_brake:
                return Brake(p["MARV_REV_MAX"])
            self.phase = Phase.DRIFT
        return IDLE
