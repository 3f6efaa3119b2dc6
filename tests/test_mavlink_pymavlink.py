"""Plain pymavlink ground stations against the running vehicle over loopback UDP."""

from __future__ import annotations

import math
import os
import socket
import time

import pytest

from tests.support.mavlink_harness import HOME, Gcs, VehicleHarness  # first: it selects MAVLink 2 for pymavlink
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
LAT0, LON0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
pytestmark = [pytest.mark.slow, pytest.mark.timeout(40)]


@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    with VehicleHarness(tmp_path_factory.mktemp("pymavlink")) as h:
        yield h
        assert h.endpoint.errors == 0


@pytest.fixture
def gcs(harness):
    g = Gcs(harness.port)
    g.wait_vehicle()
    g.drain()
    yield g
    g.close()


def item(seq: int, mission_type: int, command: int, x: int, y: int, p1: float = 0.0, frame: int = 5):
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, p1, 0, 0, 0, x, y, 0, mission_type)


def upload(g: Gcs, items, mission_type: int):
    g.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        msg = g.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2.0,
                     lambda m: m.mission_type == mission_type)
        assert msg is not None, "the vehicle stopped asking for items"
        if msg.get_type() == "MISSION_ACK":
            return msg
        assert msg.get_type() == "MISSION_REQUEST_INT"
        g.mav.send(items[msg.seq])


def download(g: Gcs, mission_type: int):
    g.mav.mission_request_list_send(1, 1, mission_type)
    count = g.recv("MISSION_COUNT", 2.0, lambda m: m.mission_type == mission_type)
    got = []
    for seq in range(count.count):
        g.mav.mission_request_int_send(1, 1, seq, mission_type)
        got.append(g.recv("MISSION_ITEM_INT", 2.0, lambda m, s=seq: m.seq == s and m.mission_type == mission_type))
    return got


def test_fence_and_rally_upload_and_download_over_the_socket(gcs, harness):
    fence = [item(i, 1, 5001, LAT0 + dx, LON0 + dy, p1=4) for i, (dx, dy) in
             enumerate([(0, 0), (0, 9000), (9000, 9000), (9000, 0)])]
    fence.append(item(4, 1, 5004, LAT0 + 4000, LON0 + 4000, p1=30.0))
    rally = [item(i, 2, 5100, LAT0 + 2000 * (i + 1), LON0, frame=6) for i in range(3)]
    assert upload(gcs, fence, 1).type == M.MAV_MISSION_ACCEPTED
    assert upload(gcs, rally, 2).type == M.MAV_MISSION_ACCEPTED
    got_fence, got_rally = download(gcs, 1), download(gcs, 2)
    assert [(m.command, m.x, m.y, m.param1) for m in got_fence] == [(f.command, f.x, f.y, f.param1) for f in fence]
    assert [(m.command, m.x) for m in got_rally] == [(r.command, r.x) for r in rally]


def test_a_second_ground_station_is_denied_during_an_upload(gcs, harness):
    other = Gcs(harness.port, sysid=250)
    try:
        other.wait_vehicle()
        gcs.mav.mission_count_send(1, 1, 3, 0)
        assert gcs.recv("MISSION_REQUEST_INT", 2.0).seq == 0
        other.drain()
        other.mav.mission_count_send(1, 1, 2, 0)
        denied = other.recv("MISSION_ACK", 2.0)
        assert denied.type == M.MAV_MISSION_DENIED and denied.target_system == 250
        items = [item(i, 0, 16, LAT0 + 100 * i, LON0, frame=6) for i in range(3)]
        for it in items:
            gcs.mav.send(it)
        assert gcs.recv("MISSION_ACK", 2.0).type == M.MAV_MISSION_ACCEPTED
    finally:
        other.close()


