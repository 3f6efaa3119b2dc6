"""The vehicle end to end in lockstep: arming through the 12 V Auto interlock, takeover, DbW
failures, the OCU's start, mission execution, GUIDED, RTL and LOITER on the simulated hull.

``Harness`` drives ``Vehicle.step`` at 50 Hz with NavStates from ``sitl.dynamics.VesselSim``
and a DbwStatus that follows the PDU's rules as far as the vehicle can see them: NCU and TCU
latch the ACU while it sends commands, and 12 V Auto appears only when the ACU is latched and
the operator engages it.
"""

from __future__ import annotations

import math

import pytest

from marv_autopilot.core.events import ArmedChanged, ItemReached, ModeChanged, StatusText
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.interfaces import BridgeOutput, MavlinkVehicle
from marv_autopilot.core.mission.items import DO_SET_HOME, MissionItem, change_speed, home_item, waypoint
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import CommandSource, DbwStatus, NavState, ScenarioState, UnitState
from marv_autopilot.core.vehicle import Vehicle
from sitl.dynamics import VesselSim

HOME = (57.7, 11.65)
FRAME = LocalFrame(*HOME)
MANUAL, HOLD, LOITER, AUTO, RTL, GUIDED, INITIALISING = (
    ModeNumber.MANUAL, ModeNumber.HOLD, ModeNumber.LOITER, ModeNumber.AUTO, ModeNumber.RTL, ModeNumber.GUIDED,
    ModeNumber.INITIALISING)
DT = 0.02


class Harness:
    def __init__(self, params: ParamStore | None = None, environment=None, psi0: float = 0.0) -> None:
        self.params = params or ParamStore()
        self.vehicle = Vehicle(self.params, THESIS_MODEL)
        self.sim = VesselSim(THESIS_MODEL, 0.01, eta=(0.0, 0.0, psi0), environment=environment)
        self.dbw = DbwStatus(units={n: UnitState.OK for n in ("RCU", "PDU", "TCU", "NCU", "UCU", "OCU")})
        self.operator_auto = False
        self.nav_available = True
        self.t = 0.0
        self.out = None
        self.events: list = []

    def nav(self) -> NavState | None:
        if not self.nav_available:
            return None
        (n, e, psi), (u, v, r) = self.sim.eta, self.sim.nu
        lat, lon = FRAME.to_geodetic(n, e)
        vn, ve = self.sim.velocity_ned
        return NavState(self.t, n, e, psi, u, v, r, lat, lon, vn, ve)

    @property
    def pos(self) -> tuple[float, float]:
        return self.sim.eta[0], self.sim.eta[1]

    def tick(self) -> None:
        self.out = self.vehicle.step(self.t, self.nav(), self.dbw)
        self.events += self.vehicle.drain_events()
        acu = CommandSource.ACU if self.out.want_control else CommandSource.NONE
        if self.dbw.sources.get("NCU") not in (None, CommandSource.NONE, CommandSource.ACU):
            acu = self.dbw.sources["NCU"]   # another source stays latched
        self.dbw.sources = {"NCU": acu, "TCU": acu}
        self.dbw.auto_12v = self.operator_auto and acu == CommandSource.ACU
        cmd = self.out.command
        self.sim.step(cmd.throttle_pct, cmd.steering_deg, cmd.reverse_pct)
        self.sim.step(cmd.throttle_pct, cmd.steering_deg, cmd.reverse_pct)
        self.t = round(self.t + DT, 9)

    def run(self, seconds: float, until=None) -> bool:
        for _ in range(int(round(seconds / DT))):
            self.tick()
            if until is not None and until(self):
                return True
        return False

    def arm(self) -> None:
        assert self.vehicle.request_arm(True, t=self.t).ok
        self.operator_auto = True
        assert self.run(2.0, until=lambda h: h.out.armed)

    def texts(self) -> list[str]:
        return [e.text for e in self.events if isinstance(e, StatusText)]

    def reached(self) -> list[int]:
        return [e.seq for e in self.events if isinstance(e, ItemReached)]


