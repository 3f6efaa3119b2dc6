"""The ACU bridge against the simulated DbW units on one python-can bus, in lockstep.

The vehicle side is driven by hand: a small state machine below plays the part of
``marv_autopilot.core.vehicle`` (consume the OCU's start, want control, run the mission, finish).
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field

import can
import pytest

from canbridge.acu import AcuBridge
from canbridge.bus import open_bus
from marv_autopilot.app.clock import LockstepClock
from marv_autopilot.core.mission.sequencer import MissionState
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, CommandSource, ScenarioState, UnitState
from sitl.canbus import SimBus
from sitl.dbw import DbwOptions, DbwSimulation, UnitMode

DT = 0.02


@dataclass
class Out:
    command: ActuatorCommand = field(default_factory=ActuatorCommand)
    want_control: bool = False
    armed: bool = False
    mission_state: int = 2
    mission_seq: int = 0
    mission_total: int = 4
    failsafe: bool = False
    wp_dist: float = 123.4

    @property
    def scenario_state(self) -> int:
        return ScenarioState.of(self.want_control, self.armed, self.failsafe,
                                self.mission_state == MissionState.COMPLETE)


class Boat:
    """Bridge + simulated units + a hand-driven vehicle output, stepped by a LockstepClock."""

    def __init__(self, operator=(), options: DbwOptions | None = None, mission_s: float = 20.0,
                 interface: str = "virtual") -> None:
        channel = f"e2e-{uuid.uuid4().hex}"
        if interface == "virtual":   # python-can's own
            self.acu_bus, self.sim_bus, self.spy = (open_bus("virtual", channel, preserve_timestamps=True)
                                                    for _ in range(3))
        else:                        # the SITL's
            self.acu_bus, self.sim_bus, self.spy = (SimBus(channel, preserve_timestamps=True) for _ in range(3))
        self.bridge = AcuBridge(self.acu_bus, ParamStore())
        self.sim = DbwSimulation(self.sim_bus, seed=1, options=options, operator=operator)
        self.clock = LockstepClock()
        self.out = Out()
        self.mission_s = mission_s
        self.executing_since: float | None = None
        self.history: list[tuple[float, ScenarioState, bool]] = []
        self._spied: list[tuple[float, int, bytes]] = []

    def vehicle(self, t: float) -> None:
        st, out = self.bridge.status, self.out
        if st.start_requested is not None:
            st.start_requested = None
            out.want_control, out.mission_state, out.mission_seq = True, MissionState.ACTIVE, 1
        if out.want_control and not out.armed and st.auto_12v:
            out.armed = True
        if out.armed and not st.auto_12v:      # takeover: disarm, mission pauses where it was
            out.armed, out.want_control, out.command = False, False, ActuatorCommand()
        if out.armed and out.mission_state == MissionState.ACTIVE:
            self.executing_since = self.executing_since if self.executing_since is not None else t
            out.command = ActuatorCommand(35.0, 8.0)
            out.mission_seq = 1 + min(3, int((t - self.executing_since) / (self.mission_s / 3)))
            if t - self.executing_since >= self.mission_s:
                out.mission_state, out.command = MissionState.COMPLETE, ActuatorCommand(0.0, 8.0)
        unit_bad = any(st.units[u] != UnitState.OK for u in ("NCU", "TCU"))
        out.failsafe = out.armed and unit_bad

    def run_until(self, t_end: float) -> None:
        while self.clock.now() < t_end - 1e-9:
            self.clock.wait_until(round(self.clock.now() + DT, 9))
            t = self.clock.now()
            self.sim.step(t)
            self.bridge.poll(t)
            self.vehicle(t)
            self.bridge.tick(t, self.out)
            self.history.append((t, self.bridge.scenario, self.bridge.status.auto_12v))

    def first(self, predicate, limit: float = 60.0) -> float:
        while not predicate(self):
            if self.clock.now() > limit:
                raise AssertionError("condition never held")
            self.run_until(self.clock.now() + DT)
        return self.clock.now()

    def frames(self) -> list[tuple[float, int, bytes]]:
        """Every frame seen so far by a third bus on the channel."""
        while (m := self.spy.recv(timeout=0)) is not None:
            self._spied.append((m.timestamp, m.arbitration_id, bytes(m.data)))
        return self._spied

    def spied(self, frame_id: int) -> list[tuple[float, bytes]]:
        """Every frame with this id seen so far by a third bus on the channel."""
        return [(t, d) for t, i, d in self.frames() if i == frame_id]

    def close(self) -> None:
        for b in (self.acu_bus, self.sim_bus, self.spy):
            b.shutdown()


@pytest.fixture
def boat():
    made = []

    def make(*args, **kwargs) -> Boat:
        b = Boat(*args, **kwargs)
        made.append(b)
        return b

    yield make
    for b in made:
        b.close()


def _states(history) -> list[ScenarioState]:
    seq = []
    for _, s, _ in history:
        if not seq or seq[-1] != s:
            seq.append(s)
    return seq


def test_start_from_the_ocu_runs_waiting_external_mode_executing_then_finished(boat):
    b = boat(operator=["start@2s"], mission_s=15.0)
    b.run_until(1.0)
    assert b.bridge.status.units["NCU"] == b.bridge.status.units["TCU"] == UnitState.OK
    t_exec = b.first(lambda x: x.bridge.scenario == ScenarioState.EXECUTING)
    assert 2.0 < t_exec < 5.5                       # relay, blue press, 12 V Auto filters, OCU indicator
    b.first(_running_everywhere, limit=t_exec + 1.5)  # the OCU indicator is faster than the units' filters
    assert b.sim.pdu.latch.source == CommandSource.ACU
    b.first(lambda x: x.bridge.scenario == ScenarioState.FINISHED)
    assert _states(b.history) == [ScenarioState.STOPPED, ScenarioState.WAITING, ScenarioState.EXECUTING,
                                  ScenarioState.FINISHED]
    b.run_until(b.clock.now() + 2.0)
    assert b.sim.ocu.local_state == ScenarioState.FINISHED and b.sim.ocu.menu == {7: "WP_NAV"}
    assert b.sim.ocu.progress[7] == "4/4" and b.sim.ocu.logging_state == 0
    assert b.sim.ocu.data_headers[7, 2] == "WP DIST" and b.sim.ocu.data[7, 2] == "123"
    assert (3, "OCU") in [(c, s) for _, c, s in b.sim.ucu.played]
    assert _running_everywhere(b) and b.sim.throttle_pct == 0.0   # zeros until the operator takes back
    assert b.sim.steering_deg == pytest.approx(8.0, abs=0.6)


def _running_everywhere(b: Boat) -> bool:
    return b.sim.pdu.mode == b.sim.ncu.mode == b.sim.tcu.mode == UnitMode.RUNNING


def test_throttle_and_steering_reach_the_dynamics_outputs_while_executing(boat):
    b = boat(operator=["start@1s"])
    b.first(_running_everywhere)
    b.run_until(b.clock.now() + 1.5)
    assert b.sim.throttle_pct == pytest.approx(35.0 * 1.03)
    assert b.sim.steering_deg == pytest.approx(8.0, abs=0.6)
    assert b.bridge.status.steering_measured_deg == pytest.approx(8.0, abs=0.6)


def test_operator_takeover_mid_run_drops_12v_auto_and_the_bridge_sees_it_at_once(boat):
    b = boat(operator=["start@1s", "takeover@12s"], mission_s=60.0)
    b.run_until(11.9)
    assert b.bridge.scenario == ScenarioState.EXECUTING and b.out.armed
    b.run_until(12.0)
    t_auto_off = b.first(lambda x: not x.bridge.status.auto_12v)
    frames = b.spied(39)
    t_first_zero = min(t for t, d in frames if d == b"\x00" and t >= 12.0)
    assert t_auto_off == pytest.approx(t_first_zero, abs=DT + 1e-6)   # the first 39 = 0 frame, no later
    assert t_auto_off - 12.0 <= 0.32                                    # 200 ms indicator + one 39 period
    assert not b.out.armed and b.bridge.scenario == ScenarioState.STOPPED
    b.run_until(14.0)
    assert b.sim.pdu.mode == b.sim.ncu.mode == b.sim.tcu.mode == UnitMode.STANDBY
    assert b.sim.throttle_pct == 0.0 and b.out.mission_seq >= 1      # mission paused where it was
    assert b.bridge.status.sources["NCU"] == CommandSource.NONE
    b.run_until(19.5)
    assert b.sim.ocu.progress[7] == "--"   # the OCU clears the display 5 s after STOPPED


def test_red_button_is_a_takeover_too(boat):
    b = boat(operator=["start@1s", "redbutton@8s"])
    b.run_until(8.0)
    b.first(lambda x: not x.bridge.status.auto_12v)
    assert b.clock.now() - 8.0 <= 0.32 and not b.out.armed


def test_ncu_silent_is_nc_in_the_bridge_after_3_s_and_the_pdu_drops_external_mode(boat):
    b = boat(operator=["start@1s", "ncu:silent@10s"], mission_s=60.0)
    b.run_until(10.0)
    last = max(t for t, _ in b.spied(1285))
    t_nc = b.first(lambda x: x.bridge.status.units["NCU"] == UnitState.NC)
    assert 3.0 < t_nc - last <= 3.0 + 2 * DT + 1e-6   # seen at the next poll, NC at the first poll after 3 s
    assert b.out.failsafe                       # the vehicle sees the failure from the status
    b.first(lambda x: x.sim.pdu.mode == UnitMode.ERROR)   # PDU's own 3 s monitor, rule 8
    b.first(lambda x: not x.bridge.status.auto_12v)
    assert not b.out.armed


def test_rc_and_acu_commanding_at_once_latches_pdu_error_and_it_is_visible(boat):
    b = boat(operator=["start@1s", "rc:on@9s"], mission_s=60.0)
    b.run_until(9.0)
    assert b.bridge.scenario == ScenarioState.EXECUTING
    b.first(lambda x: x.sim.pdu.mode == UnitMode.ERROR, limit=9.5)
    b.first(lambda x: x.bridge.status.units["NCU"] == UnitState.ER and x.bridge.status.units["TCU"] == UnitState.ER,
            limit=10.0)
    b.first(lambda x: not x.bridge.status.auto_12v, limit=11.0)
    b.run_until(b.clock.now() + 3.0)
    assert b.sim.pdu.mode == UnitMode.ERROR and not b.sim.pdu.relay   # latched until a PDU reset


def test_malformed_and_unknown_frames_are_counted_and_ignored_end_to_end(boat):
    b = boat(operator=["start@1s", "tcu:dlc@6s", "tcu:ok@8s"], mission_s=60.0)
    b.run_until(5.0)
    b.spy.send(can.Message(arbitration_id=0x555, data=b"\x01\x02", is_extended_id=False, timestamp=5.0))
    b.spy.send(can.Message(arbitration_id=965, data=b"\x00", is_extended_id=False, timestamp=5.0))
    b.run_until(10.0)
    c = b.bridge.counters
    assert c["unknown_id"] == 1 and c["wrong_dlc"] >= 5     # 965 once, 2-byte TCU heartbeats
    assert b.bridge.scenario == ScenarioState.EXECUTING and b.bridge.status.units["TCU"] == UnitState.OK


def test_lockstep_runs_much_faster_than_real_time(boat):
    import time

    b = boat(operator=["start@1s"], mission_s=100.0)
    w0 = time.perf_counter()
    b.run_until(30.0)
    assert 30.0 / (time.perf_counter() - w0) > 10.0   # ~100x on an idle machine; slack for a loaded one


def test_bridge_notifications_pop_up_on_the_simulated_ocu(boat):
    b = boat()
    b.run_until(1.0)
    assert b.bridge.notify("Mission uploaded: 12 items")
    b.run_until(1.5)
    assert b.sim.ocu.messages == ["MISSION#UPLOADED:#12 ITEMS#"]
    assert (1, "OCU") in [(c, s) for _, c, s in b.sim.ucu.played]


def test_a_mission_goes_frame_for_frame_the_same_on_python_cans_virtual_bus_and_the_sitls(boat):
    runs = []
    for interface in ("virtual", "sitl"):
        b = boat(operator=["start@1s", "ncu:silent@12s", "ncu:ok@13s"], mission_s=8.0, interface=interface)
        b.run_until(25.0)
        runs.append((b.history, b.frames()))
    assert runs[0] == runs[1]
    assert ScenarioState.FINISHED in _states(runs[0][0]) and len(runs[0][1]) > 1000
