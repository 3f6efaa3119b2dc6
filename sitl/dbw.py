"""The DbW units of MARV as state machines on a python-can bus (reference sections 2-5).

PDU, NCU, TCU, RCU, OCU and UCU each run their own main loop at their firmware period, see only
the frames their receive filters pass, through RX ring buffers of the firmware's size, and send
what the firmware sends. ``DbwSimulation.step(t)`` reads the bus, runs every loop that is due up
to ``t`` in time order and gives the dynamics ``steering_deg`` (the nozzle) and
``throttle_pct`` (the APS the TCU applies). Frames between simulated units are delivered
directly (they share one bus handle, which python-can would not echo back).

The real bus's oddities are the default and can be switched off in ``DbwOptions``: the PDU and
UCU are CAN-silent, the OCU's 39 stands in for the PDU's 35, and the OCU sends 1319 on every
~1.1 ms loop pass, which competes for the PDU's 10-entry RX ring (modelled with exact times in
that ring; put on the python-can bus only with ``ocu_flood_on_bus``, because a thousand frames a
second would cost the lockstep SITL its speed). Unlike the boat's NCU firmware, the simulated
NCU honours configNCU 641 (motor current and acceleration) at its next motor configuration.
Each unit's loop runs at a seeded random phase and with a seeded oscillator error of up to 1 %,
so frames from different units do not lock into a fixed order in the PDU's ring. A unit whose
passes have nothing to do until a frame comes or a timer runs out (the UCU, the RCU without its
radio link) says until when (``Unit.sleep_until``), and the scheduler skips those passes.
"""

from __future__ import annotations

import enum
import heapq
import math
import random
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Sequence

import can

from canbridge import codec
from canbridge.bus import frame_drainer, frame_sender
from marv_autopilot.types import WP_NAV_SCENARIO, CommandSource, ScenarioState, UnitState
from sitl.actuators import DEG_PER_MICROSTEP, MICROSTEPS_PER_REV, SteeringActuator
from sitl.operator import POWER, Operator, OperatorEvent, parse_script

# Enum members as module names: a class attribute costs ~0.1 us per use and the loops below run
# ~500 times a simulated second.
_NO_SOURCE, _RCU, _ACU, _TESTING = CommandSource.NONE, CommandSource.RCU, CommandSource.ACU, CommandSource.TESTING
_ER, _OK, _NC = UnitState.ER, UnitState.OK, UnitState.NC
_UNIT_STATES = (_ER, _OK, _NC)                       # by value
_REQ_SENT, _STOPPED = ScenarioState.REQ_SENT, ScenarioState.STOPPED
_FAULT, _FINISHED = ScenarioState.FAULT, ScenarioState.FINISHED
_SCENARIO_STATES = tuple(ScenarioState)              # by value: ScenarioState(v) costs ~1 us
_SOURCES = (_NO_SOURCE, _RCU, _ACU, _TESTING)        # by value

COMMAND_TIMEOUT_S = 0.3
NC_TIMEOUT_S = 3.0
HEARTBEAT_PERIOD_S = 0.5
LINE_V = 12.0
RISING_V = 11.0
FALLING_V = 9.0
TCU_CALIBRATION = 1.03
OCU_PASS_S = 0.0011      # OCU main loop: 1 ms sleep plus its work
OCU_INDICATOR_S = 0.2
EFUSE_OFF_S = 0.5

Frame = tuple[float, int, bytes]   # (time it reached the receiver, id, data)


class UnitMode(enum.IntEnum):
    STANDBY = 0
    ENABLED = 1   # PDU only: relay on, waiting for 12 V Auto
    RUNNING = 2
    ERROR = 3


_STANDBY, _ENABLED, _RUNNING, _ERROR = UnitMode.STANDBY, UnitMode.ENABLED, UnitMode.RUNNING, UnitMode.ERROR


@dataclass
class DbwOptions:
    """Switches for the real bus's oddities (defaults = the boat as documented)."""

    pdu_transmits: bool = False
    ucu_transmits: bool = False
    ocu_sends_39: bool = True
    ocu_flood: bool = True
    ocu_flood_on_bus: bool = False
    rcu_present: bool = True
    ncu_honours_config: bool = True
    clock_tolerance: float = 0.01   # units run on internal RC oscillators: loop periods differ by up to 1 %
    operator_reaction_s: float = 0.8
    rc_sticks: tuple[float, float, float] = (0.0, 0.0, 0.0)   # APS %, RPS %, angle deg the radio sends


def _hb_source(data: bytes) -> int:
    # The firmware copies byte 2 whatever the DLC (1.6 item 4); beyond the frame it reads 0.
    return data[2] if len(data) > 2 else 0


