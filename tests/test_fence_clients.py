"""The geofence as ground stations see it over UDP: FENCE_STATUS from pymavlink, and MAVProxy's
fence module (unmodified), which reads SYS_STATUS's geofence bits and must announce no breach
until one happens."""

from __future__ import annotations

import pytest

from tests.support.mavlink_harness import HOME, Gcs, VehicleHarness  # first: it selects MAVLink 2 for pymavlink
from marv_autopilot.core.mission.items import (FENCE_CIRCLE_INCLUSION, FRAME_GLOBAL_INT, MissionItem,  # noqa: E402
                                               MissionType)
from pymavlink import mavutil  # noqa: E402
from tests.test_mavlink_mavproxy import MavProxy  # noqa: E402

M = mavutil.mavlink
pytestmark = [pytest.mark.slow, pytest.mark.timeout(90)]


def circle(lat: float, lon: float, radius: float) -> MissionItem:
    return MissionItem(0, FENCE_CIRCLE_INCLUSION, FRAME_GLOBAL_INT, radius, x=round(lat * 1e7), y=round(lon * 1e7),
                       mission_type=MissionType.FENCE)


def upload_fence(g: Gcs, fence: MissionItem):
    g.mav.mission_count_send(1, 1, 1, MissionType.FENCE)
    assert g.recv("MISSION_REQUEST_INT", 3.0, lambda m: m.mission_type == MissionType.FENCE) is not None
    g.mav.mission_item_int_send(1, 1, 0, fence.frame, fence.command, 0, 1, fence.param1, 0, 0, 0, fence.x, fence.y,
                                0, MissionType.FENCE)
    return g.recv("MISSION_ACK", 3.0, lambda m: m.mission_type == MissionType.FENCE)


def test_fence_status_streams_after_a_fence_upload_and_counts_the_breach(tmp_path):
    with VehicleHarness(tmp_path / "vehicle") as harness:
        g = Gcs(harness.port)
        try:
            g.wait_vehicle()
            assert g.recv("FENCE_STATUS", 2.5) is None   # no fence: none streamed
            g.mav.param_set_send(1, 1, b"FENCE_ENABLE", 1, M.MAV_PARAM_TYPE_INT32)
            assert g.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == "FENCE_ENABLE").param_value == 1
            assert upload_fence(g, circle(*HOME, 300.0)).type == M.MAV_MISSION_ACCEPTED
            status = g.recv("FENCE_STATUS", 3.0)
            assert (status.breach_status, status.breach_count, status.breach_type) == (0, 0, M.FENCE_BREACH_NONE)
            sys_status = g.recv("SYS_STATUS", 2.0)
            bit = M.MAV_SYS_STATUS_GEOFENCE
            assert sys_status.onboard_control_sensors_present & bit and sys_status.onboard_control_sensors_enabled & bit
            assert sys_status.onboard_control_sensors_health & bit

            assert upload_fence(g, circle(HOME[0] + 0.01, HOME[1], 300.0)).type == M.MAV_MISSION_ACCEPTED   # 1.1 km off
            status = g.recv("FENCE_STATUS", 3.0, lambda m: m.breach_status == 1)
            assert status is not None
            assert (status.breach_count, status.breach_type) == (1, M.FENCE_BREACH_BOUNDARY) and status.breach_time > 0
            sys_status = g.recv("SYS_STATUS", 2.0)
            assert not sys_status.onboard_control_sensors_health & bit
        finally:
            g.close()


def test_mavproxy_announces_no_breach_on_connect_and_the_real_one_when_it_comes(tmp_path):
    with VehicleHarness(tmp_path / "vehicle") as harness:
        with harness.lock:
            harness.params.set("FENCE_ENABLE", 1)
            assert harness.vehicle.set_mission(MissionType.FENCE, [circle(*HOME, 300.0)]).ok
        mp = MavProxy(harness.port, tmp_path, modules="wp,param,mode,arm,cmdlong,fence")
        try:
            mp.expect("online system 1")
            mp.expect("fence enabled")
            assert not [line for line in mp.collect(4.0) + mp.transcript if "fence breach" in line], mp.transcript
            with harness.lock:
                assert harness.vehicle.set_mission(MissionType.FENCE, [circle(HOME[0] + 0.01, HOME[1], 300.0)]).ok
            mp.expect("fence breach")
        finally:
            mp.close()
