"""AUTO: the loaded mission, through the sequencer; waits, paused, while not armed."""

from __future__ import annotations

from marv_autopilot.core.mission.sequencer import FollowLeg, LoiterAt, MissionState, TurnTo
from marv_autopilot.core.modes.base import IDLE, Demand, Mode, ModeHost, ModeNumber, Steer
from marv_autopilot.core.modes.station import StationKeeper

_WAITING = frozenset({MissionState.NOT_STARTED, MissionState.PAUSED})   # built once, tested every tick


class Auto(Mode):
    number = ModeNumber.AUTO
    requires_position = True

    def __init__(self) -> None:
        self.behaviour = StationKeeper()

    def enter(self, v: ModeHost, t: float) -> str | None:
        if v.sequencer.state == MissionState.NO_MISSION:
            return "no mission loaded"
        if v.sequencer.state == MissionState.COMPLETE:
            v.sequencer.set_current(1, None, t)  # AUTO again after the end: from the start
        self.behaviour.reset()
        v.guidance.reset()
        return None

    def exit(self, v: ModeHost, t: float) -> None:
        v.sequencer.pause()

    def update(self, v: ModeHost, t: float) -> Demand:
        seq = v.sequencer
        if not v.armed:
            seq.pause()
            return IDLE
        if seq.state in _WAITING:
            seq.start(t, v.position, v.plan.frame)
        directive = seq.update(t, v.position, v.plan.frame, v.nav.psi)
        if isinstance(directive, FollowLeg):
            self.behaviour.reset()
            out = v.guidance.update(t, v.position, v.nav.psi, directive.leg)
            if out.reached:
                seq.leg_reached(t, v.position, v.plan.frame)
            if out.finished:
                return IDLE
            return Steer(out.speed_ref, out.heading_ref, out)
        if isinstance(directive, LoiterAt):
            return self.behaviour.update(v, t, directive.center, directive.radius)
        if isinstance(directive, TurnTo):
            self.behaviour.reset()
            return Steer(directive.speed, directive.heading)
        return IDLE   # Drift (NAV_DELAY), or the mission has just ended
