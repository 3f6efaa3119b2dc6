"""The simulated DbW units, driven by a plain ACU peer that sends raw frames on a virtual bus."""

from __future__ import annotations

import math
import uuid

import can
import pytest

from canbridge.bus import open_bus
from marv_autopilot.core.types import CommandSource, ScenarioState, UnitState
from marv_autopilot.wire import dbc
from sitl.dbw import DbwOptions, DbwSimulation, UnitMode
from sitl.operator import OperatorScriptError, parse_event, parse_script


class RawAcu:
    """Stands where the ACU stands: sends 1281 and 33 as bytes and records what the units send."""

    def __init__(self, operator=(), options: DbwOptions | None = None, seed: int = 0) -> None:
        channel = f"dbw-{uuid.uuid4().hex}"
        self.bus = open_bus("virtual", channel, preserve_timestamps=True)
        self.sim_bus = open_bus("virtual", channel, preserve_timestamps=True)
        self.sim = DbwSimulation(self.sim_bus, seed=seed, options=options, operator=operator)
        self.command: bytes | None = None
        self.rc = False
        self.frames: list[tuple[float, int, bytes]] = []
        self.t = 0.0

    def send(self, frame_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, timestamp=self.t))

    def run_until(self, t_end: float, dt: float = 0.01, cmd_period: float = 0.02) -> None:
        while self.t < t_end - 1e-9:
            self.t = round(self.t + dt, 9)
            k = round(self.t / dt)
            if k % round(0.1 / dt) == 0:
                self.send(1281, b"\x01\x00")
            if self.command is not None and k % round(cmd_period / dt) == 0:
                self.send(33, self.command)
                self.last_command_t = self.t
            self.sim.step(self.t)
            while (m := self.bus.recv(timeout=0)) is not None:
                self.frames.append((m.timestamp, m.arbitration_id, bytes(m.data)))

    def of(self, frame_id: int) -> list[tuple[float, bytes]]:
        return [(t, d) for t, i, d in self.frames if i == frame_id]

    def first(self, predicate, step: float = 0.01, limit: float = 30.0) -> float:
        """Run until predicate(sim) holds; the time it first held."""
        while not predicate(self.sim):
            if self.t > limit:
                raise AssertionError("condition never held")
            self.run_until(self.t + step)
        return self.t

    def close(self) -> None:
        self.bus.shutdown()
        self.sim_bus.shutdown()


@pytest.fixture
def acu():
    made = []

    def make(*args, **kwargs) -> RawAcu:
        made.append(RawAcu(*args, **kwargs))
        return made[-1]

    yield make
    for a in made:
        a.close()


def _running(sim: DbwSimulation) -> bool:
    return sim.pdu.mode == sim.ncu.mode == sim.tcu.mode == UnitMode.RUNNING


def test_pdu_enables_the_relay_only_once_ncu_and_tcu_report_the_acu_as_source(acu):
    a = acu(options=DbwOptions(operator_reaction_s=1e9))   # operator never presses blue
    a.run_until(1.0)
    assert a.sim.pdu.mode == UnitMode.STANDBY and not a.sim.pdu.relay
    a.command = bytes(6)
    t_enabled = a.first(lambda s: s.pdu.relay)
    assert a.sim.pdu.mode == UnitMode.ENABLED and a.sim.ncu.latch.source == CommandSource.ACU
    assert t_enabled - 1.0 < 0.6   # the NCU/TCU heartbeats with source 2 go out at once
    a.run_until(3.0)
    assert a.sim.pdu.mode == UnitMode.ENABLED and not a.sim.line_on


def test_12v_auto_filters_put_pdu_then_ncu_and_tcu_into_running(acu):
    a = acu(options=DbwOptions(operator_reaction_s=0.0))
    a.command = bytes(6)
    t_line = a.first(lambda s: s.line_on)
    t_pdu = a.first(lambda s: s.pdu.mode == UnitMode.RUNNING, step=0.001)
    t_units = a.first(_running, step=0.001)
    assert t_pdu - t_line == pytest.approx(math.log(12) / 4, abs=0.025)
    assert t_units - t_line == pytest.approx(math.log(12) / 2, abs=0.04)