class Unit:
    """One DbW unit: main loop period, receive filter, RX ring, faults and power."""

    name = ""
    loop_s = 0.01
    rx_size = 10

    def __init__(self, sim: "DbwSimulation") -> None:
        self.sim = sim
        self.rx: deque[Frame] = deque(maxlen=self.rx_size)
        self.next_loop = 0.0
        self.fault: str | None = None
        self.off_until = -1.0
        self.reset(0.0)

    def reset(self, t: float) -> None:
        """State at boot."""
        self.rx.clear()
        self.next_hb = t
        self.idle_until = -math.inf

    def sleep_until(self, t: float) -> None:
        """The loop has nothing to do before ``t`` unless a frame arrives or the simulation acts
        on the unit (a fault, power, the radio link): the scheduler skips its passes till then.
        A babbling unit floods in every pass, so it never sleeps."""
        if self.fault != "babble":
            self.idle_until = t - 1e-6   # early rather than late: the loop's timers allow 1e-9

    def accepts(self, frame_id: int) -> bool:
        raise NotImplementedError

    def powered(self, t: float) -> bool:
        return t >= self.off_until

    def send(self, t: float, frame_id: int, data: bytes, local: bool = True) -> None:
        if self.fault == "silent" or t < self.off_until:   # silent, or not powered
            return
        self.sim.transmit(self, t, frame_id, data, local)

    def heartbeat_payload(self) -> bytes:
        raise NotImplementedError

    def send_heartbeat(self, t: float) -> None:
        data = self.heartbeat_payload()
        if self.fault == "dlc":
            data = data[:-1] if len(data) > 1 else data + b"\x00"
        self.send(t, codec.HEARTBEAT[self.name], data)
        self.next_hb = t + HEARTBEAT_PERIOD_S

    def babble(self, t: float) -> None:
        """A babbling unit floods its heartbeat id with random bytes, one frame per millisecond."""
        rng = self.sim.rng
        for _ in range(max(1, round(self.loop_s / 0.001))):
            self.send(t, codec.HEARTBEAT[self.name], bytes(rng.randrange(256) for _ in range(rng.randrange(9))))

    def run(self, t: float) -> None:
        if t < self.off_until:   # not powered
            self.rx.clear()
            return
        if self.fault == "babble":
            self.babble(t)
        self.loop(t)

    def loop(self, t: float) -> None:
        raise NotImplementedError

    def set_fault(self, t: float, fault: str) -> None:
        self.fault = None if fault == "ok" else fault
        if fault == "er":
            self.enter_error(t)

    def enter_error(self, t: float) -> None:
        """Units without a state machine report ER in their heartbeat from now on."""


class Monitor:
    """A receiver's view of one unit's heartbeat: state, source, NC after 3 s of silence."""

    __slots__ = ("state", "source", "seen")

    def __init__(self) -> None:
        self.state, self.source, self.seen = _NC, _NO_SOURCE, None

    def heard(self, t: float, data: bytes) -> None:
        if data and data[0] <= _NC:
            self.state, self.seen = _UNIT_STATES[data[0]], t
            src = _hb_source(data)
            self.source = _SOURCES[src] if src <= _TESTING else _NO_SOURCE

    def check(self, t: float, timeout: float = NC_TIMEOUT_S) -> None:
        if self.seen is None or t - self.seen > timeout:
            self.state = _NC


class CommandLatch:
    """The source latch shared by PDU, NCU and TCU: first source wins, a second one is fatal."""

    def __init__(self) -> None:
        self.source = _NO_SOURCE
        self.last_t = 0.0

    def timed_out(self, t: float) -> bool:
        return self.source != _NO_SOURCE and t - self.last_t > COMMAND_TIMEOUT_S

    def receive(self, t: float, source: CommandSource) -> bool:
        """Latch or refresh; False when another source is latched (the caller goes to ERROR)."""
        if self.source == source:
            self.last_t = t
        elif self.source == _NO_SOURCE:
            self.source, self.last_t = source, t
        else:
            return False
        return True


_CMD_SOURCE = {codec.CMD_STEERING_ACU: _ACU, codec.CMD_STEERING_RCU: _RCU}


