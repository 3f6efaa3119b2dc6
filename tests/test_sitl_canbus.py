"""The SITL's CAN back end: python-can's contract for a bus, the messages python-can's own virtual
bus would deliver, and the bridge and the simulated units working on either."""

from __future__ import annotations

import gc
import threading
import time
import uuid
import weakref

import can
import pytest

from marv_autopilot.wire.dbc import standard_frame
from sitl.canbus import SimBus


def _channel() -> str:
    return f"bus-{uuid.uuid4().hex}"


def _fields(msg: can.Message) -> tuple:
    return (msg.timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_error_frame,
            msg.channel, msg.dlc, bytes(msg.data), msg.is_fd, msg.is_rx, msg.bitrate_switch,
            msg.error_state_indicator)


@pytest.mark.parametrize("frame", [
    dict(arbitration_id=33, data=b"\x01\x02\x03\x04\x05\x06"),
    dict(arbitration_id=0x18FF0001, is_extended_id=True, data=b"\xff"),
    dict(arbitration_id=673, is_remote_frame=True, dlc=3),
    dict(arbitration_id=1, is_error_frame=True),
    dict(arbitration_id=5, is_fd=True, bitrate_switch=True, error_state_indicator=True, data=bytes(range(12))),
], ids=["standard", "extended", "remote", "error", "fd"])
def test_a_frame_reaches_a_reader_as_python_cans_own_virtual_bus_delivers_it(frame):
    channel = _channel()
    sim_tx, sim_rx = SimBus(channel, preserve_timestamps=True), SimBus(channel, preserve_timestamps=True)
    own_tx = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    own_rx = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    try:
        msg = can.Message(timestamp=4.5, **frame)
        sim_tx.send(msg, timeout=0)
        own_tx.send(msg, timeout=0)
        a, b = sim_rx.recv(timeout=0), own_rx.recv(timeout=0)
        assert type(a) is type(b) is can.Message
        assert _fields(a) == _fields(b) and a.equals(b, timestamp_delta=0.0)
        assert isinstance(a.data, bytearray) and a.data is not msg.data
        assert sim_rx.recv(timeout=0) is None and sim_tx.recv(timeout=0) is None   # no echo by default
    finally:
        for bus in (sim_tx, sim_rx, own_tx, own_rx):
            bus.shutdown()


def test_every_receiver_owns_its_copy_and_hears_nothing_it_did_not_ask_for():
    channel = _channel()
    tx, a, b = SimBus(channel), SimBus(channel), SimBus(channel, receive_own_messages=True)
    try:
        before = time.time()
        tx.send(standard_frame(2.25, 33, b"\x01\x02\x03"))
        got_a, got_b = a.recv(timeout=0), b.recv(timeout=0)
        assert got_a.data is not got_b.data and bytes(got_a.data) == bytes(got_b.data) == b"\x01\x02\x03"
        assert got_a.timestamp >= before   # the time it was sent, unless preserve_timestamps
        b.set_filters([{"can_id": 1285, "can_mask": 0x7FF}])
        tx.send(standard_frame(0.0, 33, b"\x00"))
        b.send(standard_frame(0.0, 1285, b"\x01"))
        assert b.recv(timeout=1.0).is_rx is False   # its own frame: the other was filtered out
        assert b.recv(timeout=0) is None
        assert [m.arbitration_id for m in iter(lambda: a.recv(timeout=0), None)] == [33, 1285]
    finally:
        for bus in (tx, a, b):
            bus.shutdown()


def test_a_reader_already_waiting_is_woken_by_a_frame():
    channel = _channel()
    reader, writer = SimBus(channel), SimBus(channel)
    got: list[can.Message | None] = []
    thread = threading.Thread(target=lambda: got.append(reader.recv(timeout=5.0)))
    try:
        thread.start()
        time.sleep(0.05)   # the reader is blocked in recv by now
        started = time.monotonic()
        writer.send(standard_frame(0.0, 1285, b"\x01\x00\x02"))
        thread.join(timeout=5.0)
        assert got and got[0] is not None and bytes(got[0].data) == b"\x01\x00\x02"
        assert time.monotonic() - started < 1.0   # woken, not timed out
    finally:
        reader.shutdown()
        writer.shutdown()


def test_a_closed_bus_says_so_and_leaves_the_channel():
    channel = _channel()
    bus, peer = SimBus(channel), SimBus(channel)
    bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.send(standard_frame(0.0, 33, b"\x00"))
    with pytest.raises(can.CanOperationError):
        bus.recv(timeout=0)
    peer.send(standard_frame(0.0, 33, b"\x00"))   # nobody left to hear it: not an error
    peer.shutdown()
    peer.shutdown()   # twice is harmless, as on any python-can bus


def test_a_bus_nobody_shut_down_is_collected_and_stops_receiving(caplog):
    channel = _channel()
    peer = SimBus(channel)
    forgotten = weakref.ref(SimBus(channel))
    gc.collect()
    assert forgotten() is None   # the channel does not keep it (and its frames) alive
    assert "was not properly shut down" in caplog.text   # python-can's own warning
    peer.send(standard_frame(0.0, 33, b"\x00"))
    peer.shutdown()
