"""Identity and telemetry: the ArduPilot Rover boat profile and the streamed state, without sockets."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import pytest

from marv_autopilot.core.mission.items import FENCE_CIRCLE_INCLUSION, MissionItem, home_item, waypoint
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.types import ActuatorCommand, DbwStatus, NavState, PduPower, UnitState
from mavlink import heartbeat as hb
from mavlink.core import statustext
from mavlink.dialect import mav
from mavlink.telemetry import AHRS, GEOFENCE, GPS, MOTORS, PREARM, RC, Telemetry
from tests.support.mavlink_harness import HOME, healthy_dbw, stepped_vehicle

pytestmark = pytest.mark.timeout(10)
F = mav


@pytest.mark.parametrize("mode,armed,expected", [
    (ModeNumber.MANUAL, False, F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED),
    (ModeNumber.HOLD, True, F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_SAFETY_ARMED),
    (ModeNumber.AUTO, True,
     F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_GUIDED_ENABLED | F.MAV_MODE_FLAG_SAFETY_ARMED),
    (ModeNumber.RTL, False, F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_GUIDED_ENABLED),
    (ModeNumber.LOITER, False, F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_GUIDED_ENABLED),
    (ModeNumber.GUIDED, False, F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_GUIDED_ENABLED),
    (ModeNumber.INITIALISING, True, F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED),
])
def test_base_mode_flags_follow_ardupilot_rover(mode, armed, expected):
    assert hb.base_mode(mode, armed) == expected


def test_system_status_is_critical_under_failsafe_calibrating_initialising_standby_in_hold():
    assert hb.system_status(ModeNumber.AUTO, True) == F.MAV_STATE_CRITICAL
    assert hb.system_status(ModeNumber.INITIALISING, False) == F.MAV_STATE_CALIBRATING
    assert hb.system_status(ModeNumber.HOLD, False) == F.MAV_STATE_STANDBY
    assert hb.system_status(ModeNumber.AUTO, False) == F.MAV_STATE_ACTIVE


def test_heartbeat_says_surface_boat_ardupilot_with_the_rover_mode_number():
    msg = hb.heartbeat(ModeNumber.GUIDED, True, False)
    assert (msg.type, msg.autopilot, msg.custom_mode, msg.mavlink_version) == (11, 3, 15, 3)


def test_autopilot_version_claims_only_what_is_implemented_and_names_marv():
    msg = hb.autopilot_version(hb.Identity(git_hash="feedc0de12345678"))
    caps = msg.capabilities
    for bit in (F.MAV_PROTOCOL_CAPABILITY_MISSION_INT, F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                F.MAV_PROTOCOL_CAPABILITY_MAVLINK2, F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
                F.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE, F.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY):
        assert caps & bit
    assert not caps & F.MAV_PROTOCOL_CAPABILITY_FTP            # the FTP service only says "not found"
    assert not caps & F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert msg.flight_sw_version >> 24 == 4 and msg.flight_sw_version & 0xFF == F.FIRMWARE_VERSION_TYPE_OFFICIAL
    assert (msg.vendor_id, msg.product_id) == (hb.MARV_VENDOR_ID, hb.MARV_PRODUCT_ID)
    assert bytes(msg.flight_custom_version) == b"feedc0de"
    assert "MARV Autopilot" in hb.Identity(git_hash="feedc0de").banner


def test_long_status_texts_are_chunked_with_one_id():
    parts = statustext("x" * 120, F.MAV_SEVERITY_WARNING)
    assert [len(p.text) for p in parts] == [50, 50, 20]
    assert len({p.id for p in parts}) == 1 and [p.chunk_seq for p in parts] == [0, 1, 2] and parts[0].id != 0


def run_streams(telemetry: Telemetry, seconds: float, dt: float = 0.02) -> Counter:
    """What one link (key None, the link of a request without a route) receives in ``seconds``."""
    telemetry.streams(None)
    counts: Counter = Counter()
    t = 0.0
    while t < seconds:
        for out in telemetry.tick(t):
            counts[out.msg.get_type()] += 1
        t += dt
    return counts


def test_default_rates_match_the_reference():
    vehicle = stepped_vehicle()
    counts = run_streams(Telemetry(vehicle, vehicle.params), 10.0)
    assert counts["GLOBAL_POSITION_INT"] == pytest.approx(50, abs=2)
    assert counts["ATTITUDE"] == pytest.approx(50, abs=2)
    assert counts["VFR_HUD"] == pytest.approx(20, abs=1) and counts["GPS_RAW_INT"] == pytest.approx(20, abs=1)
    for kind in ("SYS_STATUS", "MISSION_CURRENT", "BATTERY_STATUS", "SYSTEM_TIME", "EKF_STATUS_REPORT",
                 "SERVO_OUTPUT_RAW"):
        assert counts[kind] == pytest.approx(10, abs=1), kind
    assert counts["HOME_POSITION"] == pytest.approx(5, abs=1)
    assert counts["NAV_CONTROLLER_OUTPUT"] == 0            # only in autopilot modes


def test_request_data_stream_sets_a_group_and_stops_it():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    telemetry.request_data_stream(mav.MAVLink_request_data_stream_message(1, 1, F.MAV_DATA_STREAM_EXTENDED_STATUS, 4, 1))
    counts = run_streams(telemetry, 5.0)
    assert counts["SYS_STATUS"] == pytest.approx(20, abs=1) and counts["GPS_RAW_INT"] == pytest.approx(20, abs=1)
    telemetry.request_data_stream(mav.MAVLink_request_data_stream_message(1, 1, F.MAV_DATA_STREAM_ALL, 0, 0))
    assert run_streams(telemetry, 3.0).get("ATTITUDE", 0) == 0


def test_sys_status_health_follows_navigation_dbw_units_and_pre_arm_checks():
    vehicle = stepped_vehicle()
    vehicle.step(0.01, vehicle.nav, DbwStatus())                # no DbW unit heard yet
    present, enabled, health = Telemetry(vehicle, vehicle.params).sensors()
    assert present == enabled and present & (GPS | AHRS | MOTORS | RC | PREARM) == GPS | AHRS | MOTORS | RC | PREARM
    assert health & GPS and health & AHRS
    assert not health & MOTORS and not health & PREARM
    dbw = healthy_dbw(False)
    vehicle.step(0.02, vehicle.nav, dbw)
    _p, _e, health = Telemetry(vehicle, vehicle.params).sensors()
    assert health & MOTORS and health & RC and health & PREARM
    dbw.units["NCU"] = UnitState.ER
    vehicle.step(0.04, None, dbw)
    _p, _e, health = Telemetry(vehicle, vehicle.params).sensors()
    assert not health & (GPS | AHRS | MOTORS | PREARM)


def test_mission_current_reports_total_without_home_and_the_state():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    msg = telemetry.mission_current(0)
    assert (msg.total, msg.mission_state) == (65535, 1)
    vehicle.set_mission(0, [home_item(*HOME)] + [waypoint(i, HOME[0] + i * 1e-4, HOME[1]) for i in range(1, 6)])
    msg = telemetry.mission_current(0)
    assert (msg.seq, msg.total, msg.mission_state, msg.mission_mode) == (1, 5, 2, 0)


def test_position_attitude_and_hud_come_from_the_navigation_state():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    pos = telemetry.global_position_int(1.5)
    assert (pos.lat, pos.lon, pos.hdg, pos.time_boot_ms) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7), 2865, 1500)
    assert telemetry.attitude(0).yaw == pytest.approx(0.5)
    assert telemetry.vfr_hud(0).heading == 28
    assert telemetry.gps_raw_int(0).fix_type == F.GPS_FIX_TYPE_3D_FIX


def test_servo_output_maps_steering_and_throttle_to_rover_channels():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    out = vehicle.last_output
    vehicle.last_output = replace(out, command=ActuatorCommand(throttle_pct=40.0, steering_deg=11.0))
    msg = telemetry.servo_output_raw(0)
    assert (msg.servo1_raw, msg.servo3_raw) == (1250, 1700)     # half port steer, 40 % throttle


def test_no_navigation_gives_no_position_and_no_fix_rather_than_zeros():
    vehicle = stepped_vehicle()
    vehicle.step(1.0, None, healthy_dbw(False))
    telemetry = Telemetry(vehicle, vehicle.params)
    assert telemetry.global_position_int(1.0) is None and telemetry.attitude(1.0) is None
    assert telemetry.gps_raw_int(1.0).fix_type == F.GPS_FIX_TYPE_NO_FIX
    assert telemetry.ekf_status_report(1.0).flags == 0


def test_a_non_finite_navigation_state_is_reported_as_no_navigation_not_a_crash():
    vehicle = stepped_vehicle()
    vehicle.step(1.0, NavState(1.0, 0, 0, math.nan, 0, 0, 0, math.nan, math.inf), healthy_dbw(False))
    telemetry = Telemetry(vehicle, vehicle.params)
    kinds = {out.msg.get_type() for out in telemetry.tick(1.0)}
    assert "GLOBAL_POSITION_INT" not in kinds and "ATTITUDE" not in kinds
    assert telemetry.gps_raw_int(1.0).fix_type == F.GPS_FIX_TYPE_NO_FIX


def _circle_fence(lat: float, lon: float, radius: float) -> list:
    return [MissionItem(0, FENCE_CIRCLE_INCLUSION, 5, param1=radius, x=round(lat * 1e7), y=round(lon * 1e7),
                        mission_type=1)]


def test_no_fence_means_no_fence_status_and_a_healthy_geofence_bit_so_no_station_reports_a_breach():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    present, enabled, health = telemetry.sensors()
    assert not present & GEOFENCE and not enabled & GEOFENCE and health & GEOFENCE
    assert telemetry.fence_status(0.0) is None


def test_fence_status_and_geofence_bits_follow_the_fence_and_its_breaches():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    assert vehicle.set_mission(1, _circle_fence(*HOME, 200.0)).ok
    present, enabled, health = telemetry.sensors()
    assert present & GEOFENCE and not enabled & GEOFENCE and health & GEOFENCE   # loaded, FENCE_ENABLE 0
    vehicle.params.set("FENCE_ENABLE", 1)
    vehicle.step(1.0, vehicle.nav._replace(t=1.0), healthy_dbw(False))
    present, enabled, health = telemetry.sensors()
    assert enabled & GEOFENCE and health & GEOFENCE
    status = telemetry.fence_status(1.0)
    assert (status.breach_status, status.breach_count, status.breach_type, status.breach_time) == (0, 0, 0, 0)
    outside = vehicle.nav._replace(t=2.0, lat=HOME[0] + 0.003)   # 330 m north
    vehicle.step(2.0, outside, healthy_dbw(False))
    vehicle.step(2.5, outside._replace(t=2.5), healthy_dbw(False))
    _p, _e, health = telemetry.sensors()
    assert not health & GEOFENCE
    status = telemetry.fence_status(2.5)
    assert (status.breach_status, status.breach_count, status.breach_type, status.breach_time) == (
        1, 1, F.FENCE_BREACH_BOUNDARY, 2000)
    vehicle.step(3.0, vehicle.nav._replace(t=3.0, lat=HOME[0]), healthy_dbw(False))
    status = telemetry.fence_status(3.0)
    assert (status.breach_status, status.breach_count, status.breach_time) == (0, 1, 2000)
    assert telemetry.sensors()[2] & GEOFENCE


def test_battery_status_reports_the_pdu_current_and_temperature_or_unknown_without_them():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    msg = telemetry.battery_status(0.0)
    assert (msg.current_battery, msg.temperature, msg.battery_remaining) == (-1, 32767, -1)
    assert msg.voltages[0] == 65535 and telemetry.sys_status(0.0).current_battery == -1
    dbw = healthy_dbw(False)
    dbw.pdu_power = PduPower(1.0, 2000, 250, 150, 800, 300, 34)
    vehicle.step(1.0, vehicle.nav._replace(t=1.0), dbw)
    msg = telemetry.battery_status(1.0)
    assert (msg.current_battery, msg.temperature, msg.battery_function) == (350, 3400, F.MAV_BATTERY_FUNCTION_AVIONICS)
    assert msg.voltages[0] == 65535 and msg.current_consumed == -1 and msg.battery_remaining == -1
    assert telemetry.sys_status(1.0).current_battery == 350
