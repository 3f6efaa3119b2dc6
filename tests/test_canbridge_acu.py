"""The ACU bridge on a real python-can virtual bus, against a plain peer that sends and reads bytes."""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field

import can
import pytest

from canbridge.acu import AcuBridge, hvp_value
from canbridge.bus import open_bus
from marv_autopilot.core.mission.sequencer import MissionState
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, CommandSource, ScenarioState, UnitState
from marv_autopilot.wire import dbc


@dataclass
class Out:
    """The vehicle output the bridge reads, driven by hand."""

    command: ActuatorCommand = field(default_factory=ActuatorCommand)
    want_control: bool = False
    armed: bool = False
    mission_state: int = 2
    mission_seq: int = 0
    mission_total: int = 0
    failsafe: bool = False
    wp_dist: float = 0.0

    @property
    def scenario_state(self) -> int:
        """What the vehicle would give: the one mapping, from the fields driven by hand."""
        return ScenarioState.of(self.want_control, self.armed, self.failsafe,
                                self.mission_state == MissionState.COMPLETE)


class Rig:
    """A bridge and a peer on one virtual channel; frames carry simulated time."""

    def __init__(self, **bridge_kwargs) -> None:
        channel = f"acu-{uuid.uuid4().hex}"
        self.bus = open_bus("virtual", channel, preserve_timestamps=True)
        self.peer = open_bus("virtual", channel, preserve_timestamps=True)
        self.params = ParamStore()
        self.bridge = AcuBridge(self.bus, self.params, **bridge_kwargs)
        self.frames: list[tuple[float, int, bytes]] = []

    def send(self, frame_id: int, data: bytes, t: float = 0.0) -> None:
        self.peer.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, timestamp=t))

    def run(self, t0: float, t1: float, out: Out, dt: float = 0.01, feed=None) -> None:
        k = 0
        while True:
            t = round(t0 + k * dt, 9)
            if t > t1 + 1e-9:
                break
            if feed:
                feed(self, t)
            self.bridge.poll(t)
            self.bridge.tick(t, out)
            self.collect()
            k += 1

    def collect(self) -> None:
        while (m := self.peer.recv(timeout=0)) is not None:
            self.frames.append((m.timestamp, m.arbitration_id, bytes(m.data)))

    def of(self, frame_id: int) -> list[tuple[float, bytes]]:
        return [(t, d) for t, i, d in self.frames if i == frame_id]

    def close(self) -> None:
        self.bus.shutdown()
        self.peer.shutdown()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def _heartbeats(rig: Rig, t: float) -> None:
    if round(t * 100) % 50 == 0:
        rig.send(1285, b"\x01\x00\x02", t)
        rig.send(1284, b"\x01\x00\x02", t)


def _periods(times: list[float]) -> set[float]:
    return {round(b - a, 6) for a, b in zip(times, times[1:])}


def test_heartbeat_is_01_00_every_100_ms(rig):
    rig.run(0, 1.0, Out())
    hb = rig.of(1281)
    assert all(d == b"\x01\x00" for _, d in hb)
    assert _periods([t for t, _ in hb]) == {0.1}


def test_no_steering_command_while_the_vehicle_does_not_want_control(rig):
    rig.run(0, 1.0, Out())
    assert rig.of(33) == []


def test_zero_commands_at_the_idle_rate_while_waiting_for_12v_auto(rig):
    out = Out(command=ActuatorCommand(40.0, 10.0), want_control=True)
    rig.run(0, 2.0, out)
    cmds = rig.of(33)
    assert all(d == bytes(6) for _, d in cmds)
    assert _periods([t for t, _ in cmds]) == {0.1}


def test_commands_at_the_command_rate_once_12v_auto_is_on(rig):
    out = Out(command=ActuatorCommand(40.0, -10.0), want_control=True)
    rig.send(39, b"\x01")
    rig.run(0, 1.0, out)
    assert rig.bridge.status.auto_12v
    cmds = rig.of(33)
    assert all(d == dbc.encode_steering(40.0, 0.0, -10.0) for _, d in cmds)
    assert _periods([t for t, _ in cmds]) == {0.02}


def test_command_rate_follows_the_parameter(rig):
    rig.params.set("MARV_CAN_CMD_HZ", 25, persist=False)
    rig.send(35, b"\x01")
    rig.run(0, 1.0, Out(want_control=True), dt=0.01)
    assert _periods([t for t, _ in rig.of(33)]) == {0.04}


