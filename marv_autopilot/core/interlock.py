"""The DbW interlock as the ACU sees it: asking for control, the operator's 12 V Auto, and what the
OCU is shown.

The PDU, NCU and TCU latch the ACU while it sends cmdSteeringACU (``want_control``); the PDU
closes the 12 V Auto relay only when the operator engages it. The vehicle is armed only while it
wants control, 12 V Auto is on and NCU and TCU report the ACU as their source. 12 V Auto going
off while the ACU wants control is a takeover; asking for more than ``ARM_WAIT_S`` without the
operator engaging it gives up; NCU/TCU releasing the ACU while armed leaves it *soft disarmed*
(still sending zero commands, so the PDU does not latch ERROR, and never re-arming on its own).
The vehicle acts on what ``update`` reports (mode, mission, texts); this module keeps the state.
"""

from __future__ import annotations

from dataclasses import dataclass

from marv_autopilot.core import arming
from marv_autopilot.core.types import CommandSource, DbwStatus, ScenarioState

ARM_WAIT_S = 30.0            # the ACU's handler gave up waiting for 12 V Auto after 30 s
CONTROL_UNITS = arming.CONTROL_UNITS


@dataclass(frozen=True, slots=True)
class InterlockStep:
    """What one tick of the interlock found: the vehicle reports and acts on each."""

    took_over: bool     # 12 V Auto went off while the ACU wanted control
    timed_out: bool     # asked for control for ARM_WAIT_S without 12 V Auto
    released: bool      # NCU/TCU dropped the ACU while armed: now soft disarmed
    armed: bool         # the vehicle is armed after this tick


class DbwInterlock:
    """Whether the ACU asks for control, and whether the units have given it."""

    def __init__(self) -> None:
        self.want_control = False
        self.soft_disarmed = False
        self._arm_requested_at: float | None = None
        self._had_auto = False
        self._units: dict | None = None   # the unit states and bus the last problems were found for
        self._bus_ok: bool | None = None
        self._found: tuple[str, ...] = ()

    def request(self, t: float) -> bool:
        """Ask for control (an accepted arm request); True if it was not asked for already."""
        self.soft_disarmed = False
        if self.want_control:
            return False
        self.want_control = True
        self._arm_requested_at = t
        return True

    def release(self, auto_12v: bool) -> None:
        """A disarm: with 12 V Auto on keep commanding zero (the PDU must not time out), else let go."""
        if auto_12v and self.want_control:
            self.soft_disarmed = True
        else:
            self.want_control = False
            self.soft_disarmed = False
        self._arm_requested_at = None

    def update(self, t: float, dbw: DbwStatus, armed: bool) -> InterlockStep:
        """One tick against the units' states; ``armed``: whether the vehicle was armed until now."""
        latched = dbw.auto_12v
        for name in CONTROL_UNITS:
            latched = latched and dbw.sources.get(name) == CommandSource.ACU
        took_over = self._had_auto and not dbw.auto_12v and self.want_control
        if took_over:
            self.want_control = False
            self.soft_disarmed = False
            armed = False
        self._had_auto = dbw.auto_12v
        timed_out = self.want_control and not dbw.auto_12v and self._arm_requested_at is not None \
            and t - self._arm_requested_at > ARM_WAIT_S
        if timed_out:
            self.want_control = False
            self._arm_requested_at = None
        released = armed and not latched and self.want_control and not self.soft_disarmed
        if released:   # never re-arm on our own
            self.soft_disarmed = True
        now_armed = self.want_control and latched and not self.soft_disarmed
        if now_armed:
            self._arm_requested_at = None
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
