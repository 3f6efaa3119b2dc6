"""The mode interface (after ArduPilot Rover's mode.h) and what a mode asks of the vehicle.

A mode is a small class: ``enter`` (may refuse, with the reason), ``update`` once per tick
returning a ``Demand``, ``exit``; and the questions the vehicle asks before switching
(``requires_position``, ``allows_arming``, ``denied``: a precondition missing). The work is delegated to the guidance, the
sequencer and the station keeper (``modes.station``); modes never produce actuator values themselves.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from marv_autopilot.core.guidance.base import GuidanceOutput, Point
from marv_autopilot.core.types import ActuatorCommand

if TYPE_CHECKING:
    from marv_autopilot.core.follow import LeadTracker
    from marv_autopilot.core.guidance import Guidance
    from marv_autopilot.core.guidance.breadcrumbs import Breadcrumbs
    from marv_autopilot.core.manual_input import PilotInput
    from marv_autopilot.core.mission.sequencer import Sequencer
    from marv_autopilot.core.params import ParamStore
    from marv_autopilot.core.plan import Plan
    from marv_autopilot.core.types import NavState


class ModeHost(Protocol):
    """What a mode reads of, and asks of, the vehicle (``core.vehicle.Vehicle`` is the one host)."""

    params: ParamStore
    nav: NavState | None
    position: Point
    plan: Plan                 # home, rally points and the local frame
    sequencer: Sequencer
    guidance: Guidance
    guided_target_fresh: bool
    breadcrumbs: Breadcrumbs
    lead: LeadTracker

    @property
    def armed(self) -> bool: ...

    @property
    def position_ok(self) -> bool: ...

    def mission_done_behaviour(self, t: float, where: Point | None, text: str) -> None: ...

    def report_reached_target(self) -> None: ...

    def report(self, text: str, severity: int = ...) -> None: ...

    def fall_back(self, number: ModeNumber, t: float, text: str) -> None: ...

    @property
    def pilot_sticks(self) -> PilotInput | None: ...


class ModeNumber(enum.IntEnum):
    """ArduPilot Rover's custom-mode numbers (its ``Mode::Number``), the ones MARV runs and the rest
    a ground station may name; HEARTBEAT, SET_MODE and AVAILABLE_MODES carry these."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


@dataclass(slots=True)   # not frozen: one per control tick, and a frozen one costs five times as much to build
class Steer:
    """Follow a speed and heading reference (through the surge and heading regulators)."""

    speed_ref: float
    heading_ref: float
    guidance: GuidanceOutput | None = None


@dataclass(frozen=True, slots=True)
class Idle:
    """Zero throttle, steering centred."""


@dataclass(frozen=True, slots=True)
class Brake:
    """Zero throttle, steering centred, the reverse bucket down at ``reverse_pct`` (MARV_REV_MAX caps it)."""

    reverse_pct: float


@dataclass(frozen=True, slots=True)
class Direct:
    """The pilot's throttle and steering as they are (MANUAL from shore), through the limiter only."""

    command: ActuatorCommand


Demand = Steer | Idle | Brake | Direct
IDLE = Idle()


class Mode:
    number: ModeNumber
    requires_position = False
    allows_arming = True
    user_selectable = True
    piloted = False      # driven by shore-side sticks (MANUAL_CONTROL / RC_CHANNELS_OVERRIDE)

    @property
    def name(self) -> str:
        return self.number.name

    def denied(self, v: ModeHost, t: float) -> str | None:
        """What the mode needs and has not got (a request for it is DENIED with this), else None."""
        return None

    def enter(self, v: ModeHost, t: float) -> str | None:
        """None if the mode can start now, else the reason it refuses."""
        return None

    def update(self, v: ModeHost, t: float) -> Demand:
        return IDLE

    def exit(self, v: ModeHost, t: float) -> None:
        return None