def test_every_reply_comes_within_250_ms(gcs):
    probes = [
        (lambda: gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148), "COMMAND_ACK"),
        (lambda: gcs.mav.param_request_read_send(1, 1, b"WP_SPEED", -1), "PARAM_VALUE"),
        (lambda: gcs.mav.param_request_read_send(1, 1, b"", 3), "PARAM_VALUE"),
        (lambda: gcs.mav.mission_request_list_send(1, 1, 0), "MISSION_COUNT"),
        (lambda: gcs.command_long(31000), "COMMAND_ACK"),
        (lambda: gcs.mav.file_transfer_protocol_send(0, 1, 1, [0, 0, 0, 4] + [0] * 247), "FILE_TRANSFER_PROTOCOL"),
    ]
    for send, kind in probes:
        gcs.drain()
        t0 = time.monotonic()
        send()
        assert gcs.recv(kind, 1.0) is not None, kind
        assert time.monotonic() - t0 < 0.25, kind


def test_a_heartbeat_follows_a_mode_change_at_once(gcs):
    gcs.command_long(M.MAV_CMD_DO_SET_MODE, 1, 4)
    assert gcs.ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    gcs.command_long(M.MAV_CMD_DO_SET_MODE, 1, 15)
    t0 = time.monotonic()
    hb = gcs.recv("HEARTBEAT", 1.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == 15)
    assert hb is not None and time.monotonic() - t0 < 0.2
    assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED and hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert mavutil.mode_string_v10(hb) == "GUIDED"


def test_malformed_and_out_of_range_inputs_are_answered_without_a_crash(gcs, harness):
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for junk in (os.urandom(64), b"\xfd" * 40, b"\xfe\x21" + os.urandom(10), b""):
            raw.sendto(junk, ("127.0.0.1", harness.port))
    finally:
        raw.close()
    gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan, math.inf)
    assert gcs.ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_DENIED
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, 0, 2**31 - 1, -2**31, math.nan)
    assert gcs.ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_DENIED
    gcs.mav.param_set_send(1, 1, b"WP_SPEED", math.nan, M.MAV_PARAM_TYPE_REAL32)
    echo = gcs.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == "WP_SPEED")
    assert echo is not None and math.isfinite(echo.param_value)
    gcs.mav.mission_count_send(1, 1, 65535, 0)
    assert gcs.recv("MISSION_ACK", 1.0).type == M.MAV_MISSION_NO_SPACE
    gcs.mav.mission_request_int_send(1, 1, 60000, 0)
    assert gcs.recv("MISSION_ACK", 1.0).type == M.MAV_MISSION_INVALID_SEQUENCE
    gcs.mav.mission_count_send(1, 1, 1, 0)
    gcs.recv("MISSION_REQUEST_INT", 1.0)
    gcs.mav.mission_item_send(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, math.inf, math.nan, 0)
    assert gcs.recv("MISSION_ACK", 1.0).type == M.MAV_MISSION_INVALID_PARAM5_X
    gcs.mav.request_data_stream_send(1, 1, 200, 1000, 1)
    gcs.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, -5e12)
    assert gcs.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    gcs.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 0)
    gcs.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert gcs.recv("GLOBAL_POSITION_INT", 2.0) is not None
    assert gcs.wait_vehicle() is not None
    assert harness.endpoint.bad_frames >= 3 and harness.endpoint.errors == 0


def test_a_mavlink1_ground_station_is_answered_in_mavlink1(harness):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2.0)
    enc = M.MAVLink(None, 240, 190)
    try:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        sock.sendto(bytes(hb.pack(enc, force_mavlink1=True)), ("127.0.0.1", harness.port))
        frames = [sock.recv(400) for _ in range(10)]
        assert frames and all(f[0] == 0xFE for f in frames)
    finally:
        sock.close()


def test_stream_rates_follow_request_data_stream(gcs):
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 10, 1)
    time.sleep(0.3)
    gcs.drain()
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < 1.0:
        if gcs.recv("ATTITUDE", 1.0) is not None:
            n += 1
    assert 7 <= n <= 12
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)
    time.sleep(0.3)
    gcs.drain()
    assert gcs.recv("ATTITUDE", 0.6) is None
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 5, 1)
