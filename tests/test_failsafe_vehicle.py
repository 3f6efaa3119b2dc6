"""The vehicle acting through the failsafe manager: what it feeds it and how it applies the decision.

A boat standing still with a steady fix and a DbW that latches the ACU as the PDU would; each
test breaks one thing and reads the vehicle's output, events and HEARTBEAT status.
"""

from __future__ import annotations

import pytest

from marv_autopilot.core.events import StatusText
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.mission.items import home_item, waypoint
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, CommandSource, DbwStatus, NavState, UnitState
from marv_autopilot.core.vehicle import Vehicle
from mavlink.heartbeat import system_status

HOME = (57.7, 11.65)
FRAME = LocalFrame(*HOME)
MANUAL, HOLD, AUTO, RTL, GUIDED = ModeNumber.MANUAL, ModeNumber.HOLD, ModeNumber.AUTO, ModeNumber.RTL, ModeNumber.GUIDED
DT = 0.02
MAV_STATE_CRITICAL = 5


class Boat:
    def __init__(self, **params) -> None:
        self.params = ParamStore()
        for name, value in params.items():
            self.params.set(name, value, persist=False)
        self.vehicle = Vehicle(self.params, THESIS_MODEL)
        self.dbw = DbwStatus(units={n: UnitState.OK for n in ("RCU", "PDU", "TCU", "NCU", "UCU", "OCU")})
        self.t = 0.0
        self.nav_t_lag = 0.0
        self.trusted = True
        self.out = None
        self.texts: list[str] = []

    def tick(self) -> None:
        nav = NavState(self.t - self.nav_t_lag, 0.0, 0.0, 0.0, 4.0, 0.0, 0.0, *HOME, vel_n=4.0, trusted=self.trusted)
        self.out = self.vehicle.step(self.t, nav, self.dbw)
        self.texts += [e.text for e in self.vehicle.drain_events() if isinstance(e, StatusText)]
        acu = CommandSource.ACU if self.out.want_control else CommandSource.NONE
        self.dbw.sources = {"NCU": acu, "TCU": acu}
        self.dbw.auto_12v = self.out.want_control
        self.t = round(self.t + DT, 9)

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            self.tick()

    def armed_in(self, mode: int) -> "Boat":
        self.run(0.1)
        if mode == AUTO:
            items = [home_item(*HOME), waypoint(1, *FRAME.to_geodetic(500.0, 0.0))]
            assert self.vehicle.set_mission(0, items).ok
        if mode == GUIDED:
            assert self.vehicle.goto(*FRAME.to_geodetic(500.0, 0.0)).ok
        else:
            assert self.vehicle.request_mode(mode).ok
        assert self.vehicle.request_arm(True).ok
        self.run(0.2)
        assert self.out.armed and self.out.mode == mode
        return self


def test_stale_navigation_data_older_than_fs_timeout_is_navigation_loss():
    boat = Boat(FS_TIMEOUT=0.5).armed_in(AUTO)
    boat.nav_t_lag = 0.4
    boat.run(0.2)
    assert not boat.out.failsafe
    boat.nav_t_lag = 0.6
    boat.tick()
    assert boat.out.failsafe and boat.out.mode == HOLD and "Failsafe: Navigation lost" in boat.texts
    assert system_status(boat.out.mode, bool(boat.vehicle.failsafes_active)) == MAV_STATE_CRITICAL


def test_an_untrusted_state_is_navigation_loss_and_recovery_keeps_the_failsafe_mode():
    boat = Boat().armed_in(GUIDED)
    boat.trusted = False
    boat.tick()
    assert boat.vehicle.failsafes_active == {"EKF"} and boat.out.mode == HOLD
    boat.trusted = True
    boat.tick()
    assert not boat.out.failsafe and "Failsafe cleared: EKF" in boat.texts and boat.out.mode == HOLD


def test_only_heartbeats_from_sysid_mygcs_feed_the_gcs_watchdog():
    boat = Boat(FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=2.0, SYSID_MYGCS=200).armed_in(AUTO)
    boat.vehicle.gcs_heartbeat(boat.t, 200)
    for _ in range(round(3.0 / DT)):
        boat.vehicle.gcs_heartbeat(boat.t, 255)      # a GCS with the default id, not the configured one
        boat.vehicle.gcs_heartbeat(boat.t, 1)        # a companion
        boat.vehicle.gcs_heartbeat(boat.t, "200")    # malformed: ignored, no crash
        boat.vehicle.gcs_heartbeat(float("nan"), 200)
        boat.vehicle.gcs_heartbeat(None, 200)
        boat.tick()
    assert boat.vehicle.failsafes_active == {"GCS"} and boat.out.mode == HOLD
    assert any(t.startswith("Failsafe: GCS lost") for t in boat.texts)