def square_mission(side: float = 150.0, speed: float = 6.0) -> list[MissionItem]:
    items = [home_item(*HOME)]
    for n, e in ((side, 0.0), (side, side), (0.0, side), (0.0, 0.0)):
        items.append(change_speed(len(items), speed))
        items.append(waypoint(len(items), *FRAME.to_geodetic(n, e)))
    return items


def ready(params: ParamStore | None = None, **kw) -> Harness:
    h = Harness(params, **kw)
    h.run(0.1)
    assert h.vehicle.mode == MANUAL
    return h


# --- boot and mode changes -----------------------------------------------------------------
def test_boots_initialising_until_a_trusted_state_then_manual():
    h = Harness()
    h.nav_available = False
    h.run(1.0)
    assert h.out.mode == INITIALISING and not h.out.want_control
    h.nav_available = True
    h.run(0.1)
    assert h.out.mode == MANUAL
    assert h.vehicle.plan.home == pytest.approx((*HOME, 0.0))


def test_modes_that_need_a_position_refuse_without_one():
    h = ready()
    h.nav_available = False
    h.run(0.1)
    for mode in (AUTO, GUIDED, LOITER, RTL):
        result = h.vehicle.request_mode(mode)
        assert result.code == "FAILED" and "position" in result.reason
    assert h.vehicle.request_mode(HOLD).ok and h.vehicle.mode == HOLD


def test_the_vehicle_and_its_output_offer_what_the_edges_read():
    h = ready()
    assert isinstance(h.vehicle, MavlinkVehicle) and isinstance(h.out, BridgeOutput)


def test_initialising_and_unknown_modes_cannot_be_selected():
    h = ready()
    for mode in (INITIALISING, 2, 99, -1, math.nan):
        assert h.vehicle.request_mode(mode).code == "FAILED"
    assert h.vehicle.mode == MANUAL


def test_auto_refuses_without_a_mission():
    h = ready()
    result = h.vehicle.request_mode(AUTO)
    assert result.code == "DENIED" and result.reason == "AUTO: the mission has no NAV item: nothing for AUTO to sail"
    h.vehicle.set_mission(0, [home_item(*HOME[:2]), change_speed(1, 4.0)])   # a DO item alone sails nowhere either
    assert h.vehicle.request_mode(AUTO).code == "DENIED" and h.vehicle.start_mission().code == "DENIED"


# --- arming through the interlock ------------------------------------------------------------
def test_arming_asks_for_control_and_arms_only_when_12v_auto_is_on_with_the_acu_latched():
    h = ready()
    assert h.vehicle.request_arm(True).ok
    h.run(1.0)
    assert h.out.want_control and not h.out.armed and h.out.scenario_state == ScenarioState.WAITING
    assert h.dbw.sources["NCU"] == CommandSource.ACU
    h.operator_auto = True
    h.run(0.04)
    assert h.out.armed and h.out.scenario_state == ScenarioState.EXECUTING
    assert ArmedChanged(True) in h.events


def test_a_failsafe_while_waiting_for_12v_auto_shows_fault_not_waiting():
    h = ready()
    assert h.vehicle.request_arm(True).ok
    h.run(1.0)
    assert h.out.scenario_state == ScenarioState.WAITING
    h.dbw.units["NCU"] = UnitState.ER   # a DbW failure before the operator engaged 12 V Auto
    h.run(0.1)
    assert h.out.want_control and not h.dbw.auto_12v and h.out.failsafe
    assert h.out.scenario_state == ScenarioState.FAULT


def test_prearm_failures_name_each_reason_and_refuse_arming():
    h = ready()
    h.dbw.units["NCU"] = UnitState.NC
    h.dbw.units["TCU"] = UnitState.ER
    h.dbw.sources = {"NCU": CommandSource.RCU, "TCU": CommandSource.RCU}
    failures = h.vehicle.prearm_failures()
    assert "PreArm: DbW NCU NC" in failures and "PreArm: DbW TCU ER" in failures
    assert "PreArm: NCU commanded by RCU" in failures
    result = h.vehicle.request_arm(True)
    assert result.code == "FAILED" and result.reason.startswith("PreArm:")
    assert any(e.text == "PreArm: DbW NCU NC" for e in h.vehicle.drain_events() if isinstance(e, StatusText))
    assert not h.vehicle.last_output.want_control