def test_command_timeout_while_running_latches_error_in_pdu_ncu_and_tcu(acu):
    a = acu()
    a.command = dbc.encode_steering(10.0, 0.0, 0.0)
    a.first(_running)
    a.command = None
    a.first(lambda s: s.pdu.mode == UnitMode.ERROR)
    assert 0.29 < a.t - a.last_command_t <= 0.3 + 0.01 + 0.011   # within a step and a PDU loop of 300 ms
    a.run_until(a.t + 0.1)
    assert a.sim.ncu.mode == a.sim.tcu.mode == UnitMode.ERROR
    assert not a.sim.pdu.relay and a.sim.throttle_pct == 0.0
    assert a.of(1285)[-1][1] == b"\x00\x00\x00"
    a.command = bytes(6)
    a.run_until(a.t + 2.0)
    assert a.sim.pdu.mode == UnitMode.ERROR   # latched


def test_a_lost_source_in_standby_is_only_released(acu):
    a = acu(options=DbwOptions(operator_reaction_s=1e9))
    a.command = bytes(6)
    a.first(lambda s: s.pdu.relay)
    a.command = None
    a.run_until(a.t + 0.5)
    assert a.sim.pdu.mode == UnitMode.STANDBY and a.sim.pdu.latch.source == CommandSource.NONE
    assert a.sim.ncu.mode == UnitMode.STANDBY and a.of(1285)[-1][1] == b"\x01\x00\x00"


def test_rc_and_acu_commanding_at_once_is_an_error_everywhere(acu):
    a = acu(operator=["rc:on@2s"])
    a.command = bytes(6)
    a.first(lambda s: s.pdu.mode == UnitMode.ERROR, limit=3.0)
    a.run_until(a.t + 0.1)
    assert a.sim.ncu.mode == a.sim.tcu.mode == UnitMode.ERROR


def test_rc_alone_can_take_the_boat_into_external_mode(acu):
    a = acu(operator=["rc:on@0.5s"], options=DbwOptions(rc_sticks=(20.0, 0.0, -10.0)))
    a.first(_running, limit=6.0)
    assert a.sim.pdu.latch.source == CommandSource.RCU
    a.run_until(a.t + 1.0)
    assert a.sim.throttle_pct == pytest.approx(20.6) and a.sim.steering_deg == pytest.approx(-10.0, abs=0.6)


def test_tcu_applies_the_1_03_calibration_only_while_running(acu):
    a = acu(options=DbwOptions(operator_reaction_s=1e9))
    a.command = dbc.encode_steering(50.0, 0.0, 0.0)
    a.run_until(2.0)
    assert a.sim.throttle_pct == 0.0
    a.sim.operator.engage(a.sim.pdu.relay)
    a.first(_running)
    a.run_until(a.t + 0.05)
    assert a.sim.throttle_pct == pytest.approx(51.5)
    a.command = dbc.encode_steering(99.0, 40.0, 0.0)
    a.run_until(a.t + 0.05)
    assert a.sim.throttle_pct == 100.0 and a.sim.reverse_pct == pytest.approx(41.2)


def test_ncu_steers_the_nozzle_and_logs_the_lagging_measured_angle(acu):
    a = acu()
    a.command = bytes(6)
    a.first(_running)
    a.command = dbc.encode_steering(0.0, 0.0, 15.0)
    a.run_until(a.t + 0.06)
    moving = a.sim.steering_deg
    assert 0 < moving < 15
    a.run_until(a.t + 1.5)
    assert a.sim.steering_deg == pytest.approx(15.0, abs=0.6)
    log = a.of(965)
    assert _gap_ms(log) == {34}
    assert dbc.decode_log1ncu(log[-1][1]) == pytest.approx((a.sim.ncu.actuator.measured_deg, 15.0), abs=0.01)


