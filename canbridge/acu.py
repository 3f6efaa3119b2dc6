"""The autopilot's side of the DbW bus: what the ROS ACU did, frame for frame.

``AcuBridge`` is clock-driven and never blocks: ``poll(t)`` drains every received frame into
``status`` (a ``DbwStatus``) and ``counters``; ``tick(t, out)`` sends what is due for the
vehicle output ``out``. In lockstep both run in the one simulation thread off ``t``; on the boat
a ``CommandSender`` thread keeps cmdSteeringACU going while slow work runs (``sender=``).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import can

from canbridge.sender import ZERO_PAYLOAD, CommandSender
from marv_autopilot.core.interfaces import BridgeOutput
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.mission.sequencer import MissionState
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import (WP_NAV_SCENARIO, ActuatorCommand, CommandSource, DbwStatus, PduPower,
                                       ScenarioState, UnitState)
from marv_autopilot.wire import dbc
from marv_autopilot.wire.dbc import standard_frame

HEARTBEAT_PERIOD = 0.1
STATE_PERIOD = 0.1
SYSTEM_TIME_PERIOD = 0.2
LOGGING_PERIOD = 0.5
HEADER_PERIOD = 5.0
PROGRESS_PERIOD = 0.2
DATA_PERIOD = 0.5
DATA2_HEADER = "WP DIST"  # WP_NAV's data 2: distance to the waypoint, m
NOTIFY_MIN_INTERVAL = 1.0
BUZZER_MIN_INTERVAL = 1.0
PDU_POWER_STALE_S = 1.0    # ten log1PDU periods without one: the PDU measurement is gone
NCU_CONFIG_PARAMS = ("MARV_NCU_CURR", "MARV_NCU_STEPS", "MARV_NCU_ACCEL")
VALID_HVP = frozenset({0, 1, 10, 11, 100, 101, 110, 111})
# 833/865 go out with every INS solution (50 Hz) and carry a handful of values: encoded once
_EKF_STATUS_PAYLOAD = {mode: dbc.encode_s8(mode) for mode in (-1, 0, 1, 2, 3, 4)}
_INS_STATUS_PAYLOAD = {value: dbc.encode_u8(value) for value in VALID_HVP}
_SCENARIO_STATES = {int(s): s for s in ScenarioState if ScenarioState.WAITING <= s <= ScenarioState.FINISHED}
_RUNNING = frozenset({ScenarioState.WAITING, ScenarioState.EXECUTING})
_ENDED = frozenset({ScenarioState.FINISHED, ScenarioState.FAULT})
_STATE_PAYLOAD = {s: dbc.encode_u8(int(s)) for s in ScenarioState}
SCENARIO_SLOTS = 8
LOG_MARKER_MAX = 127  # the real counter reached 128 and overflowed the int8 marker
_EPS = 1e-9


def hvp_value(heading_valid: bool, velocity_valid: bool, position_valid: bool) -> int:
    """insStatus 865 value: 100 heading + 10 velocity + 1 position."""
    return 100 * bool(heading_valid) + 10 * bool(velocity_valid) + bool(position_valid)


@dataclass(frozen=True, slots=True)
class DbwEvent:
    """Something that changed on the bus, for the vehicle and the MAVLink edge to report."""

    t: float
    kind: str            # unit, source, auto_12v, start, start_refused, reset, log, power_acu, power_pdu, radar
    unit: str | None = None
    value: int | None = None


def _next_due(due: float, t: float, period: float) -> float:
    """Next deadline on the period grid; if the caller fell behind, restart from ``t``."""
    nxt = due + period
    return nxt if nxt > t + _EPS else t + period


class AcuBridge:
    """The ACU on the DbW bus: unit monitor, 12 V Auto, OCU requests and the periodic senders."""

    UNITS = ("RCU", "PDU", "TCU", "NCU", "UCU", "OCU")

    def __init__(self, bus: can.BusABC, params: ParamStore, *, sender: CommandSender | None = None,
                 day_start_s: float = 0.0, scenario_id: int = WP_NAV_SCENARIO, scenario_name: str = "WP_NAV") -> None:
        if not 0 <= scenario_id < SCENARIO_SLOTS:
            raise ValueError(f"scenario id {scenario_id} outside 0..{SCENARIO_SLOTS - 1}")
        dbc.scenario_config_frame(scenario_id, 0, scenario_name)  # refuses a name the OCU cannot show
        self.bus = bus
        self.params = params
        self.sender = sender
        self.day_start_s = day_start_s
        self.scenario_id = scenario_id
        self.scenario_name = scenario_name
        self.status = DbwStatus()
        # frames sent and handled, kept apart from the named counts; ``counters`` adds them
        self._tx = self._rx = 0
        self._counts: Counter[str] = Counter()
        self._raw_logs: dict[int, bytes] = {}
        self.steering_ref_deg: float | None = None
        self.power_request: int | None = None
        self.radar_request: int | None = None
        self.scenario = ScenarioState.STOPPED
        self.logging = False
        self.logging_marker = -1
        self._log_count = -1
        self._events: list[DbwEvent] = []
        self._last_seen: dict[str, float] = {}
        self._now = 0.0
        self._next = {"hb": 0.0, "cmd": 0.0, "state": 0.0, "time": 0.0, "log": 0.0, "header": 0.0, "progress": 0.0,
                      "data": 0.0}
        self._commanding = False
        self._last_notify = -math.inf
        self._last_buzzer = -math.inf
        self._ncu = params.view(NCU_CONFIG_PARAMS)
        self._ncu_sent = self._ncu.version   # a change since the last configNCU: sent at the next tick
        self._last_progress: str | None = None
        self._can = params.view(("MARV_CAN_CMD_HZ", "MARV_CAN_IDLE_HZ", "MARV_CAN_NC_MS"))
        self._can_seen = self._can.version
        self._nc_check = -math.inf   # no unit can go NC before this: the silence check waits till then
        self._handlers = {
            dbc.STATUS_12V_AUTO: self._on_auto, dbc.STATUS_12V_AUTO_TEMP: self._on_auto,
            dbc.START_SCENARIO: self._on_start, dbc.RESET_SCENARIO: self._on_reset,
            dbc.LOG_DATA: self._on_log_data, dbc.POWER_ACU: self._on_power_acu,
            dbc.POWER_PDU: self._on_power_pdu, dbc.RADAR_CONTROL: self._on_radar,
            dbc.LOG1_NCU: self._on_log1ncu, dbc.LOG1_PDU: self._on_log1pdu, dbc.LOG1_TCU: self._on_log,
            dbc.LOG2_TCU: self._on_log,
        }
        for frame_id in dbc.HEARTBEAT_UNIT:
            if frame_id != dbc.HEARTBEAT["ACU"]:
                self._handlers[frame_id] = self._on_heartbeat
        self._lengths = {m.frame_id: m.length for m in dbc.load_database().messages}

    @property
    def counters(self) -> Counter[str]:
        """Frames sent (tx) and handled (rx), and every anomaly by kind, so far (a snapshot)."""
        counts = self._counts.copy()
        if self._tx:
            counts["tx"] = self._tx
        if self._rx:
            counts["rx"] = self._rx
        return counts

    # ------------------------------------------------------------------ receiving
    def poll(self, t: float) -> None:
        """Drain every frame waiting on the bus, then apply the NC timeouts. Never raises."""
        self._now = t
        while True:
            try:
                msg = self.bus.recv(timeout=0)
            except (can.CanError, OSError):
                self._recv_failed()
                break
            if msg is None:
                break
            self._handle(t, msg)
        if t >= self._nc_check:
            self._nc_check = self._expire(t)
        power = self.status.pdu_power
        if power is not None and t - power.t > PDU_POWER_STALE_S:
            self.status.pdu_power = None   # no more log1PDU: the measurement is absent, not the last one

    def _recv_failed(self) -> None:
        self._counts["recv_error"] += 1
        self.status.bus_ok = False

    def _expire(self, t: float) -> float:
        """Units silent for MARV_CAN_NC_MS go NC; returns when the next one could (less a margin)."""
        nc_s = self._can["MARV_CAN_NC_MS"] / 1000.0
        due = math.inf
        for unit in self.UNITS:
            seen = self._last_seen.get(unit)
            if self.status.units[unit] == UnitState.NC:
                continue
            if seen is None or t - seen > nc_s:
                self.status.units[unit] = UnitState.NC
                self.status.sources.pop(unit, None)
                self._events.append(DbwEvent(t, "unit", unit, int(UnitState.NC)))
            else:
                due = min(due, seen + nc_s - _EPS)
        return due

    def _handle(self, t: float, msg: can.Message) -> None:
        if msg.is_error_frame:
            self._counts["error_frame"] += 1
            return
        if msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
            self._counts["unexpected_format"] += 1
            return
        frame_id = msg.arbitration_id
        handler = self._handlers.get(frame_id)
        if handler is None:
            # Ids in the DBC that the ACU does not act on (the commands on the bus, its own frames,
            # the OCU loop tick) are ignored like the real ACU did; anything else is unknown.
            self._counts["ignored" if frame_id in self._lengths else "unknown_id"] += 1
            return
        data = bytes(msg.data)
        if len(data) != self._lengths[frame_id]:
            self._counts["wrong_dlc"] += 1
            return
        try:
            handler(t, frame_id, data)
        except dbc.CodecError:
            self._counts["undecodable"] += 1
        except ValueError:   # a value outside what the DBC and the firmware define
            self._counts["bad_value"] += 1
        else:
            self._rx += 1

    def _on_auto(self, t: float, frame_id: int, data: bytes) -> None:
        on = data[0] == 1
        if on != self.status.auto_12v:
            self.status.auto_12v = on
            self._events.append(DbwEvent(t, "auto_12v", None, int(on)))
            if on:
                self.send_ncu_config()

    def _on_heartbeat(self, t: float, frame_id: int, data: bytes) -> None:
        unit = dbc.HEARTBEAT_UNIT[frame_id]
        try:
            state = UnitState(data[0])
            source = CommandSource(data[2]) if len(data) == 3 else None
        except ValueError:
            raise ValueError(f"heartbeat {list(data)} outside status 0..2 / source 0..3") from None
        self._last_seen[unit] = t
        self._nc_check = min(self._nc_check, t + self._can["MARV_CAN_NC_MS"] / 1000.0 - _EPS)
        if state != self.status.units[unit]:
            self.status.units[unit] = state
            self._events.append(DbwEvent(t, "unit", unit, int(state)))
        if source is not None:
            if self.status.sources.get(unit) != source:
                self.status.sources[unit] = source
                self._events.append(DbwEvent(t, "source", unit, int(source)))

    def _on_log1ncu(self, t: float, frame_id: int, data: bytes) -> None:
        self.status.steering_measured_deg, self.steering_ref_deg = dbc.decode_log1ncu(data)

    def _on_log1pdu(self, t: float, frame_id: int, data: bytes) -> None:
        self._on_log(t, frame_id, data)
        v = dbc.decode(frame_id, data)
        self.status.pdu_power = PduPower(t, v["log1PDU_AcuCurrent"], v["log1PDU_DbIntCurrent"],
                                         v["log1PDU_DbExtCurrent"], v["log1PDU_DbIntAutoCurrent"],
                                         v["log1PDU_DbExtAutoCurrent"], v["log1PDU_IntTemp"])

    def _on_log(self, t: float, frame_id: int, data: bytes) -> None:
        self._raw_logs[frame_id] = data   # decoded when asked for: they come at up to 30 Hz each

    @property
    def logs(self) -> dict[str, dict[str, Any]]:
        """The latest log1PDU/log1TCU/log2TCU frames, decoded with the DBC, by message name."""
        db = dbc.load_database()
        return {db.get_message_by_frame_id(i).name: dbc.decode(i, d) for i, d in self._raw_logs.items()}

    def _on_start(self, t: float, frame_id: int, data: bytes) -> None:
        scenario = data[0]
        if scenario >= SCENARIO_SLOTS:
            raise ValueError(f"startScenario {scenario} beyond the {SCENARIO_SLOTS} slots")
        tcu, ncu = self.status.units["TCU"], self.status.units["NCU"]
        if tcu != UnitState.OK or ncu != UnitState.OK:
            # The real handler's refusal, shown on the OCU.
            self._events.append(DbwEvent(t, "start_refused", None, scenario))
            self._send_notification(f"COULD NOT#START# #NODE#STATUS:# #TCU: {tcu.name}#NCU: {ncu.name}#")
            return
        self.status.start_requested = scenario
        self._events.append(DbwEvent(t, "start", None, scenario))

    def _on_reset(self, t: float, frame_id: int, data: bytes) -> None:
        self.status.reset_requested = True
        self._set_logging(False)
        self._events.append(DbwEvent(t, "reset"))

    def _on_log_data(self, t: float, frame_id: int, data: bytes) -> None:
        if data[0] > 1:
            raise ValueError(f"logData option {data[0]} is not 0 or 1")
        self._set_logging(data[0] == 1)
        self._events.append(DbwEvent(t, "log", None, data[0]))

    def _on_power_acu(self, t: float, frame_id: int, data: bytes) -> None:
        if data[0] not in (1, 2):
            raise ValueError(f"powerACU option {data[0]} is not 1 or 2")
        self.power_request = data[0]
        self._events.append(DbwEvent(t, "power_acu", None, data[0]))

    def _on_power_pdu(self, t: float, frame_id: int, data: bytes) -> None:
        self._events.append(DbwEvent(t, "power_pdu", None, data[0]))  # for the PDU; reported only

    def _on_radar(self, t: float, frame_id: int, data: bytes) -> None:
        self.radar_request = data[0]
        self._events.append(DbwEvent(t, "radar", None, data[0]))

    def drain_events(self) -> list[DbwEvent]:
        events, self._events = self._events, []
        return events

    # ------------------------------------------------------------------ sending
    def _send(self, frame_id: int, data: bytes) -> None:
        try:
            self.bus.send(standard_frame(self._now, frame_id, data), timeout=0)
        except (can.CanError, OSError):
            self._counts["send_error"] += 1
            self.status.bus_ok = False
            return
        self.status.bus_ok = True
        self._tx += 1

    def command_payload(self, command: ActuatorCommand) -> bytes:
        """The 33 payload: clamped to the DBC ranges; a non-finite command becomes all zero."""
        aps, rps, angle = command.throttle_pct, command.reverse_pct, command.steering_deg
        if not (math.isfinite(aps) and math.isfinite(rps) and math.isfinite(angle)):
            self._counts["bad_command"] += 1
            return dbc.encode_steering(0.0, 0.0, 0.0)
        return dbc.encode_steering(clamp(aps, 0.0, 100.0), clamp(rps, 0.0, 100.0), clamp(angle, -327.68, 327.67))

    def tick(self, t: float, out: BridgeOutput) -> None:
        """Send what is due at ``t`` for the vehicle output ``out``."""
        self._now = t
        nxt = self._next
        if self._ncu.version != self._ncu_sent:   # a PARAM_SET, sent from the bridge's own thread
            self.send_ncu_config()
        if self._can.version != self._can_seen:   # a new MARV_CAN_NC_MS: the next silence check now
            self._can_seen = self._can.version
            self._nc_check = -math.inf
        if t >= nxt["hb"] - _EPS:
            self._send(dbc.HEARTBEAT["ACU"], b"\x01\x00")
            nxt["hb"] = _next_due(nxt["hb"], t, HEARTBEAT_PERIOD)
        self._tick_command(t, out)

        state = self._scenario_of(out)
        if state != self.scenario:
            self._scenario_changed(self.scenario, state)
            self.scenario = state
            nxt["state"] = t  # the OCU sees every change at once
        if t >= nxt["state"] - _EPS:
            self._send(dbc.STATE_SCENARIO, _STATE_PAYLOAD[state])
            nxt["state"] = _next_due(nxt["state"], t, STATE_PERIOD)
        if t >= nxt["header"] - _EPS:
            self._send(dbc.SCENARIO_CONFIG, dbc.scenario_config_frame(self.scenario_id, 0, self.scenario_name))
            self._send(dbc.SCENARIO_CONFIG, dbc.scenario_config_frame(self.scenario_id, 4, DATA2_HEADER))
            nxt["header"] = _next_due(nxt["header"], t, HEADER_PERIOD)
        self._tick_progress(t, state, out)
        if t >= nxt["log"] - _EPS:
            self._send_logging()
            nxt["log"] = _next_due(nxt["log"], t, LOGGING_PERIOD)
        if t >= nxt["time"] - _EPS:
            self._send(dbc.SYSTEM_TIME, dbc.encode_system_time(int(self.day_start_s + t)))
            nxt["time"] = _next_due(nxt["time"], t, SYSTEM_TIME_PERIOD)

    def _scenario_of(self, out: BridgeOutput) -> ScenarioState:
        """The vehicle's own ``scenario_state``. One outside WAITING..FINISHED is a bug in the
        vehicle: counted, and ``ScenarioState.of`` decides from the output's fields instead."""
        given = out.scenario_state
        state = _SCENARIO_STATES.get(given) if isinstance(given, int) else None
        if state is None:
            self._counts["bad_scenario_state"] += 1
            state = ScenarioState.of(out.want_control, out.armed, out.failsafe,
                                     out.mission_state == MissionState.COMPLETE)
        return state

    def _tick_progress(self, t: float, state: ScenarioState, out: BridgeOutput) -> None:
        """Progress "seq/total" at <= 5 Hz while running, and its last change at FINISHED/FAULT;
        the waypoint distance as data 2 at <= 2 Hz while running, as WP_NAV showed it."""
        running = state in _RUNNING
        if (running or state in _ENDED) and t >= self._next["progress"] - _EPS:
            progress = f"{out.mission_seq}/{out.mission_total}"   # formatted only when it may be sent
            if running or progress != self._last_progress:
                if len(progress) <= dbc.SCENARIO_TEXT_CHARS:  # the real ACU dropped longer strings too
                    self._send(dbc.SCENARIO_CONFIG, dbc.scenario_config_frame(self.scenario_id, 1, progress))
                    self._last_progress = progress
                self._next["progress"] = _next_due(self._next["progress"], t, PROGRESS_PERIOD)
        if running and t >= self._next["data"] - _EPS:
            wp_dist = out.wp_dist
            if math.isfinite(wp_dist):
                text = f"{wp_dist:.0f}"
                if len(text) <= dbc.SCENARIO_TEXT_CHARS:
                    self._send(dbc.SCENARIO_CONFIG, dbc.scenario_config_frame(self.scenario_id, 5, text))
                self._next["data"] = _next_due(self._next["data"], t, DATA_PERIOD)

    def _tick_command(self, t: float, out: BridgeOutput) -> None:
        """33 at the command rate while commanding, zeros at the idle rate while waiting for 12 V Auto."""
        if out.want_control and self.status.auto_12v:
            rate, payload = self._can["MARV_CAN_CMD_HZ"], self.command_payload(out.command)
        elif out.want_control:
            rate, payload = self._can["MARV_CAN_IDLE_HZ"], ZERO_PAYLOAD
        else:
            rate, payload = 0.0, b""
        active = rate > 0
        if self.sender is not None:
            self.sender.update(payload, rate, active)
            return
        if not active:
            self._commanding = False
            return
        if not self._commanding or t >= self._next["cmd"] - _EPS:
            self._send(dbc.CMD_STEERING_ACU, payload)
            self._next["cmd"] = _next_due(self._next["cmd"] if self._commanding else t, t, 1.0 / rate)
            self._commanding = True

    def _scenario_changed(self, old: ScenarioState, new: ScenarioState) -> None:
        # The handler started logging when a scenario was accepted and stopped it at its end.
        if new in (ScenarioState.WAITING, ScenarioState.EXECUTING) and old not in (
                ScenarioState.WAITING, ScenarioState.EXECUTING):
            self._set_logging(True)
        elif new in (ScenarioState.FINISHED, ScenarioState.FAULT, ScenarioState.STOPPED) and old in (
                ScenarioState.WAITING, ScenarioState.EXECUTING):
            self._set_logging(False)

    def _set_logging(self, on: bool) -> None:
        if on == self.logging:
            return  # duplicate start or stop: ignored, as the real logger did
        self.logging = on
        if on:
            self._log_count = min(self._log_count + 1, LOG_MARKER_MAX)
        self.logging_marker = self._log_count if on else -1
        self._next["log"] = self._now  # 769/801 go out on every change

    def _send_logging(self) -> None:
        self._send(dbc.LOGGING_MARKER, dbc.encode_s8(self.logging_marker))
        self._send(dbc.LOGGING_STATE, dbc.encode_u8(int(self.logging)))

    # ------------------------------------------------------------------ requests
    def notify(self, text: str) -> bool:
        """Popup on the OCU (897, ten frames); at most one per second like the real ACU, else dropped."""
        if self._now - self._last_notify < NOTIFY_MIN_INTERVAL:
            self._counts["notify_dropped"] += 1
            return False
        self._send_notification(dbc.format_notification(text))
        return True

    def _send_notification(self, text: str) -> None:
        self._last_notify = self._now
        for frame in dbc.notification_frames(text):
            self._send(dbc.NOTIFICATION, frame)

    def buzzer(self, code: int) -> bool:
        """Buzzer pattern 1..4 on the UCU (705); at most one per second, else dropped."""
        if code not in (1, 2, 3, 4):
            raise ValueError(f"buzzer code {code!r} is not 1..4")
        if self._now - self._last_buzzer < BUZZER_MIN_INTERVAL:
            self._counts["buzzer_dropped"] += 1
            return False
        self._last_buzzer = self._now
        self._send(dbc.BUZZER_ACU, dbc.encode_u8(code))
        return True

    def ins_update(self, ekf_solution_mode: int, hvp: int) -> None:
        """ekfStatus 833 and insStatus 865, one frame each per INS solution (the ROS ACU sent 833 eight times)."""
        try:
            ekf, ins = _EKF_STATUS_PAYLOAD.get(ekf_solution_mode), _INS_STATUS_PAYLOAD.get(hvp)
        except TypeError:   # unhashable: not a status value either
            ekf = ins = None
        if ekf is None:
            raise ValueError(f"EKF solution mode {ekf_solution_mode!r} is not -1..4")
        if ins is None:
            raise ValueError(f"insStatus {hvp!r} is not a sum of 100/10/1 flags")
        self._send(dbc.EKF_STATUS, ekf)
        self._send(dbc.INS_STATUS, ins)

    def send_ncu_config(self) -> None:
        """configNCU 641, three frames: max current, full-step resolution, max acceleration."""
        self._ncu_sent = self._ncu.version
        for config_type, name in enumerate(NCU_CONFIG_PARAMS):
            self._send(dbc.CONFIG_NCU, dbc.encode_config_ncu(config_type, self._ncu.get_int(name)))