def test_prearm_requires_a_trusted_navigation_state():
    h = ready()
    assert h.vehicle.prearm_failures() == []
    h.nav_available = False
    h.run(1.0)
    assert "PreArm: navigation state not trusted" in h.vehicle.prearm_failures()
    assert h.vehicle.request_arm(True).code == "FAILED"


def test_clearing_the_mission_in_auto_holds():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    assert h.vehicle.request_mode(AUTO).ok
    assert h.vehicle.set_mission(0, []).ok
    assert h.vehicle.mode == HOLD and h.vehicle.mission_state == 1


def test_force_arm_skips_prearm_checks_but_not_the_interlock():
    h = ready()
    h.dbw.units["UCU"] = UnitState.ER
    assert h.vehicle.request_arm(True).code == "FAILED"
    assert h.vehicle.request_arm(True, force=True).ok
    h.run(0.5)
    assert not h.out.armed                # no 12 V Auto yet
    h.operator_auto = True
    h.run(0.1)
    assert h.out.armed


def test_arming_is_refused_in_rtl():
    h = ready()
    h.vehicle.request_mode(RTL)
    result = h.vehicle.request_arm(True)
    assert result.code == "FAILED" and "RTL" in result.reason


@pytest.mark.slow
def test_waiting_for_12v_auto_times_out_after_30_s():
    h = ready()
    h.vehicle.request_arm(True, t=h.t)
    h.run(29.0)
    assert h.out.want_control
    h.run(2.0)
    assert not h.out.want_control and "Arming timed out: 12 V Auto not engaged" in h.texts()


def test_not_armed_means_zero_throttle_and_centred_steering():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(AUTO)
    h.vehicle.request_arm(True)
    h.run(3.0)
    assert not h.out.armed
    assert h.out.command.throttle_pct == 0.0 and h.out.command.steering_deg == 0.0
    assert h.out.mission_state == 2      # NOT_STARTED until armed


# --- takeover, disarm and failures -------------------------------------------------------------
@pytest.mark.slow
def test_operator_takeover_mid_mission_is_manual_at_once_and_the_mission_resumes_there():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(AUTO)
    h.arm()
    assert h.run(200.0, until=lambda h: 4 in h.reached())
    seq = h.out.mission_seq
    assert seq == 6
    h.operator_auto = False               # pedal released
    h.tick()
    h.tick()
    assert not h.out.armed and h.out.mode == MANUAL and not h.out.want_control
    assert h.out.mission_state == 4 and h.out.mission_seq == seq
    assert h.out.command.throttle_pct == 0.0
    assert any("takeover" in text for text in h.texts())
    h.run(5.0)
    assert h.vehicle.request_mode(AUTO).ok
    h.arm()
    assert h.run(200.0, until=lambda h: h.out.mission_state == 5)
    assert h.reached() == [1, 2, 3, 4, 5, 6, 7, 8]   # DO items too, as ArduPilot reports them


def test_a_unit_error_while_armed_cuts_throttle_and_holds():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(AUTO)
    h.arm()
    h.run(15.0)
    assert h.out.command.throttle_pct > 10.0
    h.dbw.units["TCU"] = UnitState.ER
    h.tick()
    assert h.out.command.throttle_pct == 0.0 and h.out.mode == HOLD and h.out.failsafe
    assert "Failsafe: DbW failure: TCU ER" in h.texts()
    h.dbw.units["TCU"] = UnitState.OK
    h.tick()
    assert not h.out.failsafe and "Failsafe cleared: DBW" in h.texts()


def test_mavlink_disarm_with_12v_auto_on_keeps_sending_zero_commands():
    h = ready()
    h.vehicle.request_mode(LOITER)
    h.arm()
    h.vehicle.goto(*FRAME.to_geodetic(200.0, 80.0))
    h.run(10.0)
    assert h.out.command.throttle_pct > 0.0
    assert h.vehicle.request_arm(False).ok
    h.run(0.5)
    assert not h.out.armed and h.out.want_control and h.dbw.auto_12v
    assert h.out.command.throttle_pct == 0.0 and h.out.command.steering_deg == 0.0
    assert h.out.scenario_state == ScenarioState.FINISHED
    h.operator_auto = False
    h.run(0.1)
    assert not h.out.want_control and h.out.scenario_state == ScenarioState.STOPPED


