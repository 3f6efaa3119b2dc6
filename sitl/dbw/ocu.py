"""The OCU: the operator's panel, with its 12 V Auto indicator on 39, unit monitor, scenario
state, display and the requests its buttons and menus send."""

from __future__ import annotations

import math

from marv_autopilot.core.types import ScenarioState, UnitState
from marv_autopilot.wire import dbc
from sitl.dbw.base import NC_TIMEOUT_S, FlaggedState, Monitor, Unit, ocu_passes

OCU_INDICATOR_S = 0.2


class Ocu(Unit):
    """Operator panel: 12 V Auto indicator on 39, heartbeat, start/log/power requests, the display."""

    name = "OCU"
    loop_s = 0.010   # ~9 of its 1.1 ms passes per simulated loop, one frame decoded per pass
    rx_size = 32

    local_state = FlaggedState(stopped=ScenarioState.STOPPED, requested=ScenarioState.REQ_SENT)
    """The scenario state the panel shows (``requested``: REQ_SENT)."""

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
        self.shown_states = {u: UnitState.NC for u in self.monitors}
        self.clock_s = int(t)
        self.buzzed_for: int | None = None
        self.errored = False
        self.asleep = False   # the scheduler skips passes: nothing to do until a frame or a timer
        self._heard = False   # a heartbeat was decoded since the display was last compared

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 40 or frame_id & 31 == dbc.NODE["ACU"]

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.errored else 1, 0))

    def enter_error(self, t: float) -> None:
        self.errored = True

    def loop(self, t: float) -> None:
        n = ocu_passes(t - self.loop_s, t)
        for _ in range(min(n, len(self.rx))):
            _, fid, data = self.rx.popleft()
            self._decode(t, fid, data)
        options = self.sim.options
        if options.ocu_flood_on_bus:
            for _ in range(n):   # the PDU's ring already has them at their exact times
                self.send(t, dbc.OCU_LOOP_TICK, b"\x04", local=False)
        if self.asleep:   # the passes slept through saw the indicator as the line: it does not change alone
            self.asleep = False
            self.indicator_since = self.last_loop
        line, indicator = self.sim.line_on, self.indicator
        if line != indicator and t - self.indicator_since >= OCU_INDICATOR_S:
            self.indicator = indicator = line
        if line == indicator:
            self.indicator_since = t
        if options.ocu_sends_39 and t >= self.next_39 - 1e-9:
            self.send(t, dbc.STATUS_12V_AUTO_TEMP, dbc.encode_u8(int(indicator)))
            self.next_39 = t + 0.1
        if t >= self.next_hb - 1e-9:
            self.send_heartbeat(t)
        if self.requested and t - self.req_sent_t > 5.0:
            self.local_state = ScenarioState.STOPPED
        if self.stopped:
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
        if check_nc or self._heard:   # else no monitor can have changed since the last comparison
            self._heard = False
            self._compare_monitors(t, second, check_nc)
        if self.rx or options.ocu_flood_on_bus or line != indicator:
            return
        self.asleep = True
        self.sleep_until(min(self.next_39 if options.ocu_sends_39 else math.inf, self.next_hb, second + 1.0,
                             self.req_sent_t + 5.0 if self.requested else math.inf,
                             self.stopped_since + 5.0 if self.stopped and t - self.stopped_since < 5.0 else math.inf))

    def _compare_monitors(self, t: float, second: int, check_nc: bool) -> None:
        for unit, m in self.monitors.items():
            if check_nc and m.ok and m.seen is not None and second - int(m.seen) > NC_TIMEOUT_S:
                m.state = UnitState.NC   # the OCU applies only OK -> NC
            if m.state != self.shown_states[unit]:
                self.shown_states[unit] = m.state
                if not m.ok:   # ER or NC
                    self.popups.append((t, f"{unit} {m.state.name}"))
                    self.send(t, dbc.BUZZER_OCU, b"\x01")

    def _decode(self, t: float, fid: int, data: bytes) -> None:
        if fid >> 5 == 40:
            unit = dbc.HEARTBEAT_UNIT.get(fid)
            if unit in self.monitors and self.monitors[unit].heard(t, data):
                self._heard = True
            return
        if not data:
            return
        if fid == dbc.EKF_STATUS:   # 833 and 865 first: the ACU sends both with every INS solution
            self.ekf_status = int.from_bytes(data[:1], "big", signed=True)
        elif fid == dbc.INS_STATUS:
            self.ins_status = data[0]
        elif fid == dbc.STATE_SCENARIO:
            self._acu_state(t, data[0])
        elif fid == dbc.NOTIFICATION and len(data) == 8 and data[0] < 10:
            self._fragments[data[0]] = data[1:]
            if data[0] == 9:
                text = b"".join(self._fragments.get(i, b"       ") for i in range(10)).decode("ascii", "replace")
                self.messages.append(text.rstrip())
                self.popups.append((t, text.rstrip()))
                self._fragments.clear()
                self.send(t, dbc.BUZZER_OCU, b"\x01")
        elif fid == dbc.SCENARIO_CONFIG and len(data) == 8:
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
        elif fid == dbc.SYSTEM_TIME and len(data) == 4:
            self.system_time = int.from_bytes(data, "big")
        elif fid == dbc.LOGGING_MARKER:
            self.logging_marker = int.from_bytes(data[:1], "big", signed=True)
        elif fid == dbc.LOGGING_STATE:
            self.logging_state = data[0]

    def _acu_state(self, t: float, state: int) -> None:
        if state > ScenarioState.REQ_SENT:
            return   # not a state the panel knows
        state = ScenarioState(state)
        self.acu_state = state
        if self.requested and state == ScenarioState.STOPPED:
            return  # ignored until the 5 s fallback
        self.local_state = state
        if state == ScenarioState.FAULT and self.buzzed_for != state:
            self.send(t, dbc.BUZZER_OCU, b"\x02")
            self.buzzed_for = state
        elif state == ScenarioState.FINISHED and self.buzzed_for != state:
            self.send(t, dbc.BUZZER_OCU, b"\x03")
            self.buzzed_for = state
        elif state == ScenarioState.STOPPED:
            self.buzzed_for = None

    # operator's panel actions
    def press_start(self, t: float, scenario_id: int) -> bool:
        """Green on a scenario: 647 only when STOPPED/REQ_SENT and 12 V Auto is off."""
        if self.indicator or self.local_state not in (ScenarioState.STOPPED, ScenarioState.REQ_SENT):
            self.popups.append((t, "DEACTIVATE EXT MODE"))
            return False
        self.send(t, dbc.START_SCENARIO, dbc.encode_u8(scenario_id))
        self.local_state, self.req_sent_t = ScenarioState.REQ_SENT, t
        return True

    def menu_request(self, t: float, frame_id: int, value: int) -> bool:
        """Log and power menu entries; the power menu is blocked while 12 V Auto is on."""
        if frame_id in (dbc.POWER_ACU, dbc.POWER_PDU) and self.indicator:
            self.popups.append((t, "POWER MENU BLOCKED"))
            return False
        self.send(t, frame_id, dbc.encode_u8(value))
        return True
