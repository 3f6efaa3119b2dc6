"""The seams between the rooms, as Protocols: what an edge may read of, and ask of, the core.

``marv_autopilot.core.vehicle.Vehicle`` and its ``VehicleOutput`` satisfy them; the MAVLink services
and the CAN bridge are typed against these and nothing else, so that what crosses a seam is
written down once (and checked by a type checker) instead of being found out with ``getattr``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Mapping, Protocol, runtime_checkable

from marv_autopilot.core.types import ActuatorCommand, DbwStatus, NavState

if TYPE_CHECKING:
    from marv_autopilot.core.events import Event, NavStatus, Result, VehicleOutput
    from marv_autopilot.core.manual_input import PilotInput, PilotInputs
    from marv_autopilot.core.fence import FenceMonitor
    from marv_autopilot.core.follow import LeadReport
    from marv_autopilot.core.mission.items import MissionItem
    from marv_autopilot.core.modes import Mode, ModeNumber
    from marv_autopilot.core.plan import Plan


@runtime_checkable   # so that a test can hold the vehicle to it
class BridgeOutput(Protocol):
    """What the CAN bridge reads of the vehicle's output each tick."""

    command: ActuatorCommand
    want_control: bool       # the ACU asks for control: cmdSteeringACU goes out
    armed: bool
    mission_state: int       # a MissionState
    mission_seq: int
    mission_total: int
    failsafe: bool
    scenario_state: int      # a ScenarioState, worked out with ``ScenarioState.of``
    wp_dist: float           # m to the waypoint (WP_NAV's data 2)


@runtime_checkable
class MavlinkVehicle(Protocol):
    """What the MAVLink services read of the vehicle and ask of it (each request returns a Result)."""

    mode: ModeNumber
    modes: Mapping[int, Mode]
    plan: Plan          # the stored lists per mission type, home (None before the first fix), the local frame
    nav: NavState | None
    dbw: DbwStatus
    last_output: VehicleOutput | None
    fence_status: FenceMonitor

    @property
    def armed(self) -> bool: ...

    @property
    def failsafes_active(self) -> frozenset[str]: ...

    @property
    def arm_waiting(self) -> bool: ...

    @property
    def arm_failure(self) -> str: ...             # why the last wait for 12 V Auto ended unarmed

    @property
    def pilot_sticks(self) -> PilotInput | None: ...

    pilot: PilotInputs

    def pilot_input(self, pilot: PilotInput) -> None: ...

    @property
    def mission_seq(self) -> int: ...

    @property
    def mission_state(self) -> int: ...

    @property
    def nav_status(self) -> NavStatus: ...

    def prearm_failures(self) -> list[str]: ...

    def gcs_heartbeat(self, t: float, sysid: int) -> None: ...

    def drain_events(self) -> list[Event]: ...

    def request_mode(self, custom_mode: int, t: float | None = None) -> Result: ...

    def request_arm(self, arm: bool, force: bool = False, t: float | None = None) -> Result: ...

    def start_mission(self, first: int | None = None, t: float | None = None) -> Result: ...

    def set_mission_current(self, seq: int, t: float | None = None) -> Result: ...

    def set_mission(self, mission_type: int, items: list[MissionItem], t: float | None = None) -> Result: ...

    def goto(self, lat: float, lon: float, speed: float | None = None, t: float | None = None) -> Result: ...

    def set_speed(self, speed: float, t: float | None = None) -> Result: ...

    def guided_velocity(self, heading: float, speed: float, turn_rate: float | None = None,
                        t: float | None = None) -> Result: ...

    def set_home(self, lat: float, lon: float, alt: float = 0.0, use_current: bool = False,
                 t: float | None = None) -> Result: ...

    def lead_report(self, report: LeadReport, t: float | None = None) -> None: ...
