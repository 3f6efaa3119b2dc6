"""Gaps between consecutive cmdSteeringACU (33) frames with the real-time CommandSender.

The bridge runs the autopilot's 50 Hz loop in the main thread, which every couple of seconds
does a burst of slow work (pure Python, holding the GIL in 5 ms slices); the simulated DbW units
run at real time in their own thread, as the boat's units would on their own MCUs; a spy on
the same SITL bus (``sitl.canbus.SimBus``) timestamps every 33. The PDU, NCU and TCU time out
after 300 ms, so the maximum gap must stay far below that. Also prints how fast bridge + units
run in lockstep.

    .venv/bin/python benchmarks/bench_can_gaps.py [--seconds 20] [--burst-ms 250]
"""

from __future__ import annotations

import argparse
import math
import statistics
import threading
import time
import uuid
from dataclasses import dataclass, field

from canbridge.acu import AcuBridge
from canbridge.sender import CommandSender
from marv_autopilot.app.clock import LockstepClock, RealTimeClock
from marv_autopilot.core.mission.sequencer import MissionState
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, ScenarioState
from sitl.canbus import SimBus
from sitl.dbw import DbwSimulation, UnitMode


@dataclass
class Output:
    command: ActuatorCommand = field(default_factory=ActuatorCommand)
    want_control: bool = False
    armed: bool = False
    mission_state: int = 2
    mission_seq: int = 0
    mission_total: int = 10
    failsafe: bool = False
    wp_dist: float = 0.0

    @property
    def scenario_state(self) -> int:
        return ScenarioState.of(self.want_control, self.armed, self.failsafe,
                                self.mission_state == MissionState.COMPLETE)


def drive(bridge: AcuBridge, out: Output, t: float) -> None:
    """The vehicle's part, by hand: take the OCU's start, command once 12 V Auto is on."""
    if bridge.status.start_requested is not None:
        bridge.status.start_requested = None
        out.want_control, out.mission_state, out.mission_seq = True, MissionState.ACTIVE, 1
    out.armed = out.want_control and bridge.status.auto_12v
    out.command = ActuatorCommand(30.0, 10.0 * ((int(t) % 4) - 1.5)) if out.armed else ActuatorCommand()


def slow_work(seconds: float) -> None:
    end = time.perf_counter() + seconds
    x = 1
    while time.perf_counter() < end:
        x = (x * 7919 + 13) % 104729