def test_non_finite_or_out_of_range_commands_are_sent_safe(rig):
    rig.send(39, b"\x01")
    out = Out(command=ActuatorCommand(float("nan"), 5.0), want_control=True)
    rig.run(0, 0.1, out)
    assert rig.of(33)[-1][1] == bytes(6) and rig.bridge.counters["bad_command"] > 0
    out.command = ActuatorCommand(150.0, 400.0, -3.0)
    rig.run(0.11, 0.2, out)
    assert rig.of(33)[-1][1] == dbc.encode_steering(100.0, 0.0, 327.67)


def test_12v_auto_follows_35_and_39_alike(rig):
    rig.send(39, b"\x01")
    rig.bridge.poll(0.0)
    assert rig.bridge.status.auto_12v
    rig.send(35, b"\x00")
    rig.bridge.poll(0.01)
    assert not rig.bridge.status.auto_12v


def test_unit_heartbeats_set_states_and_sources_then_nc_after_silence(rig):
    rig.send(1285, b"\x01\x00\x02")
    rig.send(1284, b"\x00\x00\x00")
    rig.send(1287, b"\x01\x00")
    rig.bridge.poll(1.0)
    st = rig.bridge.status
    assert st.units["NCU"] == UnitState.OK and st.sources["NCU"] == CommandSource.ACU
    assert st.units["TCU"] == UnitState.ER and st.units["OCU"] == UnitState.OK
    assert st.units["PDU"] == UnitState.NC  # never heard (silent on the boat)
    rig.bridge.poll(4.0)
    assert st.units["NCU"] == UnitState.OK
    rig.bridge.poll(4.01)
    assert st.units["NCU"] == UnitState.NC and "NCU" not in st.sources
    kinds = [(e.kind, e.unit, e.value) for e in rig.bridge.drain_events()]
    assert ("unit", "NCU", int(UnitState.NC)) in kinds and ("source", "NCU", 2) in kinds


def test_nc_timeout_follows_the_parameter(rig):
    rig.params.set("MARV_CAN_NC_MS", 1000, persist=False)
    rig.send(1285, b"\x01\x00\x00")
    rig.bridge.poll(0.0)
    rig.bridge.poll(1.01)
    assert rig.bridge.status.units["NCU"] == UnitState.NC


def test_measured_steering_comes_from_log1ncu(rig):
    rig.send(965, dbc.encode_log1ncu(-3.5, 4.25))
    rig.bridge.poll(0.0)
    assert rig.bridge.status.steering_measured_deg == pytest.approx(-3.5)
    assert rig.bridge.steering_ref_deg == pytest.approx(4.25)


def test_log_frames_are_decoded_with_the_dbc(rig):
    rig.send(996, dbc.encode(996, {"log2TCU_ApsRawIn": 658, "log2TCU_RpsRawIn": 688, "log2TCU_FcRawIn": 594,
                                    "log2TCU_ApsIn": 0, "log2TCU_RpsIn": 0, "log2TCU_FcIn": 1,
                                    "log2TCU_Status": 1}))
    rig.bridge.poll(0.0)
    assert rig.bridge.logs["log2TCU"]["log2TCU_ApsRawIn"] == 658


def test_malformed_frames_are_counted_and_ignored(rig):
    rig.send(1285, b"\x01")             # wrong DLC
    rig.send(39, b"\x01\x00")           # wrong DLC
    rig.send(0x123, b"\x00")            # unknown id
    rig.send(1285, b"\x07\x00\x02")     # status out of range
    rig.send(dbc.OCU_LOOP_TICK, b"\x04")
    rig.peer.send(can.Message(arbitration_id=0x1ABCDE, data=b"", is_extended_id=True))
    rig.peer.send(can.Message(arbitration_id=39, is_remote_frame=True, is_extended_id=False))
    rig.bridge.poll(0.0)
    c = rig.bridge.counters
    assert (c["wrong_dlc"], c["unknown_id"], c["bad_value"], c["ignored"], c["unexpected_format"]) == (2, 1, 1, 1, 2)
    st = rig.bridge.status
    assert st.units["NCU"] == UnitState.NC and not st.auto_12v


def test_start_request_from_the_ocu_is_handed_to_the_vehicle_when_tcu_and_ncu_are_ok(rig):
    rig.send(1285, b"\x01\x00\x00")
    rig.send(1284, b"\x01\x00\x00")
    rig.send(647, b"\x07")
    rig.bridge.poll(0.0)
    assert rig.bridge.status.start_requested == 7


def test_start_request_is_refused_with_the_real_notification_when_a_unit_is_not_ok(rig):
    rig.send(1285, b"\x01\x00\x00")
    rig.send(647, b"\x07")
    rig.bridge.poll(0.0)
    rig.collect()
    assert rig.bridge.status.start_requested is None
    text = b"".join(d[1:] for _, d in rig.of(897)).decode()
    assert text.startswith("COULD NOT#START# #NODE#STATUS:# #TCU: NC#NCU: OK#")
    assert [e.kind for e in rig.bridge.drain_events()][-1] == "start_refused"


