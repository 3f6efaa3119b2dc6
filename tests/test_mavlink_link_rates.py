"""Stream rates per link: each ground station's requests, the SRn_ parameters, radio budgets and
the RADIO_STATUS back-off apply to their own link only."""

from __future__ import annotations

import time
from collections import Counter

import pytest

from mavlink.dialect import mav
from mavlink.links import LinkError, open_link
from mavlink.telemetry import RADIO_SHARE, SLOWDOWN_MAX_S, Telemetry, stream_bytes_per_s, wire_bytes
from tests.support.mavlink_harness import Gcs, VehicleHarness, stepped_vehicle

pytestmark = pytest.mark.timeout(30)
M = mav


def counts(telemetry: Telemetry, seconds: float, t0: float = 0.0, dt: float = 0.02) -> dict:
    """Messages per link key in ``seconds`` of ticks from ``t0``."""
    got: dict = {key: Counter() for key in telemetry.links}
    t = t0
    while t < t0 + seconds - 1e-9:
        for out in telemetry.tick(t):
            got[out.link][out.msg.get_type()] += 1
        t += dt
    return got


def test_a_request_on_one_link_leaves_the_other_link_at_its_rates():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    telemetry.add_link("lan", 0)
    telemetry.add_link("radio", 1)
    assert telemetry.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, 100_000, "lan") == "ACCEPTED"
    telemetry.request_data_stream(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_POSITION, 0, 0),
                                  "radio")
    got = counts(telemetry, 10.0)
    assert got["lan"]["ATTITUDE"] == pytest.approx(100, abs=2) and got["radio"]["ATTITUDE"] == pytest.approx(50, abs=2)
    assert got["lan"]["GLOBAL_POSITION_INT"] == pytest.approx(50, abs=2) and got["radio"]["GLOBAL_POSITION_INT"] == 0
    assert telemetry.interval_us(M.MAVLINK_MSG_ID_ATTITUDE, "lan") == 100_000
    assert telemetry.interval_us(M.MAVLINK_MSG_ID_ATTITUDE, "radio") == 200_000


def test_srn_parameters_set_a_group_on_their_link_and_minus_one_restores_the_built_in_rates():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    telemetry.add_link("a", 0)
    telemetry.add_link("b", 1)
    vehicle.params.set("SR1_EXTRA1", 1)
    vehicle.params.set("SR1_EXT_STAT", 0)
    got = counts(telemetry, 10.0)
    assert got["b"]["ATTITUDE"] == pytest.approx(10, abs=1) and got["a"]["ATTITUDE"] == pytest.approx(50, abs=2)
    assert got["b"]["SYS_STATUS"] == 0 and got["b"]["GPS_RAW_INT"] == 0 and got["a"]["SYS_STATUS"] == 10
    vehicle.params.set("SR1_EXTRA1", -1)
    assert counts(telemetry, 10.0, t0=10.0)["b"]["ATTITUDE"] == pytest.approx(50, abs=2)
    # a request on the link wins over its parameter, and 0 returns to the parameter's rate
    telemetry.set_interval(M.MAVLINK_MSG_ID_SYS_STATUS, 500_000, "b")
    assert telemetry.interval_us(M.MAVLINK_MSG_ID_SYS_STATUS, "b") == 500_000
    telemetry.set_interval(M.MAVLINK_MSG_ID_SYS_STATUS, 0, "b")
    assert telemetry.interval_us(M.MAVLINK_MSG_ID_SYS_STATUS, "b") == -1


@pytest.mark.parametrize("baud", [57600, 19200, 9600, 2400])
def test_a_radio_links_default_streams_fit_its_budget_with_headroom(baud):
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    radio = telemetry.add_link("radio", 0, radio_baud=baud)
    load = stream_bytes_per_s(radio.intervals())
    budget = baud / 10
    assert load <= RADIO_SHARE * budget * 1.0001 and load / budget <= 0.7
    lan = telemetry.add_link("lan", 1)
    if stream_bytes_per_s(lan.intervals()) <= RADIO_SHARE * budget:
        assert radio.intervals() == lan.intervals()   # what fits is not slowed down
    else:
        assert radio.interval(M.MAVLINK_MSG_ID_ATTITUDE) > lan.interval(M.MAVLINK_MSG_ID_ATTITUDE)
    # the measured bytes on the wire agree with the budget's sizes (signed frames at full payload)
    got = counts(telemetry, 20.0)["radio"]
    sent = sum(n * wire_bytes(getattr(M, f"MAVLINK_MSG_ID_{kind}")) for kind, n in got.items()) / 20.0
    assert 0 < sent <= RADIO_SHARE * budget