class Pdu(Unit):
    """Power distribution: owns the 12 V Auto relay and the STANDBY/ENABLED/RUNNING/ERROR rules."""

    name = "PDU"
    loop_s = 0.010
    k_filter = 4.0

    def reset(self, t: float) -> None:
        super().reset(t)
        self.mode = _STANDBY
        self.relay = False
        self.sense_v = 0.0
        self.latch = CommandLatch()
        self.monitors = {u: Monitor() for u in ("NCU", "TCU", "ACU", "RCU")}
        self.stale_check = -math.inf   # no heartbeat can go stale (NC) before this
        self.hb_sent = (None, None)
        self.next_35 = t
        self.flood_from = t
        self.lost_frames: list[Frame] = []   # overwritten in the RX ring before the PDU read them

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 40 or 32 <= frame_id <= 63 or frame_id & 31 == codec.NODE["OCU"]

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.mode == _ERROR else 1, 0, int(self.latch.source)))

    def _drain(self, t: float) -> list[Frame]:
        flood_from, self.flood_from = self.flood_from, t
        if not self.rx:
            return []
        frames = list(self.rx)
        self.rx.clear()
        ocu = self.sim.ocu
        if not self.sim.options.ocu_flood or t < ocu.off_until or ocu.fault == "silent":   # no flood
            return frames
        # The OCU's 1319 frames since the last drain, one per pass, share the ring: a frame is
        # still there only if fewer than rx_size frames (floods or others) arrived after it. The
        # frames came in time order, so the ones overwritten are the oldest: once one is kept,
        # so are all after it. (Conditionals rather than max(): this runs ~100 times a second.)
        first = math.ceil(flood_from / OCU_PASS_S - 1e-9)
        last = math.floor(t / OCU_PASS_S + 1e-9)
        later = len(frames) - 1 - self.rx_size   # + floods_after - i: < 0 if frames[i] is kept
        for i, frame in enumerate(frames):
            flooded_from = math.floor(frame[0] / OCU_PASS_S + 1e-9) + 1
            floods_after = last - (first if first > flooded_from else flooded_from) + 1
            if (floods_after if floods_after > 0 else 0) + later - i < 0:
                if not i:
                    return frames
                self.lost_frames.extend(frames[:i])
                return frames[i:]
        self.lost_frames.extend(frames)
        return []

    def loop(self, t: float) -> None:
        # mode and latch in locals, CommandLatch.timed_out inlined: ~100 passes a simulated second
        commands: list[CommandSource] = []
        mon = self.monitors
        for _, fid, data in self._drain(t):
            if fid >> 5 == 40:
                unit = codec.HEARTBEAT_UNIT.get(fid)
                if unit in mon:
                    mon[unit].heard(t, data)
                    self.stale_check = min(self.stale_check, t + NC_TIMEOUT_S - 1e-9)
            elif fid in _CMD_SOURCE:
                commands.append(_CMD_SOURCE[fid])
            elif fid == codec.POWER_PDU and data:
                self.power(t, data[0])
                if not self.powered(t):
                    return
        if t >= self.stale_check:
            self.stale_check = self._expire(t)
        sense_v = self.sense_v
        self.sense_v = sense_v = sense_v + self.k_filter * self.loop_s * (
            (LINE_V if self.sim.line_on else 0.0) - sense_v)
        latch = self.latch
        src = latch.source
        timeout = src is not _NO_SOURCE and t - latch.last_t > COMMAND_TIMEOUT_S
        mode = self.mode
        if mode is _STANDBY:
            for source, unit in ((_ACU, "ACU"), (_RCU, "RCU")):
                if (src == source and mon["NCU"].state == mon["TCU"].state == mon[unit].state == _OK
                        and mon["NCU"].source == mon["TCU"].source == source):
                    self.mode, self.relay = _ENABLED, True                 # rules 1, 2
                    break
            else:
                if timeout:
                    latch.source = _NO_SOURCE                              # rule 6
                elif sense_v > RISING_V:
                    self._error()                                          # rule 9
        elif mode is _ENABLED:
            if sense_v > RISING_V:
                if src is _NO_SOURCE:
                    self._error()
                else:
                    self.mode = _RUNNING                                   # rule 3
            elif timeout:
                self.mode, self.relay = _STANDBY, False                    # rule 7
                latch.source = _NO_SOURCE
        elif mode is _RUNNING:
            commander = "ACU" if src is _ACU else "RCU"
            if sense_v < FALLING_V:
                self.mode, self.relay = _STANDBY, False                    # rule 4
                latch.source = _NO_SOURCE
            elif timeout:
                self._error()                                              # rule 5
            elif not mon["NCU"].state == mon["TCU"].state == mon[commander].state == _OK:
                self._error()                                              # rule 8
        if commands and self.mode is not _ERROR:
            for source in commands:
                if not latch.receive(t, source):
                    self._error()
                    break
        if self.sim.options.pdu_transmits:
            self._transmit(t)

    def _expire(self, t: float) -> float:
        """``Monitor.check`` of every unit; returns when the next heartbeat could go stale (a
        monitor never heard is NC already, and only a heartbeat heard makes one fresh again)."""
        due = math.inf
        for m in self.monitors.values():
            if m.seen is None or t - m.seen > NC_TIMEOUT_S:
                m.state = _NC
            else:
                due = min(due, m.seen + NC_TIMEOUT_S - 1e-9)
        return due

    def _error(self) -> None:
        self.mode, self.relay = _ERROR, False
        self.latch.source = _NO_SOURCE

    def enter_error(self, t: float) -> None:
        self._error()

    def power(self, t: float, option: int) -> None:
        """powerPDU 615: 0 data-bus eFuses cycle, 1 PDU reset (both refused while RUNNING), 2 kill."""
        if option == 2:
            self.relay = False
            self.sim.kill(t)
        elif self.mode == _RUNNING:
            return
        elif option == 0:
            self.sim.cycle_data_bus(t)
        elif option == 1:
            self.reset(t)
            self.off_until = t + EFUSE_OFF_S
            self.sim.cycle_data_bus(t)   # every eFuse re-enables 500 ms after the PDU boots

    def _transmit(self, t: float) -> None:
        state = (self.mode == _ERROR, self.latch.source)
        if t >= self.next_hb - 1e-9 or state != self.hb_sent:
            self.send_heartbeat(t)
            self.hb_sent = state
        if t >= self.next_35 - 1e-9:
            self.send(t, codec.STATUS_12V_AUTO, codec.encode_u8(int(self.mode == _RUNNING)))
            self.send(t, codec.LOG1_PDU, bytes(8))
            self.next_35 = t + 0.1