def test_start_request_beyond_the_eight_slots_is_counted_not_raised(rig):
    rig.send(647, b"\x09")
    rig.bridge.poll(0.0)
    assert rig.bridge.status.start_requested is None and rig.bridge.counters["bad_value"] == 1


def test_reset_power_and_log_requests_are_reported(rig):
    rig.send(679, b"\x01")
    rig.send(583, b"\x02")
    rig.send(615, b"\x00")
    rig.send(743, b"\x01")
    rig.bridge.poll(0.0)
    assert rig.bridge.status.reset_requested and rig.bridge.power_request == 2 and rig.bridge.logging
    assert [e.kind for e in rig.bridge.drain_events()] == ["reset", "power_acu", "power_pdu", "log"]


@pytest.mark.parametrize("want, armed, failsafe, finished, expected", [
    (False, False, False, False, ScenarioState.STOPPED),
    (False, True, True, True, ScenarioState.STOPPED),
    (True, False, False, False, ScenarioState.WAITING),
    (True, True, False, False, ScenarioState.EXECUTING),
    (True, True, True, False, ScenarioState.FAULT),
    (True, False, True, False, ScenarioState.FAULT),   # a failsafe while waiting for 12 V Auto
    (True, True, False, True, ScenarioState.FINISHED),
    (True, False, False, True, ScenarioState.FINISHED),
])
def test_scenario_state_maps_the_vehicle_like_the_ros_handler(want, armed, failsafe, finished, expected):
    assert ScenarioState.of(want, armed, failsafe, finished) == expected


def test_the_bridge_sends_the_vehicles_own_scenario_state(rig):
    @dataclass
    class VehicleOut(Out):
        scenario_state: int = int(ScenarioState.FINISHED)

    rig.run(0, 0.05, VehicleOut(want_control=True))
    assert rig.of(673)[-1][1] == b"\x04"
    rig.run(0.06, 0.1, VehicleOut(want_control=True, scenario_state=9))   # nonsense: the mapping decides
    assert rig.of(673)[-1][1] == b"\x00" and rig.bridge.counters["bad_scenario_state"] > 0


def test_a_failsafe_while_waiting_for_12v_auto_is_sent_as_fault(rig):
    rig.run(0, 0.05, Out(want_control=True, failsafe=True))
    assert not rig.bridge.status.auto_12v and rig.of(673)[-1][1] == bytes([ScenarioState.FAULT])


def test_state_scenario_every_100_ms_and_at_once_on_change(rig):
    out = Out()
    rig.run(0, 0.5, out)
    out.want_control = True
    rig.run(0.51, 1.0, out)
    states = rig.of(673)
    assert states[0] == (0.0, b"\x03") and (0.51, b"\x00") in states
    assert _periods([t for t, d in states if d == b"\x03"]) == {0.1}


def test_scenario_header_and_progress_for_the_ocu_menu(rig):
    out = Out(want_control=True, mission_seq=3, mission_total=12)
    rig.run(0, 1.0, out)
    cfg = rig.of(929)
    assert cfg[0][1] == dbc.scenario_config_frame(7, 0, "WP_NAV")
    progress = [t for t, d in cfg if d == dbc.scenario_config_frame(7, 1, "3/12")]
    assert _periods(progress) == {0.2}


def test_system_time_is_seconds_since_local_midnight_every_200_ms():
    rig = Rig(day_start_s=45296.0)
    try:
        rig.run(0, 1.0, Out())
        times = rig.of(737)
        assert times[0][1] == bytes.fromhex("0000B0F0") and times[-1][1] == dbc.encode_system_time(45297)
        assert _periods([t for t, _ in times]) == {0.2}
    finally:
        rig.close()


def test_logging_starts_with_a_scenario_and_stops_at_its_end_with_marker_counting_intervals(rig):
    out = Out()
    rig.run(0, 0.6, out)
    assert rig.of(769)[-1][1] == b"\xff" and rig.of(801)[-1][1] == b"\x00"
    out.want_control = True
    rig.run(0.61, 1.0, out)
    assert rig.bridge.logging_marker == 0 and rig.of(801)[-1][1] == b"\x01"
    out.want_control = False
    rig.run(1.01, 1.5, out)
    out.want_control = True
    rig.run(1.51, 2.0, out)
    assert rig.bridge.logging_marker == 1
    assert (0.61, b"\x00") in rig.of(769) and (1.51, b"\x01") in rig.of(769)