def test_navigation_loss_in_auto_holds_and_recovers_the_report():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(AUTO)
    h.arm()
    h.run(10.0)
    h.nav_available = False
    h.run(1.0)
    assert h.out.mode == HOLD and h.out.failsafe and h.out.command.throttle_pct == 0.0
    h.nav_available = True
    h.run(0.1)
    assert not h.out.failsafe and "Failsafe cleared: EKF" in h.texts()


# --- the OCU's panel ---------------------------------------------------------------------------
@pytest.mark.slow
def test_ocu_start_scenario_arms_and_starts_the_loaded_mission():
    h = ready()
    h.vehicle.set_mission(0, square_mission(100.0))
    h.dbw.start_requested = 7
    h.run(0.5)
    assert h.dbw.start_requested is None            # consumed
    assert h.out.mode == AUTO and h.out.want_control and h.out.scenario_state == ScenarioState.WAITING
    h.operator_auto = True
    assert h.run(150.0, until=lambda h: h.out.mission_state == 5)
    assert h.reached() == [1, 2, 3, 4, 5, 6, 7, 8]   # DO items too, as ArduPilot reports them and h.out.mode == HOLD
    assert h.out.scenario_state == ScenarioState.FINISHED


def test_ocu_start_of_another_scenario_is_refused_with_a_notification():
    h = ready()
    h.dbw.start_requested = 3
    h.run(0.1)
    assert not h.out.want_control and any("scenario 3" in text for text in h.texts())


def test_ocu_start_without_a_mission_is_refused():
    h = ready()
    h.dbw.start_requested = 7
    h.run(0.1)
    assert not h.out.want_control and any(text.startswith("COULD NOT START") for text in h.texts())


# --- missions on the water ----------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("law", [0, 1, 2])
def test_every_guidance_law_sails_the_square_and_holds_at_the_end(law):
    params = ParamStore()
    params.set("MARV_GUIDANCE", law, persist=False)
    h = ready(params)
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(AUTO)
    h.arm()
    assert h.run(200.0, until=lambda h: h.out.mission_state == 5)
    assert h.reached() == [1, 2, 3, 4, 5, 6, 7, 8]   # DO items too, as ArduPilot reports them
    assert h.out.mode == HOLD and "Mission complete: HOLD" in h.texts()
    assert math.hypot(*h.pos) < 25.0


@pytest.mark.slow
def test_guidance_law_can_be_changed_mid_mission():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(AUTO)
    h.arm()
    h.run(40.0)
    h.params.set("MARV_GUIDANCE", 0, persist=False)
    h.run(30.0)
    h.params.set("MARV_GUIDANCE", 2, persist=False)
    assert h.run(200.0, until=lambda h: h.out.mission_state == 5)
    assert h.reached() == [1, 2, 3, 4, 5, 6, 7, 8]   # DO items too, as ArduPilot reports them


@pytest.mark.slow
def test_mission_end_can_loiter_instead_of_holding():
    params = ParamStore()
    params.set("MIS_DONE_BEHAVE", 1, persist=False)
    h = ready(params)
    h.vehicle.set_mission(0, square_mission(100.0))
    h.vehicle.request_mode(AUTO)
    h.arm()
    assert h.run(200.0, until=lambda h: h.out.mission_state == 5)
    assert h.out.mode == LOITER


def test_do_set_home_in_a_mission_moves_home():
    h = ready()
    lat, lon = FRAME.to_geodetic(30.0, 40.0)
    items = [home_item(*HOME), MissionItem(1, DO_SET_HOME, 6, x=round(lat * 1e7), y=round(lon * 1e7)),
             waypoint(2, *FRAME.to_geodetic(100.0, 0.0))]
    h.vehicle.set_mission(0, items)
    h.vehicle.request_mode(AUTO)
    h.arm()
    h.run(1.0)
    assert h.vehicle.plan.home[:2] == pytest.approx((lat, lon), abs=1e-7)