class DriveUnit(Unit):
    """NCU and TCU: STANDBY/RUNNING/ERROR on their own 12 V Auto sense and the source latch."""

    k_filter = 2.0

    def reset(self, t: float) -> None:
        super().reset(t)
        self.mode = _STANDBY
        self.sense_v = 0.0
        self.latch = CommandLatch()
        self.command = (0.0, 0.0, 0.0)
        self.hb_sent = (None, None)

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 1

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.mode == _ERROR else 1, 0, int(self.latch.source)))

    def start(self, t: float) -> bool:
        return True

    def loop(self, t: float) -> None:
        # mode and latch in locals, CommandLatch.timed_out inlined: ~160 passes a simulated second
        rx = self.rx
        if rx:
            frames = list(rx)
            rx.clear()
        else:
            frames = ()
        sense_v = self.sense_v
        self.sense_v = sense_v = sense_v + self.k_filter * self.loop_s * (
            (LINE_V if self.sim.line_on else 0.0) - sense_v)
        latch = self.latch
        timeout = latch.source is not _NO_SOURCE and t - latch.last_t > COMMAND_TIMEOUT_S
        mode = self.mode
        if mode is _STANDBY:
            if sense_v > RISING_V:
                if latch.source is _NO_SOURCE or not self.start(t):
                    self.enter_error(t)
                else:
                    self.mode = _RUNNING
                    self.command = (0.0, 0.0, 0.0)   # nothing from before this run carries over
            elif timeout:
                latch.source = _NO_SOURCE
        elif mode is _RUNNING:
            if sense_v < FALLING_V:
                self.mode = _STANDBY
                latch.source = _NO_SOURCE
            elif timeout:
                self.enter_error(t)
        mode = self.mode
        if frames and mode is not _ERROR:
            for _, fid, data in frames:
                source = _CMD_SOURCE.get(fid)
                if source is None:
                    continue
                if not latch.receive(t, source):
                    self.enter_error(t)
                    mode = _ERROR
                    break
                if mode is _RUNNING and len(data) >= 6:
                    self.command = codec.decode_steering(data[:6])
        state = (mode is _ERROR, latch.source)
        if t >= self.next_hb - 1e-9 or state != self.hb_sent:
            self.send_heartbeat(t)
            self.hb_sent = state
        self.transmit_logs(t)

    def enter_error(self, t: float) -> None:
        self.mode = _ERROR
        self.latch.source = _NO_SOURCE
        self.command = (0.0, 0.0, self.command[2])

    def transmit_logs(self, t: float) -> None:
        raise NotImplementedError


class Ncu(DriveUnit):
    """Nozzle control: motor configuration at 12 V Auto rise, target from 33/34, log1NCU every 2nd loop."""

    name = "NCU"
    loop_s = 0.017

    def __init__(self, sim: "DbwSimulation") -> None:
        self.actuator = SteeringActuator()
        super().__init__(sim)

    def reset(self, t: float) -> None:
        super().reset(t)
        self.target_deg = 0.0
        self.loop_count = 0
        self.motor_config = {"MAX_CURRENT": 255, "FULLSTEP_RESOLUTION": 200, "MAX_ACCELERATION": 25000}
        self.requested_config = dict(self.motor_config)
        self.configurations = 0

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 1 or (frame_id == codec.CONFIG_NCU and self.sim.options.ncu_honours_config)

    def loop(self, t: float) -> None:
        for _, fid, data in self.rx:   # read in place: DriveUnit.loop drains the ring
            if fid == codec.CONFIG_NCU and len(data) >= 5 and data[0] <= 2:
                key = ("MAX_CURRENT", "FULLSTEP_RESOLUTION", "MAX_ACCELERATION")[data[0]]
                self.requested_config[key] = int.from_bytes(data[1:5], "big")
        DriveUnit.loop(self, t)   # not super(): a super object per pass, ~60 a simulated second

    def start(self, t: float) -> bool:
        """Motor configuration at 12 V Auto rise; the simulated driver always answers."""
        self.motor_config = dict(self.requested_config)
        steps = max(self.motor_config["FULLSTEP_RESOLUTION"], 1)
        deg_per_microstep = DEG_PER_MICROSTEP * (MICROSTEPS_PER_REV / (steps * 32))
        self.actuator._accel = self.motor_config["MAX_ACCELERATION"] * deg_per_microstep  # seam: driver ramp
        self.configurations += 1
        self.target_deg = 0.0
        return True

    @property
    def motor_moves(self) -> bool:
        """The stepper is powered by 12 V Auto and driven only while RUNNING with some current."""
        return self.mode == _RUNNING and self.sim.line_on and self.motor_config["MAX_CURRENT"] > 0

    def transmit_logs(self, t: float) -> None:
        if self.mode == _RUNNING:
            self.target_deg = self.command[2]
        self.loop_count += 1
        if self.loop_count % 2 == 0:
            self.send(t, codec.LOG1_NCU, codec.encode_log1ncu(self.actuator.measured_deg, self.target_deg))


