"""The scheduler: all six units, the operator and the 12 V Auto line, stepped from one clock, and
the python-can bus the units share."""

from __future__ import annotations

import heapq
import math
import random
from typing import Iterable, Sequence

import can

from marv_autopilot.core.types import WP_NAV_SCENARIO
from marv_autopilot.wire import dbc
from marv_autopilot.wire.dbc import standard_frame
from sitl.dbw.base import EFUSE_OFF_S, DbwOptions, Unit
from sitl.dbw.ncu import Ncu
from sitl.dbw.ocu import Ocu
from sitl.dbw.pdu import Pdu
from sitl.dbw.rcu import Rcu
from sitl.dbw.tcu import Tcu
from sitl.dbw.ucu import Ucu
from sitl.operator import POWER, Operator, OperatorEvent, parse_script

STANDARD_IDS = 2048   # 11-bit identifiers: every DbW frame has one


class DbwSimulation:
    """All six units, the operator and the 12 V Auto line, stepped from one clock."""

    def __init__(self, bus: can.BusABC, seed: int = 0, options: DbwOptions | None = None,
                 operator: Sequence[str] | Iterable[OperatorEvent] = (), scenario_id: int = WP_NAV_SCENARIO) -> None:
        self.bus = bus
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
        self._line_due = -math.inf   # 12 V Auto cannot change before this, but by a PDU pass or an action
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
        # receive filters are fixed per unit and options: the units that take each 11-bit id, worked out once
        self._routes = [tuple(u for u in self.units if u.accepts(i)) for i in range(STANDARD_IDS)]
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
            for unit in self._routes[frame_id]:
                if unit is not sender:
                    unit.rx.append(frame)
        try:
            self.bus.send(standard_frame(t, frame_id, data), timeout=0)
        except can.CanError as exc:
            self.log.append((t, f"send {frame_id} failed: {exc}"))

    def _receive(self) -> None:
        # What arrived since the last step was sent after it (the ACU ticks after the units), so
        # it reaches the rings stamped with the last step's time, before this step's loops.
        while (msg := self.bus.recv(timeout=0)) is not None:
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                continue
            frame = (self.t, msg.arbitration_id, bytes(msg.data))
            for unit in self._routes[msg.arbitration_id]:
                unit.rx.append(frame)

    # ------------------------------------------------------------------ stepping
    def step(self, t: float) -> None:
        """Advance every unit, the operator and the nozzle to ``t``."""
        if not t >= self.t:
            raise ValueError(f"time went backwards or is not a number: {t} after {self.t}")
        self._receive()
        self._line_due = -math.inf   # whatever was done to the units since the last step
        queue, script = self._queue, self.script
        while True:
            tl, index = queue[0]
            if script and script[0].t <= min(tl, t):
                self._apply(script.pop(0))   # operator actions and faults at their own time
                continue
            if tl > t:
                break
            unit = self.units[index]
            if unit is self.ncu:
                self._advance_nozzle(tl)   # the target changes only in the NCU's own loop
            if tl >= self._line_due:   # 12 V Auto as this pass sees it
                self._update_line(tl)
            if unit.rx or tl >= unit.idle_until:   # a sleeping unit's pass would do nothing
                unit.run(tl)
                if unit is self.pdu:   # the relay moves only in the PDU's own pass
                    self._update_line(tl)
            unit.last_loop, unit.next_loop = tl, tl + unit.loop_s
            heapq.heapreplace(queue, (unit.next_loop, index))
        self._advance_nozzle(t)
        self.t = t

    def _update_line(self, t: float) -> None:
        """12 V Auto at ``t``: the operator is asked only when the PDU's relay changed or their
        answer may have (see ``Operator.steady_until``).

        The relay moves only in the PDU's pass (after which this always runs) or by an action
        (``_apply``), so until the operator's answer is due the scheduler need not look again.
        """
        relay = self.pdu.relay and t >= self.pdu.off_until
        if relay is not self._line_relay or t >= self.operator.steady_until:
            line_on = self.operator.line_on(t, relay)
            if line_on is not self.line_on:
                self._wake_all()   # every 12 V Auto sense moves again
            self.line_on = line_on
            self._line_relay = relay
        self._line_due = self.operator.steady_until

    def _wake_all(self) -> None:
        for unit in self.units:
            unit.idle_until = -math.inf

    def _advance_nozzle(self, t: float) -> None:
        dt = t - self._actuator_t
        if dt > 0:
            ncu = self.ncu
            if ncu.motor_moves:
                ncu.actuator.step(ncu.target_deg, dt)
            self._actuator_t = t

    def _apply(self, event: OperatorEvent) -> None:
        t, action = event.t, event.action
        self._wake_all()   # a fault or an operator action: every unit looks again
        self._line_due = -math.inf   # and so does the line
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
            self.ocu.menu_request(t, dbc.LOG_DATA, int(event.arg == "start"))
        elif action == "reset":
            self.ocu.send(t, dbc.RESET_SCENARIO, b"\x01")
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

