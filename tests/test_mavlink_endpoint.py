"""The endpoint stepped in lockstep (poll/tick with a simulated t) against real sockets."""

from __future__ import annotations

import socket
import time

import pytest

from marv_autopilot.core.mission.items import home_item, waypoint
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import DbwStatus, NavState
from mavlink.dialect import mav
from mavlink.endpoint import MavlinkEndpoint
from mavlink.signing import Signing, read_key_file
from tests.support.mavlink_harness import HOME, healthy_dbw, stepped_vehicle

pytestmark = pytest.mark.timeout(20)


class Client:
    """A raw UDP MAVLink 2 client (sysid 255) of a udpin link."""

    def __init__(self, port: int, sysid: int = 255, signing_key: bytes | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.port = port
        self.enc = mav.MAVLink(None, sysid, 190)
        self.parser = mav.MAVLink(None)
        if signing_key:
            for m in (self.enc, self.parser):
                m.signing.secret_key = signing_key
                m.signing.timestamp = int((time.time() - 1420070400) * 1e5)
            self.enc.signing.sign_outgoing = True

    def send(self, msg) -> None:
        self.sock.sendto(bytes(msg.pack(self.enc)), ("127.0.0.1", self.port))

    def heartbeat(self) -> None:
        self.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def received(self) -> list:
        time.sleep(0.02)
        out = []
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return out
            out += self.parser.parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


def kinds(msgs) -> list[str]:
    return [m.get_type() for m in msgs]


@pytest.fixture
def setup():
    vehicle = stepped_vehicle()
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"], vehicle, vehicle.params)
    a, b = Client(endpoint.links[0].port), Client(endpoint.links[1].port, sysid=254)
    for c in (a, b):
        c.heartbeat()
    endpoint.poll(0.0)
    yield vehicle, endpoint, a, b
    a.close(), b.close(), endpoint.close()


def step(endpoint, t0: float, t1: float, dt: float = 0.02) -> None:
    t = t0
    while t < t1 - 1e-9:
        endpoint.poll(t)
        endpoint.tick(t)
        t += dt


def test_boot_banner_and_a_greeting_name_marv_and_heartbeats_are_1_hz_on_every_link(setup):
    vehicle, endpoint, a, b = setup
    step(endpoint, 0.0, 5.0)
    for client in (a, b):
        got = client.received()
        texts = [m.text for m in got if m.get_type() == "STATUSTEXT"]
        assert any("MARV Autopilot" in t for t in texts)
        beats = [m for m in got if m.get_type() == "HEARTBEAT"]
        assert len(beats) == 5 and {m.get_srcComponent() for m in beats} == {1}


def test_a_mode_change_sends_a_heartbeat_at_once_and_a_reply_only_to_the_asker(setup):
    vehicle, endpoint, a, b = setup
    step(endpoint, 0.0, 0.5)
    a.received(), b.received()
    a.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0))
    time.sleep(0.02)
    endpoint.poll(0.52)
    got_a, got_b = a.received(), b.received()
    assert "COMMAND_ACK" in kinds(got_a) and "COMMAND_ACK" not in kinds(got_b)
    for got in (got_a, got_b):
        assert [m.custom_mode for m in got if m.get_type() == "HEARTBEAT"] == [4]


def test_vehicle_events_become_statustext_item_reached_and_mission_current(setup):
    vehicle, endpoint, a, _b = setup
    step(endpoint, 0.0, 0.1)
    a.received()
    near = [waypoint(i, HOME[0] + i * 2e-6, HOME[1]) for i in (1, 2)]    # within WP_RADIUS of the boat
    assert vehicle.set_mission(0, [home_item(*HOME)] + near).ok
    vehicle.report("Test warning", 4)
    assert vehicle.request_arm(True, t=0.1).ok
    t, started = 0.1, False
    while t < 3.0:
        t += 0.02
        vehicle.step(t, NavState(t, 0, 0, 0.5, 0, 0, 0, *HOME), healthy_dbw(True))
        if vehicle.armed and not started:
            assert vehicle.start_mission(t=t).ok
            started = True
        endpoint.poll(t)
        endpoint.tick(t)
    got = a.received()
    assert [m.seq for m in got if m.get_type() == "MISSION_ITEM_REACHED"] == [1, 2]
    assert any(m.text == "Test warning" and m.severity == 4 for m in got if m.get_type() == "STATUSTEXT")
    current = [m for m in got if m.get_type() == "MISSION_CURRENT"]
    assert current[-1].total == 2 and current[-1].mission_state == 5     # COMPLETE


