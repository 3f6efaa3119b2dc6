"""What every simulated DbW unit shares: the timing constants, the unit with its main loop, RX
ring, faults and power, a receiver's heartbeat monitor, and the source latch and 12 V Auto sense
of the drive units (NCU and TCU)."""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from marv_autopilot.core.types import CommandSource, UnitState
from marv_autopilot.wire import dbc

if TYPE_CHECKING:
    from sitl.dbw.simulation import DbwSimulation

COMMAND_TIMEOUT_S = 0.3
NC_TIMEOUT_S = 3.0
HEARTBEAT_PERIOD_S = 0.5
LINE_V = 12.0
RISING_V = 11.0
FALLING_V = 9.0
OCU_PASS_S = 0.0011      # OCU main loop: 1 ms sleep plus its work
EFUSE_OFF_S = 0.5

Frame = tuple[float, int, bytes]   # (time it reached the receiver, id, data)


def ocu_passes(after: float, until: float) -> int:
    """The OCU's 1.1 ms passes in (``after``, ``until``]: it runs them at whole multiples of
    OCU_PASS_S, where the PDU's ring model puts the 1319 frame each of them sends."""
    return math.floor(until / OCU_PASS_S + 1e-9) - math.floor(after / OCU_PASS_S + 1e-9)


class FlaggedState:
    """A state attribute that, on every assignment, sets one boolean per state asked about.

    A unit's passes ask "running?", "in error?" many times a second and the state changes a few
    times a run, so the answers are worked out where the state changes, not looked up each pass:
    ``mode = FlaggedState(running=UnitMode.RUNNING)`` keeps ``unit.running`` true exactly while
    ``unit.mode`` is RUNNING.
    """

    def __init__(self, **flags: enum.Enum) -> None:
        self.flags = tuple(flags.items())

    def __set_name__(self, owner: type, name: str) -> None:
        self.slot = "_" + name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        return self if obj is None else getattr(obj, self.slot)

    def __set__(self, obj: Any, state: enum.Enum) -> None:
        setattr(obj, self.slot, state)
        for flag, member in self.flags:
            setattr(obj, flag, state is member)


class AutoSense:
    """A unit's sense of the 12 V Auto line: the line through a first-order filter, integrated once
    a pass.

    ``settled`` says the last pass left the voltage as it was: on the same line every further
    pass would too (floating point reaches that fixed point once a step is below half an ulp), so
    until the line changes the filter needs no pass of its own.
    """

    __slots__ = ("k", "v", "settled")

    def __init__(self, k: float) -> None:
        self.k, self.v, self.settled = k, 0.0, False

    def update(self, line_on: bool, dt: float) -> float:
        v = self.v + self.k * dt * ((LINE_V if line_on else 0.0) - self.v)
        self.settled = v == self.v
        self.v = v
        return v


class UnitMode(enum.IntEnum):
    STANDBY = 0
    ENABLED = 1   # PDU only: relay on, waiting for 12 V Auto
    RUNNING = 2
    ERROR = 3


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
        self.last_loop = -math.inf   # the pass before this one, whether it ran or slept (the scheduler's)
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
        self.send(t, dbc.HEARTBEAT[self.name], data)
        self.next_hb = t + HEARTBEAT_PERIOD_S

    def babble(self, t: float) -> None:
        """A babbling unit floods its heartbeat id with random bytes, one frame per millisecond."""
        rng = self.sim.rng
        for _ in range(max(1, round(self.loop_s / 0.001))):
            self.send(t, dbc.HEARTBEAT[self.name], bytes(rng.randrange(256) for _ in range(rng.randrange(9))))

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
    """A receiver's view of one unit's heartbeat: state, source, NC after 3 s of silence.

    ``ok`` (the state is OK) is what the PDU's rules test every pass. A heartbeat is decoded
    only when its bytes differ from the last one heard.
    """

    __slots__ = ("_state", "ok", "source", "seen", "_data", "_heard")
    state = FlaggedState(ok=UnitState.OK)

    def __init__(self) -> None:
        self.state, self.source, self.seen = UnitState.NC, CommandSource.NONE, None
        self._data: bytes | None = None   # the last valid heartbeat, and its state
        self._heard = UnitState.NC

    def heard(self, t: float, data: bytes) -> bool:
        """Take a heartbeat; False (and nothing changes) when it carries no unit state."""
        if data != self._data:
            if not (data and data[0] <= UnitState.NC):
                return False
            self._data, self._heard = data, UnitState(data[0])
            src = _hb_source(data)
            self.source = CommandSource(src) if src <= CommandSource.TESTING else CommandSource.NONE
        self.state, self.seen = self._heard, t
        return True

    def check(self, t: float, timeout: float = NC_TIMEOUT_S) -> None:
        if self.seen is None or t - self.seen > timeout:
            self.state = UnitState.NC


