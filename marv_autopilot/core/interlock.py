"""The DbW interlock as the ACU sees it: asking for control, the operator's 12 V Auto, and what the
OCU is shown.

The PDU, NCU and TCU latch the ACU while it sends cmdSteeringACU (``want_control``); the PDU
closes the 12 V Auto relay only when the operator engages it. The vehicle is armed only while it
wants control, 12 V Auto is on and NCU and TCU report the ACU as their source. 12 V Auto going
off while the ACU wants control is a takeover; waiting MARV_ARM_WAIT for the operator and NCU/TCU
without being armed gives up; NCU/TCU releasing the ACU while armed leaves it *soft disarmed*
(still sending zero commands, so the PDU does not latch ERROR, and never re-arming on its own).
An arm request is answered IN_PROGRESS while ``waiting``; a wait that ends unarmed leaves its
reason in ``arm_failure`` (what ARM is finally answered FAILED with).
The vehicle acts on what ``update`` reports (mode, mission, texts); this module keeps the state.
"""

from __future__ import annotations

from dataclasses import dataclass

from marv_autopilot.core import arming
from marv_autopilot.core.types import CommandSource, DbwStatus, ScenarioState

CONTROL_UNITS = arming.CONTROL_UNITS


@dataclass(frozen=True, slots=True)
class InterlockStep:
    """What one tick of the interlock found: the vehicle reports and acts on each."""

    took_over: bool     # 12 V Auto went off while the ACU wanted control
    timed_out: str      # why waiting MARV_ARM_WAIT for the arming gave up ("" if it did not)
    released: bool      # NCU/TCU dropped the ACU while armed: now soft disarmed
    armed: bool         # the vehicle is armed after this tick


# the usual tick, nothing to report: shared (they are immutable)
STEADY = {armed: InterlockStep(False, "", False, armed) for armed in (False, True)}


class DbwInterlock:
    """Whether the ACU asks for control, and whether the units have given it."""

    def __init__(self) -> None:
        self.want_control = False
        self.soft_disarmed = False
        self._arm_requested_at: float | None = None
        self.arm_failure = ""          # why the last wait for 12 V Auto ended unarmed
        self._had_auto = False
        self._units: dict | None = None   # the unit states and bus the last problems were found for
        self._bus_ok: bool | None = None
        self._found: tuple[str, ...] = ()

    @property
    def waiting(self) -> bool:
        """An arm request waits for the operator's 12 V Auto (and NCU/TCU to latch the ACU)."""
        return self._arm_requested_at is not None

    def request(self, t: float) -> bool:
        """Ask for control (an accepted arm request); True if a new wait for the operator began."""
        self.soft_disarmed = False
        self.want_control = True
        if self._arm_requested_at is not None:
            return False
        self._arm_requested_at = t
        self.arm_failure = ""
        return True

    def _end_wait(self, reason: str) -> None:
        if self._arm_requested_at is not None:
            self.arm_failure = reason
        self._arm_requested_at = None

    def release(self, auto_12v: bool, reason: str = "Arming cancelled") -> None:
        """A disarm: with 12 V Auto on keep commanding zero (the PDU must not time out), else let go."""
        if auto_12v and self.want_control:
            self.soft_disarmed = True
        else:
            self.want_control = False
            self.soft_disarmed = False
        self._end_wait(reason)

    def update(self, t: float, dbw: DbwStatus, armed: bool, wait_s: float) -> InterlockStep:
        """One tick against the units' states; ``armed``: whether the vehicle was armed until now;
        ``wait_s``: how long an arm request may wait (MARV_ARM_WAIT)."""
        latched = dbw.auto_12v
        for name in CONTROL_UNITS:
            latched = latched and dbw.sources.get(name) == CommandSource.ACU
        took_over = self._had_auto and not dbw.auto_12v and self.want_control
        if took_over:
            self.want_control = False
            self.soft_disarmed = False
            armed = False
            self._end_wait("Arming failed: 12 V Auto off")
        self._had_auto = dbw.auto_12v
        timed_out = ""
        if self.want_control and not latched and self._arm_requested_at is not None \
                and t - self._arm_requested_at > wait_s:
            if dbw.auto_12v:   # engaged, but NCU/TCU never took the ACU: keep commanding zero
                self.soft_disarmed = True
                timed_out = "Arming timed out: NCU/TCU did not take the ACU"
            else:
                self.want_control = False
                timed_out = "Arming timed out: 12 V Auto not engaged"
            self._end_wait(timed_out)
        released = armed and not latched and self.want_control and not self.soft_disarmed
        if released:   # never re-arm on our own
            self.soft_disarmed = True
        now_armed = self.want_control and latched and not self.soft_disarmed
        if now_armed:
            self._arm_requested_at = None
        if not (took_over or timed_out or released):
            return STEADY[now_armed]
        return InterlockStep(took_over, timed_out, released, now_armed)

    def problems(self, dbw: DbwStatus) -> tuple[str, ...]:
        """``arming.dbw_problems``, worked out again only when the unit states or the bus change
        (they change a few times a run; the failsafes ask every tick)."""
        if dbw.units != self._units or dbw.bus_ok != self._bus_ok:
            self._units, self._bus_ok = dict(dbw.units), dbw.bus_ok
            self._found = tuple(arming.dbw_problems(dbw))
        return self._found

    def scenario_state(self, armed: bool, failsafe: bool, mission_complete: bool) -> ScenarioState:
        """What the OCU shows of the WP_NAV scenario (stateScenario)."""
        return ScenarioState.of(self.want_control, armed, failsafe, self.soft_disarmed or mission_complete)