def test_radio_status_with_a_filling_buffer_backs_off_and_a_draining_one_recovers():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    radio = telemetry.add_link("radio", 0, radio_baud=57600)
    before = counts(telemetry, 10.0)["radio"]["ATTITUDE"]

    def status(txbuf: int) -> None:
        msg = M.MAVLink_radio_status_message(200, 180, txbuf, 0, 0, 0, 0)
        telemetry.handle(msg, _Sender(), 0.0)

    for _ in range(10):            # 10 reports of a nearly full buffer: +60 ms each
        status(10)
    assert radio.slowdown_s == pytest.approx(0.6)
    slowed = counts(telemetry, 10.0, t0=10.0)["radio"]["ATTITUDE"]
    assert slowed == pytest.approx(10 / 0.8, abs=2) and slowed < before / 3
    for _ in range(100):
        status(5)
    assert radio.slowdown_s == pytest.approx(SLOWDOWN_MAX_S, abs=0.061)   # bounded
    for _ in range(200):            # the buffer drains: back to the full rate
        status(100)
    assert radio.slowdown_s == pytest.approx(0.0, abs=1e-9)
    assert counts(telemetry, 10.0, t0=20.0)["radio"]["ATTITUDE"] == pytest.approx(before, abs=2)
    for _ in range(5):              # 50..90 % free: steady, neither slower nor faster
        status(70)
    assert radio.slowdown_s == pytest.approx(0.0, abs=1e-9)


class _Sender:
    """A request that came on the link keyed "radio" (what Sender.route.link gives the telemetry)."""

    sysid, compid = 51, 68

    class route:
        link = "radio"


@pytest.mark.parametrize("url,baud", [("udpin:127.0.0.1:0?radio=57600", 57600),
                                      ("udpin:127.0.0.1:0?unsigned=1&radio=9600", 9600),
                                      ("udpin:127.0.0.1:0", None)])
def test_a_link_url_declares_a_radio_and_its_baud(url, baud):
    link = open_link(url, 1, 1)
    try:
        assert link.radio_baud == baud
    finally:
        link.close()


@pytest.mark.parametrize("option", ["radio=", "radio=fast", "radio=100", "radio=9600000", "radio=-1"])
def test_a_radio_option_without_a_sane_baud_is_refused(option):
    with pytest.raises(LinkError, match="radio=BAUD"):
        open_link(f"udpin:127.0.0.1:0?{option}", 1, 1)


def _rates(stations: list[Gcs], seconds: float) -> list[Counter]:
    """What each station receives over the same ``seconds``."""
    got = [Counter() for _ in stations]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for gcs, counter in zip(stations, got):
            while (msg := gcs.conn.recv_match(blocking=False)) is not None:
                counter[msg.get_type()] += 1
        time.sleep(0.01)
    return got


@pytest.mark.slow
def test_two_ground_stations_on_two_udp_links_each_get_the_rates_they_asked_for(tmp_path):
    with VehicleHarness(tmp_path, extra_urls=["udpin:127.0.0.1:0?radio=57600"]) as h:
        lan = Gcs(h.port)
        radio = Gcs(h.endpoint.links[1].port, sysid=254)
        lan.wait_vehicle()
        radio.wait_vehicle()
        lan.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 100_000,
                                  0, 0, 0, 0, 0)
        assert lan.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
        radio.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 1, 1)
        radio.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 0, 0)
        radio.mav.param_set_send(1, 1, b"SR1_EXTRA2", 0, M.MAV_PARAM_TYPE_INT32)
        time.sleep(0.5)
        lan.drain()
        radio.drain()
        for gcs in (lan, radio):
            gcs.heartbeat()
        got_lan, got_radio = _rates([lan, radio], 3.0)
        assert got_lan["ATTITUDE"] >= 24 and got_lan["GLOBAL_POSITION_INT"] >= 12 and got_lan["VFR_HUD"] >= 4
        assert 1 <= got_radio["ATTITUDE"] <= 5 and got_radio["GLOBAL_POSITION_INT"] == 0
        assert got_radio["VFR_HUD"] == 0 and got_radio["HEARTBEAT"] >= 2
        lan.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
        radio.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE,
                                    0, 0, 0, 0, 0, 0)
        assert lan.recv("MESSAGE_INTERVAL", 2.0).interval_us == 100_000
        assert radio.recv("MESSAGE_INTERVAL", 2.0).interval_us == 1_000_000
        lan.close()
        radio.close()


@pytest.mark.slow
def test_an_unsigned_radio_status_from_the_radio_slows_only_its_own_link_of_a_signed_vehicle(tmp_path):
    from pymavlink import mavutil

    with VehicleHarness(tmp_path, extra_urls=["udpin:127.0.0.1:0?radio=57600"]) as h:
        with h.lock:
            h.endpoint.signing.set_key(bytes(range(32)), 1)
        radio = mavutil.mavlink_connection(f"udpout:127.0.0.1:{h.endpoint.links[1].port}", source_system=51,
                                           source_component=68, dialect="ardupilotmega")
        try:
            for _ in range(5):
                radio.mav.radio_status_send(200, 180, 10, 0, 0, 0, 0)   # 10 % free: +60 ms each
            streams = h.endpoint.telemetry.links
            end = time.monotonic() + 5
            while streams[h.endpoint.links[1]].slowdown_s < 0.29 and time.monotonic() < end:
                time.sleep(0.05)
            assert streams[h.endpoint.links[1]].slowdown_s == pytest.approx(0.3)
            assert streams[h.endpoint.links[0]].slowdown_s == 0.0
        finally:
            radio.close()