def test_notification_is_ten_frames_and_at_most_one_per_second(rig):
    rig.bridge.poll(10.0)
    assert rig.bridge.notify("Waypoint 3 reached")
    assert not rig.bridge.notify("too soon")
    rig.bridge.poll(11.0)
    assert rig.bridge.notify("again")
    rig.collect()
    frames = rig.of(897)
    assert len(frames) == 20 and [d[0] for _, d in frames[:10]] == list(range(10))
    assert b"".join(d[1:] for _, d in frames[:10]).rstrip() == b"WAYPOINT 3#REACHED#"
    assert rig.bridge.counters["notify_dropped"] == 1


def test_buzzer_codes_are_checked_and_rate_limited(rig):
    with pytest.raises(ValueError, match="1..4"):
        rig.bridge.buzzer(7)
    assert rig.bridge.buzzer(2) and not rig.bridge.buzzer(1)
    rig.collect()
    assert [d for _, d in rig.of(705)] == [b"\x02"]


def test_ins_update_sends_each_status_frame_once(rig):
    rig.bridge.ins_update(4, hvp_value(True, True, False))
    rig.collect()
    assert [d for _, d in rig.of(833)] == [b"\x04"] and [d for _, d in rig.of(865)] == [bytes((110,))]
    with pytest.raises(ValueError):
        rig.bridge.ins_update(9, 111)
    with pytest.raises(ValueError):
        rig.bridge.ins_update(4, 112)
    for mode, hvp in ((4.5, 111), ([4], 111), (4, None), (4, {111})):   # not status values at all
        with pytest.raises(ValueError):
            rig.bridge.ins_update(mode, hvp)


def test_ncu_config_at_every_12v_auto_rise_and_when_its_parameters_change(rig):
    rig.send(39, b"\x01")
    rig.bridge.poll(0.0)
    rig.send(39, b"\x00")
    rig.bridge.poll(0.1)
    rig.send(39, b"\x01")
    rig.bridge.poll(0.2)
    rig.collect()
    expected = [dbc.encode_config_ncu(0, 255), dbc.encode_config_ncu(1, 200), dbc.encode_config_ncu(2, 25000)]
    assert [d for _, d in rig.of(641)] == expected * 2
    rig.params.set("MARV_NCU_ACCEL", 50000, persist=False)
    rig.bridge.tick(0.3, Out())
    rig.collect()
    assert [d for _, d in rig.of(641)][-1] == dbc.encode_config_ncu(2, 50000)


def test_send_failure_marks_the_bus_down_and_never_raises(rig):
    rig.bus.shutdown()
    rig.bridge.tick(0.0, Out())
    rig.bridge.poll(0.01)
    assert not rig.bridge.status.bus_ok and rig.bridge.counters["send_error"] > 0


def test_random_frames_never_crash_the_bridge_and_are_all_accounted_for(rig):
    import random

    rng = random.Random(7)
    ids = [33, 34, 35, 39, 583, 615, 641, 647, 679, 743, 775, 963, 964, 965, 996, 1281, 1282, 1283, 1284,
           1285, 1286, 1287, 1319, 0x7FF, 0]
    n = 3000
    for k in range(n):
        frame_id = rng.choice(ids) if rng.random() < 0.9 else rng.randrange(2048)
        rig.send(frame_id, bytes(rng.randrange(256) for _ in range(rng.randrange(9))), k * 0.001)
    rig.bridge.poll(3.0)
    rig.bridge.tick(3.0, Out(want_control=True))
    c = rig.bridge.counters
    assert sum(c[k] for k in ("rx", "wrong_dlc", "unknown_id", "ignored", "bad_value", "undecodable")) == n


def test_log1pdu_gives_the_pdu_power_and_its_silence_takes_it_away(rig):
    frame = dbc.encode(dbc.LOG1_PDU, {"log1PDU_AcuCurrent": 2000, "log1PDU_DbIntCurrent": 250,
                                          "log1PDU_DbExtCurrent": 150, "log1PDU_DbIntAutoCurrent": 800,
                                          "log1PDU_DbExtAutoCurrent": 300, "log1PDU_IntTemp": 34})
    assert rig.bridge.status.pdu_power is None   # the boat's PDU keeps its CAN silent: absent
    rig.run(0.0, 0.5, Out(), feed=lambda r, t: r.send(dbc.LOG1_PDU, frame, t) if round(t * 100) % 10 == 0 else None)
    power = rig.bridge.status.pdu_power
    assert power.total_ma == 3500 and power.temperature_c == 34 and power.acu_ma == 2000
    rig.run(0.51, 1.6, Out())
    assert rig.bridge.status.pdu_power is None