def _gap_ms(frames) -> set[int]:
    last = frames[-20:]
    return {round((b[0] - a[0]) * 1000) for a, b in zip(last, last[1:])}


def test_ncu_holds_the_nozzle_when_12v_auto_is_off(acu):
    a = acu(options=DbwOptions(operator_reaction_s=1e9))
    a.command = dbc.encode_steering(0.0, 0.0, 15.0)
    a.run_until(3.0)
    assert a.sim.steering_deg == 0.0


def test_simulated_ncu_honours_config_ncu_at_its_next_motor_configuration(acu):
    a = acu()
    a.send(641, dbc.encode_config_ncu(2, 2500))
    a.command = bytes(6)
    a.first(_running)
    assert a.sim.ncu.motor_config["MAX_ACCELERATION"] == 2500
    slow = acu(options=DbwOptions(ncu_honours_config=False))
    slow.send(641, dbc.encode_config_ncu(0, 0))
    slow.command = bytes(6)
    slow.first(_running)
    assert slow.sim.ncu.motor_config["MAX_CURRENT"] == 255   # like the boat's firmware: ignored
    for x in (a, slow):
        x.command = dbc.encode_steering(0.0, 0.0, 15.0)
        x.run_until(x.t + 0.1)
    assert a.sim.steering_deg < slow.sim.steering_deg


def test_ncu_with_zero_motor_current_cannot_move_the_nozzle(acu):
    a = acu()
    a.send(641, dbc.encode_config_ncu(0, 0))
    a.command = dbc.encode_steering(0.0, 0.0, 10.0)
    a.first(_running)
    a.run_until(a.t + 1.0)
    assert a.sim.steering_deg == 0.0


def test_real_bus_oddities_are_the_default(acu):
    a = acu()
    a.run_until(1.0)
    ids = {i for _, i, _ in a.frames}
    assert {1283, 35, 963, 1286, 1319}.isdisjoint(ids)
    assert {39, 1287, 1284, 1285, 1282, 965, 996} <= ids
    assert all(99 <= g <= 112 for g in _gap_ms(a.of(39)))   # 100 ms timer in a ~10 ms loop


def test_oddities_can_be_switched_off(acu):
    a = acu(options=DbwOptions(pdu_transmits=True, ucu_transmits=True, ocu_sends_39=False, ocu_flood_on_bus=True))
    a.command = bytes(6)
    a.first(_running)
    a.run_until(a.t + 0.2)
    assert a.of(35)[-1][1] == b"\x01" and a.of(1283)[-1][1] == b"\x01\x00\x02"
    assert a.of(1286) and not a.of(39)
    ticks = [t for t, _ in a.of(1319) if t > a.t - 1.0]
    assert 850 <= len(ticks) <= 950


@pytest.mark.parametrize("seed", [1, 2])
def test_the_ocu_flood_overwrites_frames_in_the_pdu_ring_yet_it_stays_running(acu, seed):
    a = acu(seed=seed)
    a.command = bytes(6)
    a.first(_running)
    a.run_until(a.t + 10.0)
    assert a.sim.pdu.mode == UnitMode.RUNNING
    assert len(a.sim.pdu.lost_frames) > 5   # heartbeats and 39 frames pushed out by 1319
    off = acu(seed=seed, options=DbwOptions(ocu_flood=False))
    off.command = bytes(6)
    off.first(_running)
    off.run_until(off.t + 10.0)
    assert off.sim.pdu.lost_frames == []


def test_ocu_start_is_refused_in_external_mode(acu):
    a = acu(operator=["start@0.5s", "start@6s"])
    a.command = bytes(6)
    a.run_until(7.0)
    assert [d for _, d in a.of(647)] == [b"\x07"]
    assert any(text == "DEACTIVATE EXT MODE" for _, text in a.sim.ocu.popups)