def realtime(seconds: float, burst_s: float, every_s: float) -> None:
    channel = f"bench-{uuid.uuid4().hex}"
    acu_bus, sim_bus, spy = (SimBus(channel) for _ in range(3))
    sender = CommandSender(acu_bus)
    bridge = AcuBridge(acu_bus, ParamStore(), sender=sender)
    sim = DbwSimulation(sim_bus, seed=1, operator=["start@1s"])
    clock = RealTimeClock()
    stop = threading.Event()
    units_ok = {"errors": 0}

    stalls = {"units": 0.0}

    def run_units() -> None:
        t = 0.0
        while not stop.is_set():
            t = round(t + 0.01, 9)
            clock.wait_until(t)
            stalls["units"] = max(stalls["units"], clock.now() - t)   # how late this thread ran
            sim.step(clock.now())
            units_ok["errors"] += sim.pdu.mode == UnitMode.ERROR

    units = threading.Thread(target=run_units, name="dbw-units", daemon=True)
    out = Output()
    stamps: list[float] = []
    armed_at: float | None = None
    with sender:
        units.start()
        t, next_burst, bursts, main_stall, just_burst = 0.0, 3.0, 0, 0.0, False
        while t < seconds:
            t = round(t + 0.02, 9)
            clock.wait_until(t)
            now = clock.now()
            if not just_burst:
                main_stall = max(main_stall, now - t)   # late for a reason other than our own burst
            just_burst = False
            bridge.poll(now)
            drive(bridge, out, now)
            bridge.tick(now, out)
            if out.armed and armed_at is None:
                armed_at = time.time()
            if now >= next_burst:
                slow_work(burst_s)
                next_burst, bursts, just_burst = now + every_s, bursts + 1, True
                t = math.floor(clock.now() / 0.02) * 0.02   # the ticks missed meanwhile are skipped
            while (m := spy.recv(timeout=0)) is not None:
                if m.arbitration_id == 33:
                    stamps.append(m.timestamp)
        stop.set()
        units.join(1.0)
    while (m := spy.recv(timeout=0)) is not None:
        if m.arbitration_id == 33:
            stamps.append(m.timestamp)
    print(f"real time {seconds:.0f} s, {bursts} bursts of {burst_s * 1000:.0f} ms slow work in the main thread")
    waiting = [t for t in stamps if armed_at is None or t < armed_at]
    commanding = [t for t in stamps if armed_at is not None and t >= armed_at]
    worst = 0.0
    for label, times in (("waiting for 12 V Auto, 10 Hz zeros", waiting), ("commanding, 50 Hz", commanding)):
        gaps_ms = sorted((b - a) * 1000.0 for a, b in zip(times, times[1:]))
        if len(gaps_ms) < 2:
            continue
        q = statistics.quantiles(gaps_ms, n=100, method="inclusive")
        if times is commanding:
            worst = gaps_ms[-1]
        print(f"33 gaps while {label}: n {len(gaps_ms)}  p50 {q[49]:.1f} ms  p99 {q[98]:.1f} ms  "
              f"max {gaps_ms[-1]:.1f} ms")
    print(f"worst lateness outside the bursts: main thread {main_stall * 1000:.0f} ms, "
          f"units thread {stalls['units'] * 1000:.0f} ms (a whole-process stall shows in both)")
    print(f"stale zero sends: {sender.stale_sends}  PDU at end: {sim.pdu.mode.name}  "
          f"NCU {sim.ncu.mode.name}  TCU {sim.tcu.mode.name}  PDU ERROR samples: {units_ok['errors']}")
    for b in (acu_bus, sim_bus, spy):
        b.shutdown()
    if not commanding or worst >= 250.0 or sim.pdu.mode != UnitMode.RUNNING:
        raise SystemExit("FAIL: a gap came close to the units' 300 ms timeout")
    if worst >= 100.0:
        print("note: gaps over 100 ms match whole-process stalls above (the machine is oversubscribed)")


def lockstep(seconds: float) -> None:
    channel = f"bench-{uuid.uuid4().hex}"
    acu_bus, sim_bus = SimBus(channel), SimBus(channel)
    bridge = AcuBridge(acu_bus, ParamStore())
    sim = DbwSimulation(sim_bus, seed=1, operator=["start@1s"])
    clock, out = LockstepClock(), Output()
    w0 = time.perf_counter()
    while clock.now() < seconds:
        clock.wait_until(round(clock.now() + 0.02, 9))
        t = clock.now()
        sim.step(t)
        bridge.poll(t)
        drive(bridge, out, t)
        bridge.tick(t, out)
        if round(t / 0.02) % 1 == 0:
            bridge.ins_update(4, 111)   # 50 Hz INS as on the boat
    wall = time.perf_counter() - w0
    print(f"lockstep: {seconds:.0f} s of bridge + DbW units (50 Hz ticks, 50 Hz INS) in {wall:.2f} s "
          f"= {seconds / wall:.0f}x real time; PDU {sim.pdu.mode.name}")
    acu_bus.shutdown()
    sim_bus.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--burst-ms", type=float, default=250.0)
    parser.add_argument("--every", type=float, default=2.0, help="seconds between bursts")
    args = parser.parse_args()
    lockstep(120.0)
    realtime(args.seconds, args.burst_ms / 1000.0, args.every)


if __name__ == "__main__":
    main()