class CommandLatch:
    """The source latch shared by PDU, NCU and TCU: first source wins, a second one is fatal.

    ``held`` (a source is latched) is kept with ``source`` by ``receive`` and ``release``.
    """

    def __init__(self) -> None:
        self.release()
        self.last_t = 0.0

    def release(self) -> None:
        """No source latched: the next one to command wins."""
        self.source, self.held = CommandSource.NONE, False

    def timed_out(self, t: float) -> bool:
        return self.held and t - self.last_t > COMMAND_TIMEOUT_S

    def timeout_due(self) -> float:
        """When ``timed_out`` can first turn true without a command coming."""
        return self.last_t + COMMAND_TIMEOUT_S if self.held else math.inf

    def receive(self, t: float, source: CommandSource) -> bool:
        """Latch or refresh; False when another source is latched (the caller goes to ERROR)."""
        if self.source is source:
            self.last_t = t
        elif not self.held:
            self.source, self.held, self.last_t = source, True, t
        else:
            return False
        return True


CMD_SOURCE = {dbc.CMD_STEERING_ACU: CommandSource.ACU, dbc.CMD_STEERING_RCU: CommandSource.RCU}


class ModalUnit(Unit):
    """A unit with a STANDBY/(ENABLED)/RUNNING/ERROR state machine (PDU, NCU, TCU); ENABLED is the
    PDU's alone."""

    mode = FlaggedState(running=UnitMode.RUNNING, errored=UnitMode.ERROR, enabled=UnitMode.ENABLED)

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.errored else 1, 0, int(self.latch.source)))

    def send_heartbeat_on_change(self, t: float) -> None:
        """A heartbeat when one is due, and at once when the error flag or the latched source changed."""
        state = (self.errored, self.latch.source)
        if t >= self.next_hb - 1e-9 or state != self.hb_sent:
            self.send_heartbeat(t)
            self.hb_sent = state


class DriveUnit(ModalUnit):
    """NCU and TCU: STANDBY/RUNNING/ERROR on their own 12 V Auto sense and the source latch.

    Once the sense has settled, a pass without frames changes nothing until a timer is due (the
    latch's timeout, the heartbeat, the logs): the unit sleeps till then. The rules reach their
    fixed point in one pass, so a pass that changed the mode needs no successor of its own.
    """

    k_filter = 2.0
    logs_every_pass = False
    """A unit whose logs are counted in passes (the NCU's log1NCU) runs every pass."""

    def reset(self, t: float) -> None:
        super().reset(t)
        self.mode = UnitMode.STANDBY
        self.sense = AutoSense(self.k_filter)
        self.latch = CommandLatch()
        self.command = (0.0, 0.0, 0.0)
        self.hb_sent = (None, None)

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 1

    def start(self, t: float) -> bool:
        return True

    def loop(self, t: float) -> None:
        frames = list(self.rx)
        self.rx.clear()
        sense_v = self.sense.update(self.sim.line_on, self.loop_s)
        latch = self.latch
        timeout = latch.timed_out(t)
        if self.running:
            if sense_v < FALLING_V:
                self.mode = UnitMode.STANDBY
                latch.release()
            elif timeout:
                self.enter_error(t)
        elif not self.errored:   # STANDBY
            if sense_v > RISING_V:
                if not latch.held or not self.start(t):
                    self.enter_error(t)
                else:
                    self.mode = UnitMode.RUNNING
                    self.command = (0.0, 0.0, 0.0)   # nothing from before this run carries over
            elif timeout:
                latch.release()
        if frames and not self.errored:
            for _, fid, data in frames:
                source = CMD_SOURCE.get(fid)
                if source is None:
                    continue
                if not latch.receive(t, source):
                    self.enter_error(t)
                    break
                if self.running and len(data) >= 6:
                    self.command = dbc.decode_steering(data[:6])
        self.send_heartbeat_on_change(t)
        self.transmit_logs(t)
        if self.sense.settled and not self.logs_every_pass:
            self.sleep_until(min(self.next_hb, latch.timeout_due(), self.logs_due()))

    def enter_error(self, t: float) -> None:
        self.mode = UnitMode.ERROR
        self.latch.release()
        self.command = (0.0, 0.0, self.command[2])

    def transmit_logs(self, t: float) -> None:
        raise NotImplementedError

    def logs_due(self) -> float:
        """When ``transmit_logs`` next has something to send (unless ``logs_every_pass``)."""
        raise NotImplementedError
