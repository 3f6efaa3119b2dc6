"""marv_autopilot.core.arming: each pre-arm check names its reason; the vehicle runs them before arming."""

import pytest

from marv_autopilot.core import arming
from marv_autopilot.core.arming import ArmingState, steady_state_speed
from marv_autopilot.core.events import StatusText
from marv_autopilot.core.fence import Circle, Fence
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.mission.items import FENCE_CIRCLE_INCLUSION, FRAME_GLOBAL_INT, MissionItem, MissionType
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import CommandSource, DbwStatus, NavState, UnitState
from marv_autopilot.core.vehicle import Vehicle

HOME = (57.7, 11.65)
UNITS = ("RCU", "PDU", "TCU", "NCU", "UCU", "OCU")


def healthy_dbw() -> DbwStatus:
    return DbwStatus(units={n: UnitState.OK for n in UNITS})


def state(params: ParamStore | None = None, **changes) -> ArmingState:
    base = dict(position_ok=True, dbw=healthy_dbw(), auto_selected=False, mission_loaded=False,
                params=params or ParamStore(), model=THESIS_MODEL, fence=Fence(), position=(0.0, 0.0))
    return ArmingState(**{**base, **changes})


def test_a_healthy_boat_passes_every_check():
    assert arming.prearm_failures(state()) == []


def test_navigation_must_be_trusted():
    assert arming.check_navigation(state(position_ok=False)) == ["PreArm: navigation state not trusted"]


def test_each_unit_in_error_and_a_silent_ncu_or_tcu_is_named():
    dbw = healthy_dbw()
    dbw.units.update(NCU=UnitState.NC, UCU=UnitState.ER, OCU=UnitState.NC)
    dbw.bus_ok = False
    assert arming.check_dbw_units(state(dbw=dbw)) == ["PreArm: DbW NCU NC", "PreArm: DbW UCU ER",
                                                      "PreArm: DbW CAN bus down"]


def test_another_latched_command_source_blocks_arming():
    dbw = healthy_dbw()
    dbw.sources = {"NCU": CommandSource.ACU, "TCU": CommandSource.TESTING}
    assert arming.check_command_source(state(dbw=dbw)) == ["PreArm: TCU commanded by TESTING"]


def test_auto_needs_a_mission():
    assert arming.check_mission(state(auto_selected=True)) == ["PreArm: no valid mission for AUTO"]
    assert arming.check_mission(state(auto_selected=True, mission_loaded=True)) == []
    assert arming.check_mission(state(auto_selected=False)) == []


def test_steady_state_speed_balances_thrust_and_drag():
    u = steady_state_speed(THESIS_MODEL, 50.0)
    assert THESIS_MODEL.thrust(50.0, u) == pytest.approx(THESIS_MODEL.surge_drag(u), rel=1e-3)
    assert 7.0 < u < 10.0 < steady_state_speed(THESIS_MODEL, 70.0)
    assert steady_state_speed(THESIS_MODEL, 0.0) == 0.0


def test_speeds_beyond_what_thr_max_can_reach_are_inconsistent():
    params = ParamStore()
    params.set("CRUISE_SPEED", 11.0, persist=False)
    params.set("WP_SPEED", 9.0, persist=False)
    reachable = steady_state_speed(THESIS_MODEL, 50.0)
    assert arming.check_parameters(state(params)) == [f"PreArm: CRUISE_SPEED 11 > {reachable:.1f} m/s max",
                                                      f"PreArm: WP_SPEED 9 > {reachable:.1f} m/s max"]
    params.set("MARV_THR_MAX", 70.0, persist=False)
    assert arming.check_parameters(state(params)) == []


def test_speeds_beyond_speed_max_are_inconsistent_and_a_turn_minimum_above_cruise_too():
    params = ParamStore()
    params.set("MARV_SPEED_MAX", 4.0, persist=False)
    assert arming.check_parameters(state(params)) == ["PreArm: CRUISE_SPEED 5 > 4.0 m/s max",
                                                      "PreArm: WP_SPEED 5 > 4.0 m/s max"]
    params = ParamStore()
    params.set("MARV_U_MIN", 6.0, persist=False)
    assert arming.check_parameters(state(params)) == ["PreArm: MARV_U_MIN 6 > CRUISE_SPEED"]


def test_an_enabled_fence_must_exist_and_contain_the_boat():
    params = ParamStore()
    fence = Fence((Circle((0.0, 0.0), 100.0, True),))
    assert arming.check_fence(state(params, position=(500.0, 0.0), fence=fence)) == []   # fence off
    params.set("FENCE_ENABLE", 1, persist=False)
    assert arming.check_fence(state(params)) == ["PreArm: fence enabled but none loaded"]
    assert arming.check_fence(state(params, fence=fence)) == []
    assert arming.check_fence(state(params, fence=fence, position=(500.0, 0.0))) == \
        ["PreArm: fence: outside inclusion circle 1"]
    assert arming.check_fence(state(params, fence=fence, position=None, position_ok=False)) == \
        ["PreArm: fence enabled, no position"]


# --- through the vehicle ----------------------------------------------------------------------
def vehicle(params: ParamStore | None = None) -> Vehicle:
    v = Vehicle(params or ParamStore(), THESIS_MODEL)
    v.step(0.0, NavState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *HOME), healthy_dbw())
    return v


def test_the_vehicle_refuses_to_arm_outside_an_enabled_fence_with_the_reason():
    v = vehicle()
    frame = LocalFrame(*HOME)
    lat, lon = frame.to_geodetic(400.0, 0.0)
    circle = MissionItem(0, FENCE_CIRCLE_INCLUSION, FRAME_GLOBAL_INT, 100.0, x=round(lat * 1e7), y=round(lon * 1e7),
                         mission_type=MissionType.FENCE)
    assert v.set_mission(MissionType.FENCE, [circle]).ok
    assert v.request_arm(True).ok                 # fence not enabled
    v.request_arm(False)
    v.params.set("FENCE_ENABLE", 1, persist=False)
    result = v.request_arm(True)
    assert result.code == "FAILED" and result.reason == "PreArm: fence: outside inclusion circle 1"
    assert v.prearm_failures() == ["PreArm: fence: outside inclusion circle 1"]


def test_arming_check_0_skips_the_checks_with_a_warning():
    params = ParamStore()
    params.set("ARMING_CHECK", 0, persist=False)
    v = vehicle(params)
    v.dbw.units["UCU"] = UnitState.ER
    assert v.prearm_failures() == []
    assert v.request_arm(True).ok
    texts = [e.text for e in v.drain_events() if isinstance(e, StatusText)]
    assert "Arming checks disabled (ARMING_CHECK 0)" in texts


def test_an_inconsistent_parameter_refuses_arming_and_is_reported():
    v = vehicle()
    v.params.set("CRUISE_SPEED", 14.0, persist=False)
    result = v.request_arm(True)
    assert result.code == "FAILED" and result.reason.startswith("PreArm: CRUISE_SPEED 14 >")
