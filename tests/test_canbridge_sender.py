"""The real-time command sender keeps 33 on the bus between slow control ticks (wall-clock tests, ~2 s)."""

from __future__ import annotations

import time
import uuid

import pytest

from canbridge.acu import AcuBridge
from canbridge.bus import open_bus
from canbridge.sender import CommandSender
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand
from marv_autopilot.wire import dbc


@pytest.fixture
def buses():
    channel = f"sender-{uuid.uuid4().hex}"
    a, b = open_bus("virtual", channel), open_bus("virtual", channel)
    yield a, b
    a.shutdown()
    b.shutdown()


def _frames(bus):
    out = []
    while (m := bus.recv(timeout=0)) is not None:
        out.append((m.timestamp, bytes(m.data)))
    return out


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    x = 0
    while time.perf_counter() < end:
        x = (x * 31 + 7) % 1000003


def _worst_gap_while_busy(tx, rx) -> tuple[int, float, float]:
    payload = dbc.encode_steering(20.0, 0.0, 5.0)
    _frames(rx)
    with CommandSender(tx, stale_s=0.25) as sender:
        for _ in range(4):
            sender.update(payload, 50.0, True)
            _busy(0.2)   # a control tick that takes ten periods
    frames = _frames(rx)
    gaps = sorted(b[0] - a[0] for a, b in zip(frames, frames[1:]))
    return len(frames), gaps[-1], gaps[len(gaps) // 2]


def test_keeps_sending_at_the_rate_while_the_main_thread_is_busy(buses):
    # Wall-clock test: a machine loaded by other work can starve the whole process, so the
    # best of three runs counts; a sender that does not keep the rate fails all three.
    runs = []
    for _ in range(3):
        runs.append(_worst_gap_while_busy(*buses))
        count, worst, median = runs[-1]
        if count >= 30 and worst < 0.15:
            break
    count, worst, median = min(runs, key=lambda r: r[1])
    assert count >= 30 and worst < 0.15, runs   # 0.8 s at 50 Hz is 40 frames; the units allow 0.3 s
    assert median == pytest.approx(0.02, abs=0.005)


def test_a_stale_command_is_replaced_by_zeros(buses):
    tx, rx = buses
    with CommandSender(tx, stale_s=0.1) as sender:
        sender.update(dbc.encode_steering(30.0, 0.0, 10.0), 50.0, True)
        time.sleep(0.3)
    frames = _frames(rx)
    assert frames[0][1] == dbc.encode_steering(30.0, 0.0, 10.0)
    assert frames[-1][1] == bytes(6) and sender.stale_sends > 0


def test_sends_nothing_when_told_to_stop_commanding(buses):
    tx, rx = buses
    with CommandSender(tx) as sender:
        sender.update(bytes(6), 50.0, True)
        time.sleep(0.1)
        sender.update(b"", 0.0, False)
        time.sleep(0.05)
        _frames(rx)
        time.sleep(0.15)
        assert _frames(rx) == []


def test_bad_handover_is_refused():
    with pytest.raises(ValueError):
        CommandSender(None, stale_s=0.5)
    sender = CommandSender(None)
    with pytest.raises(ValueError, match="6-byte"):
        sender.update(b"\x00", 50.0, True)


def test_bridge_hands_its_commands_to_the_sender_instead_of_sending_them(buses):
    tx, rx = buses
    sender = CommandSender(tx)
    bridge = AcuBridge(tx, ParamStore(), sender=sender)

    class Out:
        command = ActuatorCommand(10.0, 2.0)
        want_control = True
        armed = True
        mission_state = 3
        mission_seq = 1
        mission_total = 4
        failsafe = False
        scenario_state = 1
        wp_dist = 0.0

    bridge.tick(0.0, Out())
    assert [i for i in (m.arbitration_id for m in iter(lambda: rx.recv(timeout=0), None))].count(33) == 0
    with sender:
        time.sleep(0.1)
    data = {d for _, d in _frames(rx)}
    assert data == {bytes(6)}   # 12 V Auto not on yet: zeros at the idle rate
