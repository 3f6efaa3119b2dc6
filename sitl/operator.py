"""The simulated person on the boat, and the script that tells them what to do when.

On MARV the operator holds the foot pedal and presses the blue button to let 12 V Auto through
once the PDU has closed its relay; releasing the pedal or pressing red hands the boat back
(thesis 2.3.3.7 and 2.4.2). The default operator is cooperative: pedal held, blue pressed a
reaction time after every relay closure, until they take over; ``engage`` makes them cooperative
again. A script such as ``["start@5s", "takeover@120s", "ncu:silent@60s"]`` adds actions and
unit faults at given times.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Iterable

UNITS = ("pdu", "ncu", "tcu", "rcu", "ocu", "ucu")
FAULTS = {"silent": "silent", "er": "er", "babble": "babble", "babbling": "babble", "dlc": "dlc", "ok": "ok"}
ACTIONS = {
    "start": "start",            # green button on the scenario (optional :N slot, default WP_NAV)
    "engage": "engage",          # hold the pedal and press blue now; cooperative again
    "takeover": "takeover",      # release the pedal
    "redbutton": "redbutton",    # press red
    "pedal": "pedal",            # hold the pedal again (no blue press)
    "log": "log",                # log:start / log:stop from the OCU menu (743)
    "reset": "reset",            # resetScenarioHandler 679 (no real OCU sends it)
    "rc": "rc",                  # rc:on / rc:off, the radio transmitter link
    "power": "power",            # power:acu-reboot, acu-shutdown, pdu-reboot, dbw-reboot, pdu-shutdown
}
POWER = {"acu-reboot": (583, 1), "acu-shutdown": (583, 2), "dbw-reboot": (615, 0), "pdu-reboot": (615, 1),
         "pdu-shutdown": (615, 2)}
_TIME = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)(ms|s|min)?$")
_SCALE = {None: 1.0, "s": 1.0, "ms": 0.001, "min": 60.0}


class OperatorScriptError(ValueError):
    """A script entry that cannot be understood, with the entry and the reason."""


@dataclass(frozen=True, slots=True)
class OperatorEvent:
    t: float
    action: str        # an ACTIONS value, or "fault"
    arg: str | None = None
    unit: str | None = None


def _parse_time(text: str, entry: str) -> float:
    m = _TIME.match(text.strip().lower())
    if not m:
        raise OperatorScriptError(f"{entry!r}: time {text!r} is not like 12s, 1.5s, 500ms or 2min")
    return float(m.group(1)) * _SCALE[m.group(2)]


def parse_event(entry: str) -> OperatorEvent:
    """One ``what@when`` entry, e.g. ``takeover@120s``, ``start:7@5s``, ``ncu:silent@60s``."""
    if entry.count("@") != 1:
        raise OperatorScriptError(f"{entry!r}: expected 'action@time', e.g. 'takeover@120s'")
    what, when = entry.strip().split("@")
    t = _parse_time(when, entry)
    head, _, arg = what.strip().lower().partition(":")
    if head in UNITS:
        if arg not in FAULTS:
            raise OperatorScriptError(f"{entry!r}: unit fault must be one of {', '.join(sorted(FAULTS))}")
        return OperatorEvent(t, "fault", FAULTS[arg], head)
    if head not in ACTIONS:
        raise OperatorScriptError(
            f"{entry!r}: unknown action {head!r}; use {', '.join(ACTIONS)} or <unit>:<fault> with unit in {', '.join(UNITS)}")
    if head == "start":
        if arg and not (arg.isdigit() and int(arg) < 8):
            raise OperatorScriptError(f"{entry!r}: scenario slot must be 0..7")
        return OperatorEvent(t, "start", arg or None)
    if head == "log" and arg not in ("start", "stop"):
        raise OperatorScriptError(f"{entry!r}: use log:start or log:stop")
    if head == "rc" and arg not in ("on", "off"):
        raise OperatorScriptError(f"{entry!r}: use rc:on or rc:off")
    if head == "power" and arg not in POWER:
        raise OperatorScriptError(f"{entry!r}: power option must be one of {', '.join(POWER)}")
    if head in ("engage", "takeover", "redbutton", "pedal", "reset") and arg:
        raise OperatorScriptError(f"{entry!r}: {head} takes no argument")
    return OperatorEvent(t, head, arg or None)


def parse_script(entries: Iterable[str]) -> list[OperatorEvent]:
    """All entries (also comma-separated within one string), in time order (stable for ties)."""
    events = []
    for item in entries:
        for entry in str(item).split(","):
            if entry.strip():
                events.append(parse_event(entry))
    return sorted(events, key=lambda e: e.t)


class Operator:
    """Pedal, blue and red buttons, and the latch they make on the 12 V Auto line.

    12 V Auto is on when the PDU's relay is closed, the pedal is held and blue has been pressed
    since the relay closed (the latch drops with the relay, the pedal or red).

    ``steady_until``: before this time ``line_on`` with the relay of its last call gives the
    same answer and changes nothing, unless one of the operator's methods is called meanwhile.
    The DbW scheduler needs the line before every unit pass and asks only when it may have changed.
    """

    def __init__(self, reaction_s: float = 0.8, cooperative: bool = True) -> None:
        if not reaction_s >= 0:
            raise ValueError(f"operator reaction time must be >= 0, got {reaction_s!r}")
        self.reaction_s = reaction_s
        self.cooperative = cooperative
        self.pedal = True
        self.engaged = False
        self._relay_since: float | None = None
        self.steady_until = -math.inf

    def line_on(self, t: float, relay: bool) -> bool:
        """Whether 12 V Auto is on the line at ``t`` given the PDU's relay."""
        self.steady_until = math.inf   # unless still waiting to press blue, below
        if not relay:
            self._relay_since = None
            self.engaged = False
            return False
        if self._relay_since is None:
            self._relay_since = t
        if self.engaged:   # latched: only the pedal matters now
            return self.pedal
        if self.cooperative and self.pedal:
            if t - self._relay_since >= self.reaction_s:
                self.engaged = True
            else:   # early rather than late: the press itself is decided above
                self.steady_until = self._relay_since + self.reaction_s - 1e-6
        return self.engaged and self.pedal

    def engage(self, relay: bool) -> None:
        self.pedal = True
        self.cooperative = True
        self.engaged = relay
        self.steady_until = -math.inf

    def takeover(self) -> None:
        self.pedal = False
        self.engaged = False
        self.cooperative = False
        self.steady_until = -math.inf

    def red_button(self) -> None:
        self.engaged = False
        self.cooperative = False
        self.steady_until = -math.inf

    def hold_pedal(self) -> None:
        self.pedal = True
        self.steady_until = -math.inf
