"""Opening the bus through python-can: clear refusals, and logs in python-can's own formats."""

from __future__ import annotations

import threading
import time
import uuid

import can
import pytest

from canbridge.bus import CanBusError, open_bus, standard_frame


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


def test_a_reader_already_waiting_on_the_light_virtual_bus_is_woken_by_a_frame():
    channel = _channel()
    reader, writer = open_bus("virtual", channel), open_bus("virtual", channel)
    got: list[can.Message | None] = []
    thread = threading.Thread(target=lambda: got.append(reader.recv(timeout=5.0)))
    try:
        thread.start()
        deadline = time.monotonic() + 5.0
        while not reader.queue.not_empty._waiters and time.monotonic() < deadline:
            time.sleep(0.001)   # until the reader blocks in recv
        started = time.monotonic()
        writer.send(standard_frame(0.0, 1285, b"\x01\x00\x02"))
        thread.join(timeout=5.0)
        assert got and got[0] is not None and bytes(got[0].data) == b"\x01\x00\x02"
        assert time.monotonic() - started < 1.0   # woken, not timed out
    finally:
        reader.shutdown()
        writer.shutdown()