def test_messages_for_another_vehicle_or_component_are_ignored(setup):
    vehicle, endpoint, a, _b = setup
    step(endpoint, 0.0, 0.1)
    a.received()
    a.send(mav.MAVLink_command_long_message(7, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0))
    a.send(mav.MAVLink_command_long_message(1, 100, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0))
    a.send(mav.MAVLink_param_request_read_message(0, 0, b"WP_SPEED", -1))   # broadcast: answered
    time.sleep(0.02)
    endpoint.poll(0.12)
    got = a.received()
    assert "COMMAND_ACK" not in kinds(got) and "PARAM_VALUE" in kinds(got) and vehicle.mode != 4


def test_timesync_is_answered_with_our_clock(setup):
    _vehicle, endpoint, a, _b = setup
    a.send(mav.MAVLink_timesync_message(0, 123456789))
    time.sleep(0.02)
    endpoint.poll(2.5)
    sync = [m for m in a.received() if m.get_type() == "TIMESYNC"][0]
    assert (sync.tc1, sync.ts1) == (2_500_000_000, 123456789)


def test_required_signing_answers_only_signed_packets(tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(bytes(range(32)))
    params = ParamStore()
    params.set("MARV_SIGN_REQ", 1)
    vehicle = stepped_vehicle(params)
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0"], vehicle, params,
                               signing=Signing(key=read_key_file(key_file), params=params))
    plain = Client(endpoint.links[0].port, sysid=250)
    signed = Client(endpoint.links[0].port, sysid=251, signing_key=bytes(range(32)))
    try:
        for c in (plain, signed):
            c.send(mav.MAVLink_param_request_read_message(1, 1, b"WP_SPEED", -1))
        time.sleep(0.02)
        endpoint.poll(0.0)
        assert "PARAM_VALUE" in kinds(signed.received())
        assert "PARAM_VALUE" not in kinds(plain.received())
        assert endpoint.links[0].stats.unsigned == 1 and endpoint.rejected == 1
    finally:
        plain.close(), signed.close(), endpoint.close()


def test_tcp_and_udp_links_serve_at_once(tmp_path):
    vehicle = stepped_vehicle()
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0", "tcpin:127.0.0.1:0"], vehicle, vehicle.params)
    tcp = socket.create_connection(("127.0.0.1", endpoint.links[1].port))
    tcp.settimeout(2.0)
    udp = Client(endpoint.links[0].port)
    try:
        udp.heartbeat()
        enc = mav.MAVLink(None, 253, 190)
        tcp.sendall(bytes(mav.MAVLink_param_request_read_message(1, 1, b"WP_RADIUS", -1).pack(enc)))
        time.sleep(0.05)
        step(endpoint, 0.0, 0.1)
        parser = mav.MAVLink(None)
        got = parser.parse_buffer(tcp.recv(65535)) or []
        assert "PARAM_VALUE" in kinds(got) and "HEARTBEAT" in kinds(got)
        assert "HEARTBEAT" in kinds(udp.received())
    finally:
        tcp.close(), udp.close(), endpoint.close()


@pytest.mark.slow
def test_failing_pre_arm_checks_are_repeated_every_30_s_while_disarmed():
    vehicle = stepped_vehicle()
    vehicle.step(0.01, vehicle.nav, DbwStatus())          # DbW units silent: NCU/TCU not connected
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0"], vehicle, vehicle.params)
    client = Client(endpoint.links[0].port)
    try:
        client.heartbeat()
        times = set()
        for t in range(66):
            endpoint.poll(float(t))
            endpoint.tick(float(t))
            if any(m.get_type() == "STATUSTEXT" and m.text.startswith("PreArm:") for m in client.received()):
                times.add(t)
        assert sorted(times) == [0, 30, 60]
    finally:
        client.close(), endpoint.close()


@pytest.mark.parametrize("wall_clock", [False, True])
def test_transfer_timers_follow_the_protocol_clock_when_the_simulation_runs_fast(wall_clock):
    vehicle = stepped_vehicle()
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0"], vehicle, vehicle.params,
                               protocol_clock=time.monotonic if wall_clock else None)
    client = Client(endpoint.links[0].port)
    try:
        client.send(mav.MAVLink_mission_count_message(1, 1, 2, 0))
        time.sleep(0.02)
        endpoint.poll(0.0)
        assert [m.seq for m in client.received() if m.get_type() == "MISSION_REQUEST_INT"] == [0]
        for t in (20.0, 40.0):            # 40 s of simulated time pass in a few wall milliseconds
            endpoint.poll(t)
            endpoint.tick(t)
        acks = [m.type for m in client.received() if m.get_type() == "MISSION_ACK"]
        if wall_clock:
            assert acks == [] and endpoint.mission.uploads     # still waiting for the GCS
        else:
            assert acks == [15] and not endpoint.mission.uploads   # lockstep: abandoned in simulated time
    finally:
        client.close(), endpoint.close()
