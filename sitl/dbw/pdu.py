"""The PDU: power distribution, owner of the 12 V Auto relay and of the STANDBY/ENABLED/RUNNING/ERROR
rules (reference section 2), and the 10-entry RX ring the OCU's ~1.1 ms 1319 flood competes for."""

from __future__ import annotations

import math

from marv_autopilot.core.types import CommandSource, UnitState
from marv_autopilot.wire import dbc
from sitl.dbw.base import (CMD_SOURCE, EFUSE_OFF_S, FALLING_V, NC_TIMEOUT_S, OCU_PASS_S, RISING_V,
                           AutoSense, CommandLatch, Frame, ModalUnit, Monitor, UnitMode)


BRANCH_MA = {"ACU": 2000, "DB_INT": 250, "DB_EXT": 150, "DB_INT_AUTO": 800, "DB_EXT_AUTO": 300}
BOARD_TEMP_C = 34
COMMANDER = {CommandSource.ACU: "ACU", CommandSource.RCU: "RCU"}
"""The unit whose heartbeat must be OK for a source to run the boat."""


class Pdu(ModalUnit):
    """Power distribution: owns the 12 V Auto relay and the STANDBY/ENABLED/RUNNING/ERROR rules."""

    name = "PDU"
    loop_s = 0.010
    k_filter = 4.0

    def reset(self, t: float) -> None:
        super().reset(t)
        self.mode = UnitMode.STANDBY
        self.relay = False
        self.sense = AutoSense(self.k_filter)
        self.latch = CommandLatch()
        self.monitors = {u: Monitor() for u in ("NCU", "TCU", "ACU", "RCU")}
        self.stale_check = -math.inf   # no heartbeat can go stale (NC) before this
        self.hb_sent = (None, None)
        self.next_35 = t
        self.flood_from = t
        self.lost_frames: list[Frame] = []   # overwritten in the RX ring before the PDU read them

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 40 or 32 <= frame_id <= 63 or frame_id & 31 == dbc.NODE["OCU"]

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
        # so are all after it.
        first = math.ceil(flood_from / OCU_PASS_S - 1e-9)
        last = math.floor(t / OCU_PASS_S + 1e-9)
        later = len(frames) - 1 - self.rx_size   # + floods_after - i: < 0 if frames[i] is kept
        for i, frame in enumerate(frames):
            flooded_from = math.floor(frame[0] / OCU_PASS_S + 1e-9) + 1
            floods_after = max(last - max(first, flooded_from) + 1, 0)
            if floods_after + later - i < 0:
                if not i:
                    return frames
                self.lost_frames.extend(frames[:i])
                return frames[i:]
        self.lost_frames.extend(frames)
        return []

    def loop(self, t: float) -> None:
        commands: list[CommandSource] = []
        mon = self.monitors
        for _, fid, data in self._drain(t):
            if fid >> 5 == 40:
                unit = dbc.HEARTBEAT_UNIT.get(fid)
                if unit in mon:
                    mon[unit].heard(t, data)
                    self.stale_check = min(self.stale_check, t + NC_TIMEOUT_S - 1e-9)
            elif fid in CMD_SOURCE:
                commands.append(CMD_SOURCE[fid])
            elif fid == dbc.POWER_PDU and data:
                self.power(t, data[0])
                if not self.powered(t):
                    return
        if t >= self.stale_check:
            self.stale_check = self._expire(t)
        sense_v = self.sense.update(self.sim.line_on, self.loop_s)
        latch = self.latch
        src = latch.source
        timeout = latch.timed_out(t)
        if self.running:
            if sense_v < FALLING_V:
                self.mode, self.relay = UnitMode.STANDBY, False   # rule 4
                latch.release()
            elif timeout:
                self._error()   # rule 5
            elif not (mon["NCU"].ok and mon["TCU"].ok and mon[COMMANDER[src]].ok):
                self._error()   # rule 8
        elif self.enabled:
            if sense_v > RISING_V:
                if not latch.held:
                    self._error()
                else:
                    self.mode = UnitMode.RUNNING   # rule 3
            elif timeout:
                self.mode, self.relay = UnitMode.STANDBY, False   # rule 7
                latch.release()
        elif not self.errored:   # STANDBY
            commander = COMMANDER.get(src)
            if (commander is not None and mon["NCU"].ok and mon["TCU"].ok and mon[commander].ok
                    and mon["NCU"].source == mon["TCU"].source == src):
                self.mode, self.relay = UnitMode.ENABLED, True   # rules 1, 2
            elif timeout:
                latch.release()   # rule 6
            elif sense_v > RISING_V:
                self._error()   # rule 9
        if commands and not self.errored:
            for source in commands:
                if not latch.receive(t, source):
                    self._error()
                    break
        if self.sim.options.pdu_transmits:
            self._transmit(t)
        if self.sense.settled:   # as a drive unit: nothing changes before a frame, a timer or the line
            due = min(self.stale_check, latch.timeout_due())
            self.sleep_until(min(due, self.next_hb, self.next_35) if self.sim.options.pdu_transmits else due)

    def _expire(self, t: float) -> float:
        """``Monitor.check`` of every unit; returns when the next heartbeat could go stale (a
        monitor never heard is NC already, and only a heartbeat heard makes one fresh again)."""
        due = math.inf
        for m in self.monitors.values():
            if m.seen is None or t - m.seen > NC_TIMEOUT_S:
                m.state = UnitState.NC
            else:
                due = min(due, m.seen + NC_TIMEOUT_S - 1e-9)
        return due

    def _error(self) -> None:
        self.mode, self.relay = UnitMode.ERROR, False
        self.latch.release()

    def enter_error(self, t: float) -> None:
        self._error()

    def power(self, t: float, option: int) -> None:
        """powerPDU 615: 0 data-bus eFuses cycle, 1 PDU reset (both refused while RUNNING), 2 kill."""
        if option == 2:
            self.relay = False
            self.sim.kill(t)
        elif self.running:
            return
        elif option == 0:
            self.sim.cycle_data_bus(t)
        elif option == 1:
            self.reset(t)
            self.off_until = t + EFUSE_OFF_S
            self.sim.cycle_data_bus(t)   # every eFuse re-enables 500 ms after the PDU boots

    def _log1(self) -> bytes:
        """log1PDU: each branch's current (mA) and the board temperature. The loads are constants (no
        part of the simulation draws power); the 12 V Auto branches carry theirs only while the relay is on."""
        auto = self.relay
        return dbc.encode(dbc.LOG1_PDU, {
            "log1PDU_AcuCurrent": BRANCH_MA["ACU"], "log1PDU_DbIntCurrent": BRANCH_MA["DB_INT"],
            "log1PDU_DbExtCurrent": BRANCH_MA["DB_EXT"],
            "log1PDU_DbIntAutoCurrent": BRANCH_MA["DB_INT_AUTO"] if auto else 0,
            "log1PDU_DbExtAutoCurrent": BRANCH_MA["DB_EXT_AUTO"] if auto else 0,
            "log1PDU_IntTemp": BOARD_TEMP_C})

    def _transmit(self, t: float) -> None:
        self.send_heartbeat_on_change(t)
        if t >= self.next_35 - 1e-9:
            self.send(t, dbc.STATUS_12V_AUTO, dbc.encode_u8(int(self.running)))
            self.send(t, dbc.LOG1_PDU, self._log1())
            self.next_35 = t + 0.1