def test_ocu_shows_acu_notifications_and_buzzes_on_finished(acu):
    a = acu()
    a.run_until(0.5)
    for frame in dbc.notification_frames("HELLO#"):
        a.send(897, frame)
    a.send(673, b"\x04")
    a.run_until(1.0)
    assert a.sim.ocu.messages == ["HELLO#"]
    assert [(c, s) for _, c, s in a.sim.ucu.played] == [(1, "OCU")]  # the FINISHED tone waits for the popup beep
    a.run_until(1.2)
    a.send(711, b"\x02")
    a.run_until(1.3)
    assert [c for _, c, _ in a.sim.ucu.played] == [1, 2]


def test_ucu_plays_acu_buzzer_codes(acu):
    a = acu()
    a.send(705, b"\x04")
    a.run_until(0.1)
    a.send(705, b"\x01")   # while pattern 4 plays: not started
    a.run_until(0.2)
    assert [(c, s) for _, c, s in a.sim.ucu.played] == [(4, "ACU")]


def test_faults_silent_er_and_wrong_dlc(acu):
    a = acu(operator=["ncu:silent@1s", "tcu:er@1s", "rcu:dlc@1s"])
    a.run_until(3.0)
    assert not [t for t, _ in a.of(1285) if t > 1.0] and not [t for t, _ in a.of(965) if t > 1.0]
    assert a.of(1284)[-1][1] == b"\x00\x00\x00" and a.sim.tcu.mode == UnitMode.ERROR
    assert a.of(1282)[-1][1] == b"\x01\x00"


def test_ncu_silent_while_running_makes_the_pdu_error_after_3_s(acu):
    a = acu(operator=["ncu:silent@5s"])
    a.command = bytes(6)
    a.first(_running)
    a.run_until(5.0)
    last_heartbeat = a.of(1285)[-1][0]
    t = a.first(lambda s: s.pdu.mode == UnitMode.ERROR, limit=12.0)
    assert 3.0 < t - last_heartbeat <= 3.02
    assert not a.sim.line_on


def test_babbling_unit_floods_random_frames_on_its_id(acu):
    a = acu(operator=["tcu:babble@0.5s", "tcu:ok@1.5s"])
    a.run_until(2.0)
    babble = [d for t, d in a.of(1284) if 0.5 <= t < 1.5]
    assert len(babble) > 500 and len({len(d) for d in babble}) > 3


def test_pdu_reboot_from_the_ocu_leaves_error(acu):
    # Without the 1319 flood: with it, the single 615 frame can be pushed out of the PDU's ring,
    # which is exactly the risk the flood carries on the boat.
    a = acu(operator=["rc:on@2s", "rc:off@3s", "power:pdu-reboot@4s"], options=DbwOptions(ocu_flood=False))
    a.command = bytes(6)
    a.run_until(3.9)
    assert a.sim.pdu.mode == UnitMode.ERROR
    a.run_until(4.1)
    assert a.sim.pdu.mode == UnitMode.STANDBY


def test_same_seed_gives_the_same_bus_traffic(acu):
    runs = []
    for _ in range(2):
        a = acu(operator=["start@1s"], seed=5)
        a.command = bytes(6)
        a.run_until(4.0)
        runs.append(a.frames)
    assert runs[0] == runs[1]


def test_step_refuses_time_going_backwards(acu):
    a = acu()
    a.run_until(1.0)
    with pytest.raises(ValueError, match="backwards"):
        a.sim.step(0.5)


def test_operator_script_entries_parse_in_time_order():
    events = parse_script(["takeover@120s", "start@5s,ncu:silent@1min", "engage@500ms"])
    assert [(e.t, e.action, e.arg, e.unit) for e in events] == [
        (0.5, "engage", None, None), (5.0, "start", None, None), (60.0, "fault", "silent", "ncu"),
        (120.0, "takeover", None, None)]
    assert parse_event("start:3@2").arg == "3" and parse_event("tcu:babbling@1s").arg == "babble"