@pytest.mark.slow
def test_start_mission_from_an_item_switches_to_auto_there():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    h.vehicle.request_mode(HOLD)
    h.arm()
    assert h.vehicle.start_mission(first=5).ok
    assert h.vehicle.mode == AUTO
    assert h.run(200.0, until=lambda h: h.out.mission_state == 5)
    assert h.reached() == [5, 6, 7, 8]


def test_set_mission_current_refuses_items_outside_the_mission():
    h = ready()
    h.vehicle.set_mission(0, square_mission())
    assert h.vehicle.set_mission_current(3).ok and h.vehicle.mission_seq == 3
    assert h.vehicle.set_mission_current(0).code == "DENIED"
    assert h.vehicle.set_mission_current(42).code == "DENIED"


# --- GUIDED, RTL, LOITER ------------------------------------------------------------------------
@pytest.mark.slow
def test_guided_goto_reaches_the_point_and_stays_near_it():
    h = ready()
    h.vehicle.request_mode(HOLD)
    h.arm()
    target = (120.0, -90.0)
    assert h.vehicle.goto(*FRAME.to_geodetic(*target), speed=5.0).ok
    assert h.vehicle.mode == GUIDED
    assert h.run(90.0, until=lambda h: math.dist(h.pos, target) < h.params["WP_RADIUS"])
    h.run(60.0)
    assert math.dist(h.pos, target) < h.params["LOIT_RADIUS"] + 5.0
    assert "Reached destination" in h.texts()


def test_guided_goto_is_refused_for_invalid_targets():
    h = ready()
    for lat, lon in ((math.nan, 11.0), (91.0, 11.0), (57.0, 181.0)):
        assert h.vehicle.goto(lat, lon).code == "DENIED"
    assert h.vehicle.goto(*HOME, speed=math.inf).code == "DENIED"


@pytest.mark.slow
def test_rtl_returns_home_then_keeps_station_there_in_rtl():
    h = ready()
    h.vehicle.request_mode(HOLD)
    h.arm()
    h.vehicle.goto(*FRAME.to_geodetic(200.0, 100.0), speed=6.0)
    h.run(35.0)
    assert math.hypot(*h.pos) > 150.0
    assert h.vehicle.request_mode(RTL).ok
    assert h.run(120.0, until=lambda h: "Reached destination" in h.texts())
    assert math.hypot(*h.pos) < h.params["WP_RADIUS"] + 5.0
    h.run(60.0)
    assert h.out.mode == RTL and math.hypot(*h.pos) < h.params["LOIT_RADIUS"] + 5.0


@pytest.mark.slow
def test_rtl_goes_to_the_nearest_rally_point():
    h = ready()
    rally = (150.0, 150.0)
    lat, lon = FRAME.to_geodetic(*rally)
    h.vehicle.set_mission(2, [MissionItem(0, 5100, 6, x=round(lat * 1e7), y=round(lon * 1e7), mission_type=2)])
    h.vehicle.request_mode(HOLD)
    h.arm()
    h.vehicle.goto(*FRAME.to_geodetic(200.0, 100.0), speed=6.0)
    h.run(35.0)
    h.vehicle.request_mode(RTL)
    assert h.run(120.0, until=lambda h: "Reached destination" in h.texts())
    assert math.dist(h.pos, rally) < h.params["WP_RADIUS"] + 5.0


@pytest.mark.slow
def test_loiter_keeps_the_boat_near_the_point_against_a_current():
    from sitl.environment import Environment
    h = ready(environment=Environment(current=(0.4, 90.0)))   # 0.4 m/s setting east
    h.vehicle.request_mode(LOITER)
    h.arm()
    worst, throttled = 0.0, 0
    for _ in range(int(240 / DT)):
        h.tick()
        worst = max(worst, math.hypot(*h.pos))
        throttled += h.out.command.throttle_pct > 0
    assert worst < h.params["LOIT_RADIUS"] + 8.0
    assert throttled > 0                       # it had to re-approach
    assert h.out.mode == LOITER


# --- bad input ------------------------------------------------------------------------------------
def test_bad_requests_get_a_reason_and_never_crash():
    h = ready()
    assert h.vehicle.set_speed(math.nan).code == "DENIED"
    assert h.vehicle.set_speed(-2.0).code == "DENIED"
    assert h.vehicle.set_home(95.0, 0.0).code == "DENIED"
    assert h.vehicle.set_mission(7, []).code == "UNSUPPORTED"
    bad = [home_item(*HOME), waypoint(5, *FRAME.to_geodetic(10.0, 10.0))]
    assert h.vehicle.set_mission(0, bad).code == "FAILED"
    assert h.vehicle.start_mission().code == "DENIED"


