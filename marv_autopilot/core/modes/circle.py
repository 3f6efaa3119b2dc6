"""CIRCLE: round the point where the mode was entered at CIRC_RADIUS, CIRC_SPEED (0: WP_SPEED),
clockwise or not (CIRC_DIR), as ArduPilot Rover's mode_circle; the speed is capped so that the
turn needs no more than TURN_MAX_G (v = sqrt(a R)), with a STATUSTEXT as ArduPilot sends.

The heading is the circle's tangent turned towards the circle by atan(radial error / lookahead)
(MARV_LOS_LA): a line-of-sight law on the circle instead of on a leg."""

from __future__ import annotations

import math

from marv_autopilot.core.geo import bearing, distance, wrap_pi
from marv_autopilot.core.guidance.base import Point
from marv_autopilot.core.modes.base import IDLE, Demand, Mode, ModeHost, ModeNumber, Steer
from marv_autopilot.core.modes.steering import G
from marv_autopilot.core.types import Severity


def circle_heading(position: Point, center: Point, radius: float, clockwise: bool, lookahead: float,
                   psi: float) -> float:
    """The heading (rad) that joins and follows the circle."""
    d = distance(center, position)
    theta = bearing(center, position) if d > 1e-6 else psi
    turn = 1.0 if clockwise else -1.0
    return wrap_pi(theta + turn * (math.pi / 2 + math.atan2(d - radius, lookahead)))


class Circle(Mode):
    number = ModeNumber.CIRCLE
    requires_position = True

    def __init__(self) -> None:
        self.center: Point | None = None
        self.speed = 0.0

    def enter(self, v: ModeHost, t: float) -> str | None:
        p = v.params
        self.center = v.position
        wanted = p["CIRC_SPEED"] if p["CIRC_SPEED"] > 0 else p["WP_SPEED"]
        cap = math.sqrt(p["TURN_MAX_G"] * G * p["CIRC_RADIUS"])
        self.speed = min(wanted, cap)
        if wanted > cap:
            v.report(f"Circle: max speed is {cap:.1f}", Severity.WARNING)
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        if self.center is None or not v.armed:
            return IDLE
        p = v.params
        heading = circle_heading(v.position, self.center, p["CIRC_RADIUS"], p.get_int("CIRC_DIR") == 0,
                                 p["MARV_LOS_LA"], v.nav.psi)
        return Steer(self.speed, heading)
