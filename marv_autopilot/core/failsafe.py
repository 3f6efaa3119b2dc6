"""The one failsafe manager: detects each failsafe, ranks them, and says what the vehicle must do.

Pure and clock-driven: ``update(t, inputs)`` once per control tick returns a ``Decision`` with
the active set, the STATUSTEXTs of entries and exits, whether throttle must be zero now, and the
one action (HOLD, RTL, disarm) to take this tick. The vehicle only applies it.

The failsafes, highest priority first (the action taken is that of the highest-ranked active
failsafe that has one, whenever any failsafe enters):

- ``LOOP``: the gap between two control steps exceeded MARV_FS_LOOP_S: zero throttle at once,
  so a stalled loop is stopped by the autopilot and never by the PDU's 300 ms timeout;
- ``DBW``: a unit in ER, NCU/TCU silent or the bus down: zero throttle and HOLD; it stays active
  after the PDU has dropped 12 V Auto over it, until the units are OK again;
- ``EKF``: no trusted, fresh navigation state (INS degraded with the fallback untrusted, or data
  older than FS_TIMEOUT) where the mode needs one: FS_EKF_ACTION (0 report, 1 HOLD, 2 disarm);
- ``FENCE``: outside the fence while FENCE_ENABLE: FENCE_ACTION (0 report, 1 RTL, 2 HOLD);
- ``GCS``: no HEARTBEAT from SYSID_MYGCS for FS_GCS_TIMEOUT, once one has been seen (as ArduPilot):
  FS_ACTION (0 none, 1 RTL, 2 HOLD), none in AUTO with FS_GCS_ENABLE 2.

Actions are taken only while the vehicle is in control (armed or asking for control): the
operator's takeover leaves the ACU out of control, so no failsafe fights it. RTL without a
position is HOLD. On recovery the exit is reported and the mode is left as it is (ArduPilot).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Mapping

from marv_autopilot.core.types import Severity

PRIORITY = ("LOOP", "DBW", "EKF", "FENCE", "GCS")
LOOP_RECOVER_S = 1.0      # the loop must keep time this long before LOOP clears
LOOP_MIN_PERIODS = 1.5    # a gap is never shorter than this many control periods


class Action(enum.IntEnum):
    NONE = 0
    RTL = 1
    HOLD = 2
    DISARM = 3   # HOLD and disarm (FS_EKF_ACTION 2)


_FS_ACTION = {0: Action.NONE, 1: Action.RTL, 2: Action.HOLD}
_EKF_ACTION = {0: Action.NONE, 1: Action.HOLD, 2: Action.DISARM}


@dataclass(slots=True)
class Inputs:
    """What the vehicle knows this tick."""

    controlling: bool                 # armed or asking for control (not after a takeover)
    position_ok: bool                 # a trusted, fresh, finite navigation state
    needs_position: bool              # the current mode navigates
    in_auto: bool = False
    dbw_problems: tuple[str, ...] = ()
    fence_breach: str | None = None   # why the boat is outside the fence (None: inside or off)


@dataclass(frozen=True, slots=True)
class Decision:
    """What the vehicle must do this tick; ``action`` is set only on the tick a failsafe enters."""

    active: frozenset[str]
    action: Action = Action.NONE
    zero_throttle: bool = False
    entered: tuple[str, ...] = ()
    cleared: tuple[str, ...] = ()
    texts: tuple[tuple[int, str], ...] = ()   # (MAV_SEVERITY, STATUSTEXT) of entries and exits


QUIET = Decision(frozenset())
"""The decision of a tick with no failsafe active before or after it (shared: it is immutable)."""


class FailsafeManager:
    """Keeps the active failsafes between ticks and the GCS heartbeat watchdog."""

    def __init__(self, params: Mapping[str, float]) -> None:
        self.params = params
        self.active: dict[str, str] = {}      # name -> the entry text
        self.last_gcs: float | None = None
        self._last_t: float | None = None
        self._loop_ok_since: float | None = None

    def gcs_heartbeat(self, t: float) -> None:
        """A HEARTBEAT (or MANUAL_CONTROL / RC override) from the configured GCS at time t."""
        self.last_gcs = t if self.last_gcs is None else max(self.last_gcs, t)

    def loop_limit(self) -> float:
        period = 1.0 / self.params["MARV_LOOP_HZ"]
        return max(self.params["MARV_FS_LOOP_S"], LOOP_MIN_PERIODS * period)

    # --- detection ---------------------------------------------------------------------------
    def _loop(self, t: float, inputs: Inputs) -> str | None:
        """A gap counts only between two steps in control: only then were commands flowing."""
        gap = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t if inputs.controlling else None
        if not inputs.controlling:
            return None
        if gap > self.loop_limit():
            self._loop_ok_since = None
            return f"control loop stalled {gap * 1000:.0f} ms"
        if "LOOP" in self.active:
            if self._loop_ok_since is None:
                self._loop_ok_since = t
            if t - self._loop_ok_since < LOOP_RECOVER_S:
                return self.active["LOOP"]
        return None

    def _gcs(self, t: float) -> str | None:
        if not self.params["FS_GCS_ENABLE"] or self.last_gcs is None:
            return None
        silence = t - self.last_gcs
        return f"GCS lost ({silence:.0f} s)" if silence > self.params["FS_GCS_TIMEOUT"] else None

    def _detect(self, t: float, inputs: Inputs) -> dict[str, str]:
        found: dict[str, str] = {}
        loop = self._loop(t, inputs)
        if loop:
            found["LOOP"] = loop
        if inputs.dbw_problems and (inputs.controlling or "DBW" in self.active):
            found["DBW"] = f"DbW failure: {', '.join(inputs.dbw_problems)}"
        if not inputs.position_ok and (inputs.needs_position or "EKF" in self.active):
            found["EKF"] = "Navigation lost"
        if self.params["FENCE_ENABLE"]:
            if inputs.fence_breach:
                found["FENCE"] = f"fence breach: {inputs.fence_breach}"
            elif not inputs.position_ok and "FENCE" in self.active:
                found["FENCE"] = self.active["FENCE"]   # cannot tell without a position: keep it
        gcs = self._gcs(t)
        if gcs:
            found["GCS"] = gcs
        return found

    # --- actions -----------------------------------------------------------------------------
    def action_of(self, name: str, inputs: Inputs) -> Action:
        """The configured action of one failsafe (ArduPilot's parameters and values)."""
        p = self.params
        if name == "DBW":
            return Action.HOLD
        if name == "EKF":
            return _EKF_ACTION.get(int(p["FS_EKF_ACTION"]), Action.HOLD)
        if name == "FENCE":
            return _FS_ACTION.get(int(p["FENCE_ACTION"]), Action.HOLD)
        if name == "GCS":
            if int(p["FS_GCS_ENABLE"]) == 2 and inputs.in_auto:
                return Action.NONE
            return _FS_ACTION.get(int(p["FS_ACTION"]), Action.HOLD)
        return Action.NONE

    def update(self, t: float, inputs: Inputs) -> Decision:
        """Detect, rank and decide for this tick."""
        found = self._detect(t, inputs)
        if not found and not self.active:
            return QUIET   # the usual tick: nothing active before or now
        entered = tuple(n for n in PRIORITY if n in found and n not in self.active)
        cleared = tuple(n for n in PRIORITY if n in self.active and n not in found)
        texts = [(Severity.CRITICAL, f"Failsafe: {found[n]}") for n in entered]
        texts += [(Severity.INFO, f"Failsafe cleared: {n}") for n in cleared]
        self.active = {n: found[n] for n in PRIORITY if n in found}
        action = Action.NONE
        if entered and inputs.controlling:
            for name in self.active:
                action = self.action_of(name, inputs)
                if action != Action.NONE:
                    break
            if action == Action.RTL and not inputs.position_ok:
                action = Action.HOLD
        zero = "LOOP" in self.active or "DBW" in self.active
        return Decision(active=frozenset(self.active), action=action, zero_throttle=zero, entered=entered,
                        cleared=cleared, texts=tuple(texts))