def test_a_non_finite_navigation_state_is_not_trusted_and_gives_zero_commands():
    h = ready()
    h.vehicle.request_mode(HOLD)
    h.arm()
    nan_nav = NavState(h.t, math.nan, 0.0, math.nan, math.nan, 0.0, math.nan, 57.7, 11.65)
    out = h.vehicle.step(h.t + DT, nan_nav, h.dbw)
    assert out.command.throttle_pct == 0.0 and not h.vehicle.position_ok
    assert h.vehicle.request_mode(GUIDED).code == "FAILED"


def test_mode_changes_are_reported_as_events():
    h = ready()
    h.vehicle.request_mode(HOLD)
    assert ModeChanged(HOLD) in h.vehicle.drain_events()


@pytest.mark.slow
def test_rtl_arriving_at_speed_brakes_with_the_reverse_bucket():
    from pathlib import Path

    from marv_autopilot.files.modelfile import load_model
    h = ready()
    bucket = load_model(Path(__file__).resolve().parents[1] / "params" / "marv_fitted.yaml")
    h.sim = VesselSim(bucket, 0.01)
    h.vehicle.request_mode(HOLD)
    h.arm()
    h.vehicle.goto(*FRAME.to_geodetic(150.0, 0.0), speed=6.0)
    h.run(30.0)
    h.vehicle.request_mode(RTL)
    assert h.run(120.0, until=lambda h: h.vehicle.modes[RTL].arrived)
    braked = h.run(10.0, until=lambda h: h.out.command.reverse_pct > 0)
    assert braked and h.out.command.throttle_pct == 0.0
    assert h.out.command.reverse_pct == h.params["MARV_REV_MAX"]


# --- SMART_RTL -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_smart_rtl_retraces_the_path_sailed_not_the_straight_line_home():
    h = ready()
    h.vehicle.request_mode(HOLD)
    h.arm()
    for corner in ((0.0, 150.0), (150.0, 150.0)):        # an L: the straight way home cuts the corner
        h.vehicle.goto(*FRAME.to_geodetic(*corner), speed=6.0)
        assert h.run(60.0, until=lambda h: math.dist(h.pos, corner) < h.params["WP_RADIUS"])
    assert h.vehicle.request_mode(ModeNumber.SMART_RTL).ok
    inside_the_l = 0
    arrived = False
    for _ in range(int(150.0 / DT)):
        h.tick()
        inside_the_l += h.pos[0] > 40.0 and h.pos[1] < 110.0   # where the straight line would go
        if h.vehicle.modes[ModeNumber.SMART_RTL].arrived:
            arrived = True
            break
    assert arrived and math.hypot(*h.pos) < h.params["WP_RADIUS"] + 5.0
    assert inside_the_l == 0
    assert h.out.mode == ModeNumber.SMART_RTL


def test_smart_rtl_is_refused_without_a_path():
    params = ParamStore()
    params.set("SRTL_POINTS", 0, persist=False)
    h = ready(params)
    result = h.vehicle.request_mode(ModeNumber.SMART_RTL)
    assert result.code == "FAILED" and "no path" in result.reason


def test_nav_controller_distance_is_measured_from_where_the_boat_is_now_not_the_last_steering_tick():
    h = ready()
    h.arm()
    target = (100.0, 0.0)
    assert h.vehicle.goto(*FRAME.to_geodetic(*target), t=h.t).ok
    assert h.run(120.0, until=lambda h: h.vehicle.modes[GUIDED].arrived)
    h.run(20.0)   # coasting inside LOIT_RADIUS: no guidance runs
    last_steered = h.vehicle._steered.wp_dist
    now = math.dist(h.vehicle.position, target)
    assert abs(now - last_steered) > 2.0   # the boat has moved on since the guidance last ran
    assert h.vehicle.nav_status.wp_dist == pytest.approx(now, abs=0.01)