class Tcu(DriveUnit):
    """Throttle: APS/RPS outputs (x1.03 calibration) while RUNNING, minimum outputs otherwise."""

    name = "TCU"
    loop_s = 0.010

    def reset(self, t: float) -> None:
        super().reset(t)
        self.next_log = t
        self._log_cache: dict[int, bytes] = {}

    @property
    def aps_pct(self) -> float:
        """APS the WaveRunner sees, in % of the 658..4165 mV span."""
        if self.mode != _RUNNING:
            return 0.0
        aps = self.command[0] * TCU_CALIBRATION   # read every 10 ms tick: no min() call
        return 100.0 if 100.0 < aps else aps

    @property
    def rps_pct(self) -> float:
        if self.mode != _RUNNING:
            return 0.0
        rps = self.command[1] * TCU_CALIBRATION   # as aps_pct
        return 100.0 if 100.0 < rps else rps

    def transmit_logs(self, t: float) -> None:
        if t < self.next_log - 1e-9:
            return
        self.next_log = t + 0.05
        status = int(self.mode != _RUNNING)
        if status not in self._log_cache:
            # Handles at rest: APS 658 mV, RPS 689 mV, switch 595 mV (logged OPEN).
            self._log_cache[status] = codec.encode(codec.LOG2_TCU, {
                "log2TCU_ApsRawIn": 658, "log2TCU_RpsRawIn": 688, "log2TCU_FcRawIn": 594, "log2TCU_ApsIn": 0,
                "log2TCU_RpsIn": 0, "log2TCU_FcIn": 1, "log2TCU_Status": status})
        self.send(t, codec.LOG2_TCU, self._log_cache[status])


class Rcu(Unit):
    """Radio control: heartbeat, and cmdSteeringRCU on every second S.BUS frame while the link is up."""

    name = "RCU"
    loop_s = 0.014   # S.BUS frame period

    def reset(self, t: float) -> None:
        super().reset(t)
        self.link = False
        self.had_frames = False
        self.last_frame_t = -1.0
        self.frame_count = 0
        self.status = 1
        self.errored = False

    def accepts(self, frame_id: int) -> bool:
        return False  # only legacy id 1 passes its filter

    def heartbeat_payload(self) -> bytes:
        return bytes((self.status,))

    def enter_error(self, t: float) -> None:
        self.errored = True

    def loop(self, t: float) -> None:
        if self.link:
            self.had_frames, self.last_frame_t = True, t
            self.frame_count += 1
            if self.frame_count % 2 == 0:
                self.send(t, codec.CMD_STEERING_RCU, codec.encode_steering(*self.sim.options.rc_sticks))
        status = 0 if self.errored or (self.had_frames and t - self.last_frame_t > 0.25) else 1
        if t >= self.next_hb - 1e-9 or status != self.status:
            self.status = status
            self.send_heartbeat(t)
        if not self.link:   # only heartbeats now, and the status drop 0.25 s after the last S.BUS frame
            self.sleep_until(min(self.next_hb, self.last_frame_t + 0.25) if self.had_frames and status
                             else self.next_hb)


class Ucu(Unit):
    """Buzzer: plays 705 (ACU) and 711 (OCU) patterns; an OCU FAULT tone overrides a playing one."""

    name = "UCU"
    loop_s = 0.010
    rx_size = 16
    DURATION_S = {1: 0.15, 2: 1.0, 3: 0.45, 4: 4.0}

    def reset(self, t: float) -> None:
        super().reset(t)
        self.played: list[tuple[float, int, str]] = []
        self.busy_until = -1.0
        self.errored = False

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 22

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.errored else 1, 0))

    def enter_error(self, t: float) -> None:
        self.errored = True

    def loop(self, t: float) -> None:
        if self.rx:   # mostly empty: a buzzer request is rare
            for _, fid, data in list(self.rx):
                if len(data) < 1 or data[0] not in self.DURATION_S:
                    continue
                source = "OCU" if fid == codec.BUZZER_OCU else "ACU"
                if t < self.busy_until and not (source == "OCU" and data[0] == 2):
                    continue
                self.played.append((t, data[0], source))
                self.busy_until = t + self.DURATION_S[data[0]]
            self.rx.clear()
        if self.sim.options.ucu_transmits:
            if t >= self.next_hb - 1e-9:
                self.send_heartbeat(t)
            self.sleep_until(self.next_hb)
        else:
            self.sleep_until(math.inf)   # until a buzzer request


