"""Opening the bus through python-can: clear refusals, and logs in python-can's own formats."""

from __future__ import annotations

import uuid

import can
import pytest

from canbridge.bus import CanBusError, logged, open_bus
from marv_autopilot.wire.dbc import standard_frame


def _channel() -> str:
    return f"bus-{uuid.uuid4().hex}-140231"   # ends in digits, as the SITL's channel names do


def test_unknown_interface_is_refused_with_the_reason():
    with pytest.raises(CanBusError, match="cannot open CAN bus nonesuch:x"):
        open_bus("nonesuch", "x")


def test_missing_socketcan_channel_is_refused_with_the_reason():
    with pytest.raises(CanBusError, match="socketcan:marvtest9"):
        open_bus("socketcan", "marvtest9", bitrate=1_000_000)


def test_log_path_with_an_unknown_extension_is_refused_before_opening():
    with pytest.raises(CanBusError, match="use one of .log, .asc, .blf"):
        open_bus("virtual", _channel(), log_path="/tmp/traffic.txt")


def test_non_positive_bitrate_is_refused():
    with pytest.raises(CanBusError, match="bitrate"):
        open_bus("virtual", _channel(), bitrate=0)


@pytest.mark.parametrize("ext", [".log", ".asc", ".blf"])
def test_sent_and_received_frames_are_logged_in_the_format_of_the_extension(tmp_path, ext):
    channel = _channel()
    path = tmp_path / f"traffic{ext}"
    logged = open_bus("virtual", channel, log_path=str(path))
    peer = open_bus("virtual", channel)
    try:
        peer.send(can.Message(arbitration_id=1285, data=b"\x01\x00\x02", is_extended_id=False))
        assert logged.recv(timeout=1.0).arbitration_id == 1285
        logged.send(can.Message(arbitration_id=33, data=bytes(6), is_extended_id=False))
        assert peer.recv(timeout=1.0).arbitration_id == 33
    finally:
        logged.shutdown()
        peer.shutdown()
    frames = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]
    assert frames == [(1285, b"\x01\x00\x02"), (33, bytes(6))]


def test_standard_frame_is_an_11_bit_data_frame_with_its_payload():
    msg = standard_frame(1.5, 33, b"\x01\x02\x03\x04\x05\x06")
    assert (msg.timestamp, msg.arbitration_id, bytes(msg.data), msg.dlc) == (1.5, 33, b"\x01\x02\x03\x04\x05\x06", 6)
    assert not (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd)


def test_a_bus_the_caller_opened_is_shut_down_when_its_log_is_refused():
    bus = can.Bus(interface="virtual", channel=_channel())
    with pytest.raises(CanBusError, match="use one of .log, .asc, .blf"):
        logged(bus, "/tmp/traffic.txt")
    with pytest.raises(can.CanOperationError):
        bus.send(standard_frame(0.0, 33, b"\x00"))
