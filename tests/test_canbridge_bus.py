"""Opening the bus through python-can: clear refusals, and logs in python-can's own formats."""

from __future__ import annotations

import threading
import time
import uuid

import can
import pytest

from canbridge.bus import CanBusError, frame_drainer, frame_sender, open_bus, standard_frame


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


def _fields(msg: can.Message) -> tuple:
    return (msg.timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_error_frame,
            msg.channel, msg.dlc, bytes(msg.data), msg.is_fd, msg.is_rx, msg.bitrate_switch,
            msg.error_state_indicator)


def test_the_frame_sender_delivers_exactly_what_sending_a_standard_frame_delivers():
    channel = _channel()
    light, plain = open_bus("virtual", channel, preserve_timestamps=True), open_bus("virtual", channel)
    reader = open_bus("virtual", channel, preserve_timestamps=True)
    try:
        light.send(standard_frame(2.25, 33, b"\x01\x02\x03"), timeout=0)
        frame_sender(light)(2.25, 33, bytearray(b"\x01\x02\x03"))
        a, b = reader.recv(timeout=0), reader.recv(timeout=0)
        assert _fields(a) == _fields(b) and a.data is not b.data   # each message owns its bytes
        frame_sender(plain)(3.0, 673, b"\x02")   # python-can's own bus: through send(standard_frame(...))
        assert bytes(reader.recv(timeout=0).data) == b"\x02"
    finally:
        for bus in (light, plain, reader):
            bus.shutdown()


@pytest.mark.parametrize("frame", [
    dict(arbitration_id=33, data=b"\x01\x02\x03\x04\x05\x06"),
    dict(arbitration_id=0x18FF0001, is_extended_id=True, data=b"\xff"),
    dict(arbitration_id=673, is_remote_frame=True, dlc=3),
    dict(arbitration_id=1, is_error_frame=True),
    dict(arbitration_id=5, is_fd=True, bitrate_switch=True, error_state_indicator=True, data=bytes(range(12))),
], ids=["standard", "extended", "remote", "error", "fd"])
def test_a_frame_reaches_a_reader_as_python_cans_own_virtual_bus_delivers_it(frame):
    """The light bus builds each receiver's copy without Message's constructor: the copy must be
    the same message, owning its data, whatever python-can version is installed."""
    from can.interfaces.virtual import VirtualBus

    channel = _channel()
    light = open_bus("virtual", channel, preserve_timestamps=True)
    own = VirtualBus(channel=channel, preserve_timestamps=True)
    reader = open_bus("virtual", channel, preserve_timestamps=True)
    try:
        msg = can.Message(timestamp=4.5, **frame)
        light.send(msg, timeout=0)
        own.send(msg, timeout=0)
        a, b = reader.recv(timeout=0), reader.recv(timeout=0)
        assert type(a) is type(b) is can.Message
        assert _fields(a) == _fields(b) and a.data is not b.data and a.data is not msg.data
        assert isinstance(a.data, bytearray) and a.equals(b, timestamp_delta=0.0)
    finally:
        for bus in (light, own, reader):
            bus.shutdown()


def test_draining_gives_every_waiting_frame_in_order_and_leaves_the_queue_empty():
    channel = _channel()
    writer, reader = open_bus("virtual", channel), open_bus("virtual", channel)
    try:
        assert frame_drainer(reader)() == []
        for i in range(3):
            writer.send(standard_frame(0.0, 1281 + i, bytes([i])))
        assert [m.arbitration_id for m in frame_drainer(reader)()] == [1281, 1282, 1283]
        assert reader.recv(timeout=0) is None
        reader.shutdown()
        with pytest.raises(can.CanOperationError):   # a closed bus says so, as recv does
            frame_drainer(reader)()
    finally:
        writer.shutdown()
        reader.shutdown()


def test_sending_on_a_closed_light_bus_raises_the_python_can_error():
    bus = open_bus("virtual", _channel())
    bus.shutdown()
    with pytest.raises(can.CanOperationError):
        frame_sender(bus)(0.0, 33, b"\x00")
