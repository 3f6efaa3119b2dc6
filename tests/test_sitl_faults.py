"""Fault injection in lockstep SITL: every failsafe triggers, acts and recovers as specified.

Each test is a short scenario on the full stack (simulated hull, DbW units on the virtual CAN
bus, the INS byte stream, the estimator, the vehicle, the CAN bridge and, where a client is
needed, MAVLink over UDP). Faults come in as they would on the boat: a unit going silent, the
operator releasing the pedal, the INS degrading, a GCS that stops sending, a control loop that
does not run. The vehicle's events are read as they flow to the edges (a tap on the real
``drain_events``), so the stack still sends every one of them.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.core.events import ItemReached, StatusText
from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.mission.items import (FENCE_POLYGON_INCLUSION, FRAME_GLOBAL_INT, MissionItem, MissionType, home_item,
                                    waypoint)
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.types import NavSource
from sitl.dbw import UnitMode
from sitl.ins import Fault
from sitl.operator import parse_event
from tests.support import free_udp_port

MANUAL, HOLD, LOITER, AUTO, RTL, GUIDED = (
    ModeNumber.MANUAL, ModeNumber.HOLD, ModeNumber.LOITER, ModeNumber.AUTO, ModeNumber.RTL, ModeNumber.GUIDED)
MAV_STATE_CRITICAL = 5
PREARM_CHECK = 1 << 28   # SYS_STATUS health bit: pre-arm checks pass

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]


class Scenario:
    """A lockstep SITL run with a record of every control tick and every vehicle event."""

    def __init__(self, **options) -> None:
        options.setdefault("auto", True)
        self.sitl = Sitl(SitlOptions(speedup=0, **options))
        self.vehicle = self.sitl.vehicle
        self.events: list[tuple[float, object]] = []
        self.ticks: list[tuple[float, object]] = []        # (t, VehicleOutput) per control tick
        drain = self.vehicle.drain_events

        def tap() -> list:
            events = drain()
            self.events += [(self.sitl.t, e) for e in events]
            return events

        self.vehicle.drain_events = tap

    @property
    def t(self) -> float:
        return self.sitl.t

    @property
    def out(self):
        return self.sitl.output

    def step(self) -> None:
        before = self.sitl.output
        self.sitl.step()
        if self.sitl.output is not before:
            self.ticks.append((self.t, self.sitl.output))

    def run_to(self, t: float, each=None) -> None:
        while self.t < t - 1e-9:
            self.step()
            if each is not None:
                each(self)

    def run_until(self, predicate, limit_s: float, each=None) -> bool:
        end = self.t + limit_s
        while self.t < end - 1e-9:
            self.step()
            if each is not None:
                each(self)
            if predicate(self):
                return True
        return False

    def inject(self, entry: str) -> None:
        """An operator action or unit fault (``takeover@12s``) added while running."""
        self.sitl.dbw.script.append(parse_event(entry))
        self.sitl.dbw.script.sort(key=lambda e: e.t)

    def texts(self, since: float = 0.0) -> list[str]:
        return [e.text for t, e in self.events if isinstance(e, StatusText) and t >= since]

    def text_time(self, text: str) -> float:
        for t, e in self.events:
            if isinstance(e, StatusText) and e.text.startswith(text):
                return t
        raise AssertionError(f"no STATUSTEXT {text!r} in {self.texts()}")

    def outputs(self, start: float, end: float = math.inf) -> list:
        return [o for t, o in self.ticks if start <= t <= end]

    def close(self) -> None:
        self.sitl.close()


@pytest.fixture
def scenario():
    made: list[Scenario] = []

    def make(**options) -> Scenario:
        s = Scenario(**options)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def ahead(s: Scenario, along: float, right: float = 0.0) -> tuple[float, float]:
    """lat, lon of a point ``along`` m ahead of the start and ``right`` m to starboard of it."""
    psi = s.sitl.vessel.eta[2]
    n = along * math.cos(psi) - right * math.sin(psi)
    e = along * math.sin(psi) + right * math.cos(psi)
    return s.vehicle.plan.frame.to_geodetic(n, e)


def turn_course(s: Scenario) -> list[MissionItem]:
    """Straight 150 m, then 90 degrees to starboard for 150 m."""
    return [home_item(*s.sitl.start_geo), waypoint(1, *ahead(s, 150.0)), waypoint(2, *ahead(s, 150.0, 150.0))]


def armed_in_auto(s: Scenario, by: float = 6.0) -> None:
    assert s.run_until(lambda s: s.out is not None and s.out.armed and s.out.mode == AUTO, by)


# --- a DbW unit going silent ---------------------------------------------------------------------
def test_a_unit_going_silent_mid_mission_cuts_throttle_holds_and_reports(scenario):
    s = scenario(duration=40, operator=["ncu:silent@15s", "ncu:ok@30s"])
    s.run_to(14.0)
    assert s.out.armed and s.out.mode == AUTO and s.out.command.throttle_pct > 5.0 and not s.out.failsafe
    assert s.run_until(lambda s: s.out.failsafe, 5.0)
    entered = s.text_time("Failsafe: DbW failure: NCU NC")
    assert s.out.mode == HOLD and s.out.command.throttle_pct == 0.0 and s.vehicle.failsafes_active == {"DBW"}
    s.run_to(29.0)
    # the PDU drops 12 V Auto over the silent NCU: manual, and the failsafe stays reported
    assert s.out.mode == MANUAL and not s.out.want_control and s.out.failsafe
    assert "PDU after DbW failure: 12 V Auto off, MANUAL" in s.texts()
    assert all(o.command.throttle_pct == 0.0 for o in s.outputs(entered))
    assert s.sitl.dbw.throttle_pct == 0.0
    s.run_to(32.0)
    assert not s.out.failsafe and "Failsafe cleared: DBW" in s.texts(30.0)
    assert s.out.mode == MANUAL and not s.out.armed          # recovery changes no mode, arms nothing


# --- operator takeover in every mode ---------------------------------------------------------------
@pytest.mark.parametrize("mode", [MANUAL, HOLD, AUTO, GUIDED, RTL, LOITER])
def test_operator_takeover_wins_in_every_mode_and_no_failsafe_fights_it(scenario, mode):
    s = scenario(duration=32, params={"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2.0},
                 operator=["takeover@24s", "ncu:silent@25s"])

    def gcs_until_takeover(s: Scenario) -> None:   # then the GCS is lost too: nothing may act on it
        if s.t < 24.0:
            s.vehicle.gcs_heartbeat(s.t, 255)

    armed_in_auto(s)
    s.run_to(18.0, each=gcs_until_takeover)
    result = s.vehicle.goto(*ahead(s, 400.0, 200.0)) if mode == GUIDED else s.vehicle.request_mode(mode)
    assert result.ok, result
    s.run_to(23.9, each=gcs_until_takeover)
    assert s.out.mode == mode and s.out.armed and not s.out.failsafe
    s.run_to(32.0)
    assert "GCS" in s.vehicle.failsafes_active                            # reported, not acted on
    took_over = s.text_time("Operator takeover: 12 V Auto off, MANUAL")
    assert 24.0 <= took_over < 24.6
    after = s.outputs(took_over)
    assert all(o.mode == MANUAL and not o.armed and not o.want_control for o in after)
    assert all(o.command.throttle_pct == 0.0 for o in after)
    assert not any(t.startswith("Failsafe: DbW") for t in s.texts())     # the NCU died after the takeover
    assert s.sitl.dbw.tcu.mode != UnitMode.ERROR and s.sitl.dbw.pdu.mode != UnitMode.ERROR


# --- INS degradation during a turn -----------------------------------------------------------------
def degrade_in_turn(s: Scenario, seconds: float) -> float:
    """Fly to the first waypoint, then degrade the INS as the boat turns onto the second leg."""
    assert s.vehicle.set_mission(MissionType.MISSION, turn_course(s)).ok
    armed_in_auto(s)
    assert s.run_until(lambda s: any(isinstance(e, ItemReached) and e.seq == 1 for _t, e in s.events), 60.0)
    start = s.t
    s.sitl.ins.add_fault(Fault("degrade", start, seconds))
    return start


def test_ins_degradation_in_a_turn_is_carried_by_the_fallback_without_a_failsafe(scenario):
    s = scenario(duration=120)
    leg1 = s.sitl.vessel.eta[2]
    start = degrade_in_turn(s, 12.0)
    turned = [math.degrees(wrap_pi(s.vehicle.nav.psi - leg1))]
    s.run_to(start + 11.5, each=lambda s: turned.append(math.degrees(wrap_pi(s.vehicle.nav.psi - leg1))))
    during = s.outputs(start + 0.5, start + 11.5)
    assert all(o.mode == AUTO and o.armed and not o.failsafe for o in during)
    assert s.vehicle.nav.source == NavSource.EKF and s.vehicle.nav.trusted
    assert turned[0] < 60.0 and max(turned) > 85.0 and 70.0 < turned[-1] < 110.0   # it turned onto leg 2
    assert max(o.command.throttle_pct for o in during) > 5.0
    assert not any(t.startswith("Failsafe") for t in s.texts())


@pytest.mark.parametrize("action", [1, 2])
def test_ins_degradation_with_an_untrusted_fallback_takes_fs_ekf_action(scenario, action):
    s = scenario(duration=120, params={"EST_EKF_POS_MAX": 2.0, "FS_EKF_ACTION": action})
    start = degrade_in_turn(s, 12.0)
    assert s.run_until(lambda s: s.out.failsafe, 11.0)
    assert s.vehicle.failsafes_active == {"EKF"} and "Failsafe: Navigation lost" in s.texts(start)
    assert s.out.mode == HOLD and s.out.command.throttle_pct == 0.0
    assert s.out.armed is (action == 1)
    s.run_to(start + 16.0)
    assert not s.out.failsafe and "Failsafe cleared: EKF" in s.texts(start)
    assert s.out.mode == HOLD                                              # stays in the failsafe mode


# --- GCS loss over a real MAVLink link -------------------------------------------------------------
class Station:
    """A pymavlink peer sending HEARTBEATs of the given type and collecting what the vehicle sends."""

    def __init__(self, port: int, sysid: int, mav_type: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=190)
        self.mav_type = mav_type
        self.received: list = []

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(self.mav_type, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def drain(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            self.received.append(msg)

    def close(self) -> None:
        self.conn.close()


def deliver(s: Scenario, stations: list[Station]) -> None:
    """Lockstep with a socket: let loopback packets land before the next poll."""
    time.sleep(0.0005)
    for station in stations:
        station.drain()


@pytest.mark.parametrize("enabled", [1, 0])
def test_gcs_loss_counts_only_the_configured_gcs_and_holds_when_enabled(scenario, enabled):
    port = free_udp_port()
    s = scenario(duration=60, mavlink=[f"udpin:127.0.0.1:{port}"],
                 params={"FS_GCS_ENABLE": enabled, "FS_GCS_TIMEOUT": 3.0})
    gcs = Station(port, 255, mavutil.mavlink.MAV_TYPE_GCS)
    companion = Station(port, 1, mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
    other_gcs = Station(port, 250, mavutil.mavlink.MAV_TYPE_GCS)    # e.g. a second MAVProxy: not SYSID_MYGCS
    stations = [gcs, companion, other_gcs]
    gcs_on = {"value": True}
    next_beat = {"t": 0.0}

    def beat(s: Scenario) -> None:
        if s.t >= next_beat["t"]:
            next_beat["t"] += 1.0
            for station in stations:
                if station is not gcs or gcs_on["value"]:
                    station.heartbeat()
            deliver(s, stations)

    try:
        s.run_to(12.0, each=beat)
        assert s.out.armed and s.out.mode == AUTO and not s.out.failsafe
        gcs_on["value"] = False                                  # the GCS stops; the others go on
        lost = s.run_until(lambda s: s.out.failsafe, 8.0, each=beat)
        if not enabled:
            assert not lost and s.out.mode == AUTO and s.out.armed
            assert not any(t.startswith("Failsafe") for t in s.texts())
            return
        assert lost and 14.9 <= s.t <= 16.5 and s.vehicle.failsafes_active == {"GCS"}
        assert s.out.mode == HOLD and s.out.command.throttle_pct == 0.0
        s.run_to(s.t + 2.0, each=beat)
        statuses = [m for m in gcs.received if m.get_type() == "STATUSTEXT"]
        assert any(m.text.startswith("Failsafe: GCS lost") for m in statuses)
        assert [m for m in gcs.received if m.get_type() == "HEARTBEAT"][-1].system_status == MAV_STATE_CRITICAL
        gcs_on["value"] = True
        assert s.run_until(lambda s: not s.out.failsafe, 3.0, each=beat)
        assert "Failsafe cleared: GCS" in s.texts() and s.out.mode == HOLD
    finally:
        for station in stations:
            station.close()


# --- geofence ----------------------------------------------------------------------------------------
def fence_around_start(s: Scenario, depth: float) -> list[MissionItem]:
    """An inclusion rectangle from 50 m behind the start to ``depth`` m ahead, 100 m either side."""
    corners = [ahead(s, -50.0, -100.0), ahead(s, -50.0, 100.0), ahead(s, depth, 100.0), ahead(s, depth, -100.0)]
    return [MissionItem(i, FENCE_POLYGON_INCLUSION, FRAME_GLOBAL_INT, 4.0, x=round(lat * 1e7), y=round(lon * 1e7),
                        mission_type=MissionType.FENCE) for i, (lat, lon) in enumerate(corners)]


@pytest.mark.parametrize("action,mode", [(2, HOLD), (1, RTL)])
def test_a_fence_breach_takes_fence_action_and_clears_back_inside(scenario, action, mode):
    s = scenario(duration=150, params={"FENCE_ENABLE": 1, "FENCE_ACTION": action})
    assert s.vehicle.set_mission(MissionType.FENCE, fence_around_start(s, 120.0)).ok
    armed_in_auto(s)
    assert s.run_until(lambda s: s.out.failsafe, 60.0)
    assert s.vehicle.failsafes_active == {"FENCE"} and s.out.mode == mode
    assert "Failsafe: fence breach: within 5 m of inclusion polygon 1" in s.texts()
    n, e = s.vehicle.position
    assert 100.0 < math.hypot(n, e) < 125.0
    if mode == HOLD:
        assert s.out.command.throttle_pct == 0.0
        assert s.vehicle.request_mode(RTL).ok                 # the user brings it back
    assert s.run_until(lambda s: not s.out.failsafe, 60.0)
    assert "Failsafe cleared: FENCE" in s.texts() and s.out.mode == RTL


def test_a_fence_enabled_over_mavlink_that_excludes_the_boat_blocks_arming(scenario):
    port = free_udp_port()
    s = scenario(duration=10, mavlink=[f"udpin:127.0.0.1:{port}"])
    far = [MissionItem(i, FENCE_POLYGON_INCLUSION, FRAME_GLOBAL_INT, 3.0, x=round(lat * 1e7), y=round(lon * 1e7),
                       mission_type=MissionType.FENCE)
           for i, (lat, lon) in enumerate([ahead(s, 300.0), ahead(s, 400.0, 50.0), ahead(s, 400.0, -50.0)])]
    assert s.vehicle.set_mission(MissionType.FENCE, far).ok
    gcs = Station(port, 255, mavutil.mavlink.MAV_TYPE_GCS)
    try:
        gcs.heartbeat()
        s.run_to(1.5, each=lambda s: deliver(s, [gcs]))
        before = [m for m in gcs.received if m.get_type() == "SYS_STATUS"]
        assert before and all(m.onboard_control_sensors_health & PREARM_CHECK for m in before)   # fence off
        gcs.conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_FENCE_ENABLE, 0, 1, 0, 0, 0, 0, 0, 0)
        s.run_to(6.0, each=lambda s: deliver(s, [gcs]))       # the OCU's start at 2 s tries to arm
        acks = [m for m in gcs.received if m.get_type() == "COMMAND_ACK"
                and m.command == mavutil.mavlink.MAV_CMD_DO_FENCE_ENABLE]
        assert acks and acks[0].result == mavutil.mavlink.MAV_RESULT_ACCEPTED and s.sitl.params["FENCE_ENABLE"] == 1
        assert not s.out.armed and not s.out.want_control
        texts = [m.text for m in gcs.received if m.get_type() == "STATUSTEXT"]
        assert "PreArm: fence: outside inclusion polygon 1" in texts
        status = [m for m in gcs.received if m.get_type() == "SYS_STATUS"][-1]
        assert not status.onboard_control_sensors_health & PREARM_CHECK
    finally:
        gcs.close()


# --- a stalled control step ----------------------------------------------------------------------------
def test_a_stalled_step_cuts_throttle_before_the_pdu_timeout_and_resumes(scenario):
    s = scenario(duration=40)
    armed_in_auto(s)
    s.run_to(20.0)
    assert s.out.command.throttle_pct > 5.0
    tcu = s.sitl.dbw.tcu
    stack = s.sitl.stack
    control = stack.control

    def stalled(t: float):
        return s.sitl.output            # the loop does not run: nothing is computed or sent

    stack.control = stalled
    s.run_to(20.25)
    stack.control = control
    assert tcu.mode == UnitMode.RUNNING                      # 250 ms: the units have not timed out
    last_command_t = tcu.latch.last_t                        # the last command before the stall
    assert tcu.command[0] > 5.0
    s.run_until(lambda s: tcu.latch.last_t > last_command_t, 0.1)
    assert tcu.latch.last_t - last_command_t < 0.3
    assert tcu.command[0] == 0.0                             # the first command after the gap
    assert s.out.failsafe and s.vehicle.failsafes_active == {"LOOP"}
    assert any(t.startswith("Failsafe: control loop stalled 2") for t in s.texts())
    s.run_to(s.t + 0.5)
    assert all(o.command.throttle_pct == 0.0 for o in s.outputs(20.25))
    assert s.run_until(lambda s: not s.out.failsafe, 1.5)
    assert "Failsafe cleared: LOOP" in s.texts() and s.out.mode == AUTO and s.out.armed
    s.run_to(s.t + 3.0)
    assert s.out.command.throttle_pct > 5.0                  # the mission carries on
    for unit in (s.sitl.dbw.pdu, s.sitl.dbw.ncu, tcu):
        assert unit.mode == UnitMode.RUNNING
