"""What the vehicle answers and reports: a request's ``Result``, the events the edges drain
(``Vehicle.drain_events``), NAV_CONTROLLER_OUTPUT's ``NavStatus`` and the per-tick ``VehicleOutput``."""

from __future__ import annotations

from dataclasses import dataclass

from marv_autopilot.core.types import ActuatorCommand


@dataclass(frozen=True, slots=True)
class Result:
    """Outcome of a request; ``code`` is a MAV_RESULT name."""

    code: str
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.code == "ACCEPTED"


ACCEPTED = Result("ACCEPTED")


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class ItemReached:
    seq: int


@dataclass(frozen=True, slots=True)
class ModeChanged:
    mode: int


@dataclass(frozen=True, slots=True)
class ArmedChanged:
    armed: bool


@dataclass(frozen=True, slots=True)
class Takeover:
    """The operator took the boat back (12 V Auto off); ``cause`` says whether a DbW failure forced it."""

    cause: str


@dataclass(frozen=True, slots=True)
class MissionChanged:
    mission_type: int


@dataclass(frozen=True, slots=True)
class HomeChanged:
    lat: float
    lon: float
    alt: float


Event = StatusText | ItemReached | ModeChanged | ArmedChanged | Takeover | MissionChanged | HomeChanged


@dataclass(frozen=True, slots=True)
class NavStatus:
    """What NAV_CONTROLLER_OUTPUT shows (degrees, metres)."""

    nav_bearing: float = 0.0
    target_bearing: float = 0.0
    wp_dist: float = 0.0
    xtrack: float = 0.0


@dataclass(slots=True)
class VehicleOutput:
    command: ActuatorCommand
    want_control: bool
    armed: bool
    mode: int
    mission_state: int
    mission_seq: int
    mission_total: int
    failsafe: bool
    scenario_state: int
    speed_ref: float = 0.0       # the guidance's demand, after the speed limit
    speed_tracked: float = 0.0   # the shaped reference the surge controller tracks
    heading_ref: float = 0.0     # rad
    xtrack: float = 0.0
    wp_dist: float = 0.0
    target_bearing: float = 0.0  # rad