@pytest.mark.parametrize("entry, reason", [
    ("takeover", "expected 'action@time'"),
    ("takeover@soon", "is not like"),
    ("jump@5s", "unknown action 'jump'"),
    ("ncu:melt@5s", "unit fault must be one of"),
    ("start:9@1s", "slot must be 0..7"),
    ("log:maybe@1s", "log:start or log:stop"),
    ("power:explode@1s", "power option"),
    ("takeover:now@1s", "takes no argument"),
    ("a@1s@2s", "expected 'action@time'"),
])
def test_bad_operator_script_entries_say_what_is_wrong(entry, reason):
    with pytest.raises(OperatorScriptError, match=reason):
        parse_event(entry)


def test_after_a_takeover_a_still_commanding_acu_is_latched_again_but_the_operator_decides(acu):
    a = acu(operator=["takeover@5s", "engage@9s"])
    a.command = bytes(6)
    a.first(_running)
    a.run_until(5.0)
    a.first(lambda s: s.pdu.mode == UnitMode.STANDBY, limit=6.0)
    a.first(lambda s: s.pdu.mode == UnitMode.ENABLED, limit=7.0)   # relay on again (rule 4, then 1)
    a.run_until(8.9)
    assert not a.sim.line_on and a.sim.pdu.mode == UnitMode.ENABLED
    a.first(_running, limit=11.0)


def test_step_refuses_a_time_that_is_not_a_number(acu):
    a = acu()
    with pytest.raises(ValueError, match="not a number"):
        a.sim.step(float("nan"))


def test_a_fault_on_a_unit_that_is_not_fitted_is_logged_not_raised(acu):
    a = acu(operator=["rcu:silent@0.1s"], options=DbwOptions(rcu_present=False))
    a.run_until(0.5)
    assert not a.of(1282) and any("not fitted" in text for _, text in a.sim.log)


def test_ocu_shows_a_silent_unit_as_nc_after_three_to_four_seconds_and_buzzes(acu):
    a = acu(operator=["tcu:silent@2s"])
    a.run_until(2.0)
    last = a.of(1284)[-1][0]
    a.first(lambda s: s.ocu.shown_states["TCU"] == UnitState.NC, limit=8.0)
    assert 3.0 < a.t - last <= 4.0 + 0.02
    assert any(text == "TCU NC" for _, text in a.sim.ocu.popups)
    a.run_until(a.t + 0.1)
    assert (1, "OCU") in [(c, s) for _, c, s in a.sim.ucu.played]


def test_pdu_shutdown_from_the_ocu_powers_everything_off(acu):
    a = acu(operator=["power:pdu-shutdown@1s"], options=DbwOptions(ocu_flood=False))
    a.run_until(1.5)
    quiet_from = len(a.frames)
    a.run_until(3.0)
    assert a.frames[quiet_from:] == [] and not a.sim.pdu.relay


def test_power_menu_is_blocked_while_12v_auto_is_on(acu):
    a = acu(operator=["power:pdu-reboot@6s"], options=DbwOptions(ocu_flood=False))
    a.command = bytes(6)
    a.run_until(7.0)
    assert not a.of(615) and any(text == "POWER MENU BLOCKED" for _, text in a.sim.ocu.popups)
    assert _running(a.sim)


def test_random_frames_on_the_bus_never_crash_the_units(acu):
    import random

    rng = random.Random(11)
    a = acu()
    for k in range(300):
        for _ in range(10):
            a.send(rng.randrange(2048), bytes(rng.randrange(256) for _ in range(rng.randrange(9))))
        a.run_until(a.t + 0.01)
    assert a.sim.ocu.local_state in set(ScenarioState)
