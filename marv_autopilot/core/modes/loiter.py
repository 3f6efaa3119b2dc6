"""LOITER: keep station (``modes.station``) at the point where the mode was entered, or was given
(mission end with MIS_DONE_BEHAVE 1); a boat entering at speed brakes with the bucket first."""

from __future__ import annotations

from marv_autopilot.core.guidance.base import Point
from marv_autopilot.core.modes.base import Demand, Mode, ModeHost, ModeNumber
from marv_autopilot.core.modes.station import StationKeeper



class Loiter(Mode):
    number = ModeNumber.LOITER
    requires_position = True

    def __init__(self) -> None:
        self.center: Point | None = None
        self.next_center: Point | None = None  # set by RTL / mission end to loiter where it arrived
        self.behaviour = StationKeeper()

    def enter(self, v: ModeHost, t: float) -> str | None:
        self.center, self.next_center = self.next_center or v.position, None
        self.behaviour.reset()
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        assert self.center is not None
        return self.behaviour.update(v, t, self.center, v.params["LOIT_RADIUS"])