def test_gcs_loss_with_fs_action_rtl_returns_home():
    boat = Boat(FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=2.0, FS_ACTION=1, WP_RADIUS=0.5).armed_in(GUIDED)
    boat.vehicle.set_home(*FRAME.to_geodetic(-200.0, 0.0))
    boat.vehicle.gcs_heartbeat(boat.t, 255)
    boat.run(2.1)
    assert boat.vehicle.failsafes_active == {"GCS"} and boat.out.mode == RTL


def test_an_rtl_failsafe_action_without_a_position_holds():
    boat = Boat(FS_EKF_ACTION=0, FS_GCS_ENABLE=1, FS_ACTION=1,
                FS_GCS_TIMEOUT=2.0).armed_in(GUIDED)
    boat.vehicle.gcs_heartbeat(boat.t, 255)
    boat.run(1.0)
    boat.trusted = False
    boat.run(1.5)
    assert boat.vehicle.failsafes_active == {"EKF", "GCS"} and boat.out.mode == HOLD


def test_failsafe_zero_throttle_passes_through_the_limiter():
    boat = Boat().armed_in(AUTO)
    boat.vehicle.helm.limiter.last_steering_deg = 20.0       # the nozzle hard over when the unit fails
    boat.dbw.units["NCU"] = UnitState.ER
    boat.tick()
    step = boat.params["MARV_STEER_RATE"] * DT
    assert boat.out.command == ActuatorCommand(0.0, pytest.approx(20.0 - step), 0.0)   # slewed, not jumped
    boat.run(1.0)
    assert boat.out.command == ActuatorCommand(0.0, 0.0, 0.0)


def test_a_stalled_step_cuts_throttle_at_the_next_step_whatever_the_mode_demands():
    boat = Boat().armed_in(GUIDED)
    boat.run(2.0)
    assert boat.out.command.throttle_pct > 0.0
    boat.t += 0.15
    boat.tick()
    assert boat.vehicle.failsafes_active == {"LOOP"} and boat.out.command.throttle_pct == 0.0
    assert boat.out.mode == GUIDED                      # no mode change: the loop is back
    boat.run(1.1)
    assert not boat.out.failsafe and boat.out.command.throttle_pct > 0.0


def test_a_fence_mission_with_a_broken_polygon_is_refused():
    from marv_autopilot.core.mission.items import FENCE_POLYGON_INCLUSION, FRAME_GLOBAL_INT, MissionItem, MissionType

    boat = Boat()
    boat.run(0.1)
    lat, lon = FRAME.to_geodetic(100.0, 0.0)
    items = [MissionItem(i, FENCE_POLYGON_INCLUSION, FRAME_GLOBAL_INT, 4.0, x=round(lat * 1e7) + i,
                         y=round(lon * 1e7), mission_type=MissionType.FENCE) for i in range(3)]
    result = boat.vehicle.set_mission(MissionType.FENCE, items)
    assert result.code == "FAILED" and "polygon" in result.reason
    assert boat.vehicle.plan.missions[MissionType.FENCE] == []


def test_a_fence_loaded_before_the_first_fix_is_placed_once_the_frame_exists():
    from marv_autopilot.core.mission.items import FENCE_CIRCLE_INCLUSION, FRAME_GLOBAL_INT, MissionItem, MissionType

    boat = Boat(FENCE_ENABLE=1)
    lat, lon = FRAME.to_geodetic(300.0, 0.0)
    circle = MissionItem(0, FENCE_CIRCLE_INCLUSION, FRAME_GLOBAL_INT, 100.0, x=round(lat * 1e7), y=round(lon * 1e7),
                         mission_type=MissionType.FENCE)
    assert boat.vehicle.set_mission(MissionType.FENCE, [circle]).ok
    assert boat.vehicle.plan.fence.empty                     # no local frame yet
    boat.tick()
    assert not boat.vehicle.plan.fence.empty
    assert boat.vehicle.fence_breach() == "outside inclusion circle 1"
    assert "PreArm: fence: outside inclusion circle 1" in boat.vehicle.prearm_failures()
