"""What a person at the terminal wants to see of a run, one line per event, with the simulated time.

Pure: fed the vehicle's own events (the ones MAVLink reports too) and, once a tick, the state
they do not cover (failsafes entering and clearing, the mission completing); it returns lines
and never reads text the vehicle wrote for a ground station.
"""

from __future__ import annotations

from typing import Callable, Iterable

from marv_autopilot.core.events import ArmedChanged, ItemReached, ModeChanged, Takeover
from marv_autopilot.core.mission.sequencer import MissionState


def stamp(t: float, text: str) -> str:
    """A terminal line: the simulated time, then what happened."""
    return f"[{t:8.1f} s] {text}"


class RunWatcher:
    """Turns vehicle events and state changes into terminal lines.

    ``waypoints``: the NAV_WAYPOINT seqs; ``legs``: how many waypoints the sequencer will sail
    to, jumps followed (the N of "waypoint n/N"); ``xte_rms``: the scorer's figure so far.
    """

    def __init__(self, mode_names: dict[int, str], waypoints: Iterable[int], legs: int,
                 xte_rms: Callable[[], float]) -> None:
        self.mode_names = mode_names
        self.waypoints = frozenset(waypoints)
        self.legs = legs
        self.xte_rms = xte_rms
        self.reached = 0
        self._failsafes: dict[str, str] = {}
        self._complete = False

    def events(self, t: float, events: Iterable[object]) -> list[str]:
        lines = []
        for event in events:
            if isinstance(event, ArmedChanged):
                lines.append(stamp(t, "armed" if event.armed else "disarmed"))
            elif isinstance(event, ModeChanged):
                lines.append(stamp(t, f"mode {self.mode_names.get(event.mode, event.mode)}"))
            elif isinstance(event, Takeover):
                lines.append(stamp(t, f"{event.cause}: the operator has the boat (MANUAL)"))
            elif isinstance(event, ItemReached) and event.seq in self.waypoints:
                self.reached += 1
                lines.append(stamp(t, f"waypoint {self.reached}/{self.legs} reached (item {event.seq}), "
                                      f"XTE RMS so far {self.xte_rms():.2f} m"))
        return lines

    def state(self, t: float, failsafes: dict[str, str], mission_state: int) -> list[str]:
        """Failsafes (name -> why) entering and clearing, and the mission completing."""
        lines = []
        if failsafes != self._failsafes:
            for name in failsafes.keys() - self._failsafes.keys():
                lines.append(stamp(t, f"FAILSAFE {name}: {failsafes[name]}"))
            for name in self._failsafes.keys() - failsafes.keys():
                lines.append(stamp(t, f"failsafe {name} cleared"))
            self._failsafes = dict(failsafes)
        complete = mission_state == MissionState.COMPLETE
        if complete and not self._complete:
            lines.append(stamp(t, f"mission complete: {self.reached} waypoints reached in {t:.1f} s, "
                                  f"XTE RMS {self.xte_rms():.2f} m"))
        self._complete = complete
        return lines