class Ocu(Unit):
    """Operator panel: 12 V Auto indicator on 39, heartbeat, start/log/power requests, the display."""

    name = "OCU"
    loop_s = 0.010   # ~9 of its 1.1 ms passes per simulated loop, one frame decoded per pass
    rx_size = 32

    def reset(self, t: float) -> None:
        super().reset(t)
        self.indicator = False
        self.indicator_since = t
        self.next_39 = t
        self.local_state = ScenarioState.STOPPED
        self.req_sent_t = -1.0
        self.acu_state: ScenarioState | None = None
        self.popups: list[tuple[float, str]] = []
        self.messages: list[str] = []
        self._fragments: dict[int, bytes] = {}
        self.menu: dict[int, str] = {}
        self.progress: dict[int, str] = {}
        self.data_headers: dict[tuple[int, int], str] = {}
        self.data: dict[tuple[int, int], str] = {}
        self.stopped_since: float | None = t
        self.system_time: int | None = None
        self.logging_marker: int | None = None
        self.logging_state: int | None = None
        self.ekf_status: int | None = None
        self.ins_status: int | None = None
        self.monitors = {u: Monitor() for u in ("ACU", "RCU", "PDU", "TCU", "NCU", "UCU")}
        self.shown_states = {u: _NC for u in self.monitors}
        self.clock_s = int(t)
        self.buzzed_for: int | None = None
        self.errored = False
        self.passes = 0.0
        self._heard = False   # a heartbeat was decoded since the display was last compared

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 40 or frame_id & 31 == codec.NODE["ACU"]

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.errored else 1, 0))

    def enter_error(self, t: float) -> None:
        self.errored = True

    def loop(self, t: float) -> None:
        # sim, options and states in locals: ~100 passes a simulated second
        passes = self.passes + self.loop_s / OCU_PASS_S
        n = int(passes)
        self.passes = passes - n
        rx = self.rx
        if rx:
            for _ in range(n if n < len(rx) else len(rx)):
                _, fid, data = rx.popleft()
                self._decode(t, fid, data)
        sim = self.sim
        options = sim.options
        if options.ocu_flood_on_bus:
            for _ in range(n):   # the PDU's ring already has them at their exact times
                self.send(t, codec.OCU_LOOP_TICK, b"\x04", local=False)
        line, indicator = sim.line_on, self.indicator
        if line != indicator and t - self.indicator_since >= OCU_INDICATOR_S:
            self.indicator = indicator = line
        if line == indicator:
            self.indicator_since = t
        if options.ocu_sends_39 and t >= self.next_39 - 1e-9:
            self.send(t, codec.STATUS_12V_AUTO_TEMP, codec.encode_u8(int(indicator)))
            self.next_39 = t + 0.1
        if t >= self.next_hb - 1e-9:
            self.send_heartbeat(t)
        local_state = self.local_state
        if local_state is _REQ_SENT and t - self.req_sent_t > 5.0:
            self.local_state = local_state = _STOPPED
        if local_state is _STOPPED:
            if self.stopped_since is None:
                self.stopped_since = t
            elif t - self.stopped_since >= 5.0:   # the display forgets a finished run
                self.progress = {k: "--" for k in self.progress}
                self.data = {k: "--" for k in self.data}
        else:
            self.stopped_since = None
        second = int(t)
        check_nc = second != self.clock_s   # the OCU times units out on a 1 s clock: NC after 3-4 s
        self.clock_s = second
        if not (check_nc or self._heard):
            return   # no monitor can have changed since the last comparison
        self._heard = False
        for unit, m in self.monitors.items():
            if check_nc and m.seen is not None and m.state == _OK and second - int(m.seen) > NC_TIMEOUT_S:
                m.state = _NC   # the OCU applies only OK -> NC
            if m.state != self.shown_states[unit]:
                self.shown_states[unit] = m.state
                if m.state in (_ER, _NC):
                    self.popups.append((t, f"{unit} {m.state.name}"))
                    self.send(t, codec.BUZZER_OCU, b"\x01")

    def _decode(self, t: float, fid: int, data: bytes) -> None:
        if fid >> 5 == 40:
            unit = codec.HEARTBEAT_UNIT.get(fid)
            if unit in self.monitors and data and data[0] <= _NC:
                self.monitors[unit].heard(t, data)
                self._heard = True
            return
        if not data:
            return
        if fid == codec.EKF_STATUS:   # 833 and 865 first: the ACU sends both with every INS solution
            self.ekf_status = int.from_bytes(data[:1], "big", signed=True)
        elif fid == codec.INS_STATUS:
            self.ins_status = data[0]
        elif fid == codec.STATE_SCENARIO:
            self._acu_state(t, data[0])
        elif fid == codec.NOTIFICATION and len(data) == 8 and data[0] < 10:
            self._fragments[data[0]] = data[1:]
            if data[0] == 9:
                text = b"".join(self._fragments.get(i, b"       ") for i in range(10)).decode("ascii", "replace")
                self.messages.append(text.rstrip())
                self.popups.append((t, text.rstrip()))
                self._fragments.clear()
                self.send(t, codec.BUZZER_OCU, b"\x01")
        elif fid == codec.SCENARIO_CONFIG and len(data) == 8:
            location, scenario = data[0] >> 4, data[0] & 15
            text = data[1:].rstrip(b"\0").decode("ascii", "replace")
            if location == 0:
                self.menu[scenario] = text
            elif location == 1:
                self.progress[scenario] = text
            elif location in (2, 4):
                self.data_headers[scenario, location // 2] = text
            elif location in (3, 5):
                self.data[scenario, location // 2] = text
        elif fid == codec.SYSTEM_TIME and len(data) == 4:
            self.system_time = int.from_bytes(data, "big")
        elif fid == codec.LOGGING_MARKER:
            self.logging_marker = int.from_bytes(data[:1], "big", signed=True)
        elif fid == codec.LOGGING_STATE:
            self.logging_state = data[0]

    def _acu_state(self, t: float, state: int) -> None:
        if state > _REQ_SENT:
            return   # not a state the panel knows
        state = _SCENARIO_STATES[state]   # ~10 a simulated second
        self.acu_state = state
        if self.local_state == _REQ_SENT and state == _STOPPED:
            return  # ignored until the 5 s fallback
        self.local_state = state
        if state == _FAULT and self.buzzed_for != state:
            self.send(t, codec.BUZZER_OCU, b"\x02")
            self.buzzed_for = state
        elif state == _FINISHED and self.buzzed_for != state:
            self.send(t, codec.BUZZER_OCU, b"\x03")
            self.buzzed_for = state
        elif state == _STOPPED:
            self.buzzed_for = None

    # operator's panel actions
    def press_start(self, t: float, scenario_id: int) -> bool:
        """Green on a scenario: 647 only when STOPPED/REQ_SENT and 12 V Auto is off."""
        if self.indicator or self.local_state not in (ScenarioState.STOPPED, ScenarioState.REQ_SENT):
            self.popups.append((t, "DEACTIVATE EXT MODE"))
            return False
        self.send(t, codec.START_SCENARIO, codec.encode_u8(scenario_id))
        self.local_state, self.req_sent_t = ScenarioState.REQ_SENT, t
        return True

    def menu_request(self, t: float, frame_id: int, value: int) -> bool:
        """Log and power menu entries; the power menu is blocked while 12 V Auto is on."""
        if frame_id in (codec.POWER_ACU, codec.POWER_PDU) and self.indicator:
            self.popups.append((t, "POWER MENU BLOCKED"))
            return False
        self.send(t, frame_id, codec.encode_u8(value))
        return True


class DbwSimulation:
    """All six units, the operator and the 12 V Auto line, stepped from one clock."""

    def __init__(self, bus: can.BusABC, seed: int = 0, options: DbwOptions | None = None,
                 operator: Sequence[str] | Iterable[OperatorEvent] = (), scenario_id: int = WP_NAV_SCENARIO) -> None:
        self.bus = bus
        self._put, self._drain = frame_sender(bus), frame_drainer(bus)
        self.options = options or DbwOptions()
        self.rng = random.Random(seed)
        self.scenario_id = scenario_id
        self.operator = Operator(self.options.operator_reaction_s)
        events = list(operator)
        self.script = [e for e in events if isinstance(e, OperatorEvent)] + parse_script(
            [e for e in events if not isinstance(e, OperatorEvent)])
        self.script.sort(key=lambda e: e.t)
        self.line_on = False
        self._line_relay: bool | None = None   # the relay the operator was last asked about
        self.t = 0.0
        self.pdu, self.ncu, self.tcu = Pdu(self), Ncu(self), Tcu(self)
        self.rcu, self.ocu, self.ucu = Rcu(self), Ocu(self), Ucu(self)
        self.units: list[Unit] = [self.pdu, self.ncu, self.tcu, self.ocu, self.ucu]
        if self.options.rcu_present:
            self.units.append(self.rcu)
        for unit in self.units:
            # Units boot at different moments, so their loops run at unrelated phases; this also
            # keeps the OCU flood from always landing right after the frames of another unit.
            # Their oscillators differ, so those phases drift instead of locking.
            unit.loop_s = type(unit).loop_s * (1.0 + self.rng.uniform(-1.0, 1.0) * self.options.clock_tolerance)
            unit.next_loop = self.rng.uniform(0.0, unit.loop_s)
        self.by_name = {u.name: u for u in self.units}
        # receive filters are fixed per unit and options: who takes an id is worked out once
        self._routes: dict[int, tuple[Unit, ...]] = {}
        self._queue = [(u.next_loop, i) for i, u in enumerate(self.units)]
        heapq.heapify(self._queue)
        self.log: list[tuple[float, str]] = []
        self._actuator_t = 0.0

    # ------------------------------------------------------------------ outputs for the dynamics
    @property
    def steering_deg(self) -> float:
        """The nozzle angle now (+ port)."""
        return self.ncu.actuator.angle_deg

    @property
    def throttle_pct(self) -> float:
        """The APS the TCU applies (0 in manual: the operator's lever is not modelled)."""
        return self.tcu.aps_pct

    @property
    def reverse_pct(self) -> float:
        return self.tcu.rps_pct

    # ------------------------------------------------------------------ bus
    def transmit(self, sender: Unit, t: float, frame_id: int, data: bytes, local: bool = True) -> None:
        """Put a unit's frame on the python-can bus and (``local``) into every other unit's filter."""
        if local:
            frame = (t, frame_id, data)
            for unit in self._routes.get(frame_id) or self._route(frame_id):
                if unit is not sender:
                    unit.rx.append(frame)
        try:
            self._put(t, frame_id, data)
        except can.CanError as exc:
            self.log.append((t, f"send {frame_id} failed: {exc}"))

    def _receive(self) -> None:
        # What arrived since the last step was sent after it (the ACU ticks after the units), so
        # it reaches the rings stamped with the last step's time, before this step's loops.
        t = self.t
        routes = self._routes
        for msg in self._drain():
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                continue
            fid = msg.arbitration_id
            frame = (t, fid, bytes(msg.data))
            for unit in routes.get(fid) or self._route(fid):
                unit.rx.append(frame)

    def _route(self, frame_id: int) -> tuple[Unit, ...]:
        """The units whose receive filter passes ``frame_id``."""
        route = self._routes.get(frame_id)
        if route is None:
            route = self._routes[frame_id] = tuple(u for u in self.units if u.accepts(frame_id))
        return route

    # ------------------------------------------------------------------ stepping
    def step(self, t: float) -> None:
        """Advance every unit, the operator and the nozzle to ``t``."""
        if not t >= self.t:
            raise ValueError(f"time went backwards or is not a number: {t} after {self.t}")
        self._receive()
        queue, units, script = self._queue, self.units, self.script
        pdu, ncu, operator = self.pdu, self.ncu, self.operator
        line_on, line_relay = operator.line_on, self._line_relay
        heapreplace = heapq.heapreplace
        while True:
            tl, index = queue[0]
            if script and script[0].t <= (tl if tl < t else t):
                self._apply(script.pop(0))   # operator actions and faults at their own time
                continue
            if tl > t:
                break
            unit = units[index]
            if unit is ncu:
                self._advance_nozzle(tl)   # the target changes only in the NCU's own loop
            # 12 V Auto before every pass, and after the PDU's; the operator is asked only when
            # the relay changed or their answer may have (see Operator.steady_until)
            relay = pdu.relay and tl >= pdu.off_until
            if relay is not line_relay or tl >= operator.steady_until:
                self.line_on = line_on(tl, relay)
                self._line_relay = line_relay = relay
            if unit.rx or tl >= unit.idle_until:   # a sleeping unit's pass would do nothing
                unit.run(tl)
            if unit is pdu:
                relay = pdu.relay and tl >= pdu.off_until
                if relay is not line_relay or tl >= operator.steady_until:
                    self.line_on = line_on(tl, relay)
                    self._line_relay = line_relay = relay
            unit.next_loop = next_loop = tl + unit.loop_s
            heapreplace(queue, (next_loop, index))
        self._advance_nozzle(t)
        self.t = t

    def _advance_nozzle(self, t: float) -> None:
        dt = t - self._actuator_t
        if dt > 0:
            ncu = self.ncu
            if ncu.motor_moves:
                ncu.actuator.step(ncu.target_deg, dt)
            self._actuator_t = t

    def _apply(self, event: OperatorEvent) -> None:
        t, action = event.t, event.action
        for unit in self.units:   # a fault or an operator action: every unit looks again
            unit.idle_until = -math.inf
        self.log.append((t, f"{action} {event.unit or ''}{event.arg or ''}".strip()))
        relay = self.pdu.relay
        if action == "fault":
            unit = self.by_name.get(event.unit.upper())
            if unit is None:
                self.log.append((t, f"{event.unit} is not fitted: fault ignored"))
            else:
                unit.set_fault(t, event.arg)
        elif action == "start":
            self.ocu.press_start(t, int(event.arg) if event.arg else self.scenario_id)
        elif action == "engage":
            self.operator.engage(relay)
        elif action == "takeover":
            self.operator.takeover()
        elif action == "redbutton":
            self.operator.red_button()
        elif action == "pedal":
            self.operator.hold_pedal()
        elif action == "log":
            self.ocu.menu_request(t, codec.LOG_DATA, int(event.arg == "start"))
        elif action == "reset":
            self.ocu.send(t, codec.RESET_SCENARIO, b"\x01")
        elif action == "rc":
            self.rcu.link = event.arg == "on"
        elif action == "power":
            frame_id, value = POWER[event.arg]
            self.ocu.menu_request(t, frame_id, value)

    def kill(self, t: float) -> None:
        """PDU shutdown: system-kill output high, every unit loses power."""
        for unit in self.units:
            unit.off_until = math.inf

    def cycle_data_bus(self, t: float) -> None:
        """Data-bus eFuses off for 500 ms: the units on them reboot."""
        for unit in self.units:
            if unit is not self.pdu:
                unit.reset(t + EFUSE_OFF_S)
                unit.off_until = t + EFUSE_OFF_S

