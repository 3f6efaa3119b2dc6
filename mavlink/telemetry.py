"""Telemetry: what the vehicle streams, at which rates, and how clients change them.

Messages are built from the vehicle's state only (NavState, DbwStatus, last output, mission
state). Rates are per link, as ArduPilot keeps them per serial port: each link starts from the
reference rates (``DEFAULT_RATES_HZ``), overlaid by its ``SRn_`` group parameters (n = the link's
place among the URLs), and follows the REQUEST_DATA_STREAM (ArduPilot stream groups) and
MAV_CMD_SET_MESSAGE_INTERVAL that arrive on it; what one station asks for never changes what
another link carries. Requests live in memory only (ArduPilot's default: stream rates are not
persisted unless asked); the parameters are the persisted, per-link baseline.

A radio link (``?radio=BAUD``, or any serial link at its baud) has a byte budget of BAUD/10
bytes/s; its baseline is scaled down, from the wire size of each message (full payload, signed),
until it uses at most ``RADIO_SHARE`` of it, so that parameters, missions and commands still get
through. RADIO_STATUS from the radio then stretches every interval on that link as ArduPilot's
stream slowdown does: its free transmit buffer (``txbuf``, percent) below 50 adds 20 ms, below 20
adds 60 ms (up to 2 s); above 90 takes 20 ms off and above 95 takes 40 ms off until it is gone.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from marv_autopilot.core.interfaces import MavlinkVehicle
from marv_autopilot.core.mission.sequencer import MissionState
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import UnitState
from mavlink import heartbeat as hb
from mavlink.core import Out, Sender
from mavlink.dialect import mav
from mavlink.guided import position_target_global_int
from mavlink.manual_control import rc_channels

M = mav
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 1.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
    M.MAVLINK_MSG_ID_CURRENT_MODE: 0.5,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 1.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 1.0,
    M.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,   # only while a fence exists
}
# ArduPilot Rover stream groups (MAV_DATA_STREAM id -> messages) that this vehicle has
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                        M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
                                        M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
                                        M.MAVLINK_MSG_ID_FENCE_STATUS),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
MAX_RATE_HZ = 10.0   # what a 57.6 kbit/s radio carries for one message beside the rest
UNKNOWN_U16 = 65535
SR_GROUPS: dict[str, int] = {   # SRn_ parameter suffix -> the MAV_DATA_STREAM it rates (ArduPilot's names)
    "EXT_STAT": M.MAV_DATA_STREAM_EXTENDED_STATUS, "POSITION": M.MAV_DATA_STREAM_POSITION,
    "RC_CHAN": M.MAV_DATA_STREAM_RC_CHANNELS, "EXTRA1": M.MAV_DATA_STREAM_EXTRA1,
    "EXTRA2": M.MAV_DATA_STREAM_EXTRA2, "EXTRA3": M.MAV_DATA_STREAM_EXTRA3,
}
RADIO_SHARE = 0.6          # of a radio's bytes/s the default streams may use: >= 30 % headroom with margin
SIGNATURE_BYTES = 13       # a key may be set at any time: budgets count every frame as signed
SLOWDOWN_MAX_S = 2.0       # ArduPilot's RADIO_STATUS stream slowdown: limit, steps and thresholds
TXBUF_VERY_LOW, TXBUF_LOW, TXBUF_OK, TXBUF_PLENTY = 20, 50, 90, 95

INT16_UNKNOWN = 32767   # BATTERY_STATUS temperature "unknown"

# SYS_STATUS sensor bits
GPS = M.MAV_SYS_STATUS_SENSOR_GPS
AHRS = M.MAV_SYS_STATUS_AHRS
MOTORS = M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
RC = M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
GEOFENCE = M.MAV_SYS_STATUS_GEOFENCE
GYRO_ACCEL_MAG = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG

POS_SIGMA_OK_M = 5.0          # position sigma that EKF_STATUS_REPORT calls a test ratio of 1
HEADING_SIGMA_OK_RAD = 0.1


def _cdeg(rad: float) -> int:
    return int(round(math.degrees(rad) % 360.0 * 100)) % 36000


def mission_total(vehicle: MavlinkVehicle) -> int:
    """Items excluding home; 65535 when there is no mission."""
    items = vehicle.plan.missions.get(0, [])
    return len(items) - 1 if len(items) > 1 else UNKNOWN_U16


def wire_bytes(msg_id: int) -> int:
    """A MAVLink 2 frame of ``msg_id`` at its full payload, signed: what a budget must count."""
    return mav.HEADER_LEN_V2 + 2 + mav.mavlink_map[msg_id].unpacker.size + SIGNATURE_BYTES


def stream_bytes_per_s(intervals: dict[int, float | None]) -> float:
    """Bytes/s of the streams at ``intervals`` plus the 1 Hz HEARTBEAT."""
    load = float(wire_bytes(M.MAVLINK_MSG_ID_HEARTBEAT))
    for msg_id, interval in intervals.items():
        if interval:
            load += wire_bytes(msg_id) / interval
    return load


class LinkStreams:
    """One link's schedule: baseline (defaults, SRn_ parameters, radio budget), the requests that
    arrived on it, and the RADIO_STATUS slowdown."""

    def __init__(self, index: int | None, radio_baud: int | None, params: ParamStore) -> None:
        self.index = index
        self.radio_baud = radio_baud
        names = [f"SR{index}_{g}" for g in SR_GROUPS] if index is not None else []
        self.rates = params.view([n for n in names if n in params.as_dict()])
        self.requested: dict[int, float | None] = {}   # msg_id -> interval (None: off) asked on this link
        self.slowdown_s = 0.0
        self.next: dict[int, float] = {}
        self.wake = -math.inf
        self._baseline_at: int | None = None
        self._baseline: dict[int, float | None] = {}

    @property
    def budget_bytes_s(self) -> float | None:
        """A radio's capacity: 10 bits a byte on the serial line (start, 8 data, stop)."""
        return self.radio_baud / 10.0 if self.radio_baud else None

    def baseline(self) -> dict[int, float | None]:
        """Intervals before requests: the reference rates, the SRn_ groups set (>= 0), the budget."""
        if self._baseline_at == self.rates.version:
            return self._baseline
        intervals: dict[int, float | None] = {i: 1.0 / hz for i, hz in DEFAULT_RATES_HZ.items()}
        intervals[M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE] = None
        for suffix, stream in SR_GROUPS.items():
            hz = self.rates.get(f"SR{self.index}_{suffix}", -1.0)
            if hz >= 0:
                for msg_id in STREAM_GROUPS[stream]:
                    intervals[msg_id] = 1.0 / hz if hz > 0 else None
        budget = self.budget_bytes_s
        if budget is not None:
            heartbeat = stream_bytes_per_s({})   # never slowed: the link's sign of life
            streams = stream_bytes_per_s(intervals) - heartbeat
            scale = min(1.0, max(0.0, RADIO_SHARE * budget - heartbeat) / streams) if streams > 0 else 1.0
            scale = max(scale, 1e-3)
            intervals = {i: (v / scale if v else v) for i, v in intervals.items()}
        self._baseline, self._baseline_at = intervals, self.rates.version
        self.wake = -math.inf
        return intervals

    def interval(self, msg_id: int) -> float | None:
        """The interval asked for on this link, else its baseline; None when off."""
        if msg_id in self.requested:
            return self.requested[msg_id]
        return self.baseline().get(msg_id)

    def intervals(self) -> dict[int, float | None]:
        return {**self.baseline(), **self.requested}

    def request(self, msg_id: int, interval: float | None, default: bool = False) -> None:
        if default:
            self.requested.pop(msg_id, None)
        else:
            self.requested[msg_id] = interval
        self.next.pop(msg_id, None)   # due at the next tick
        self.wake = -math.inf

    def radio_status(self, txbuf: int) -> None:
        """Stretch or relax every interval from the radio's free transmit buffer (percent)."""
        if txbuf < TXBUF_VERY_LOW and self.slowdown_s < SLOWDOWN_MAX_S:
            self.slowdown_s += 0.06
        elif txbuf < TXBUF_LOW and self.slowdown_s < SLOWDOWN_MAX_S:
            self.slowdown_s += 0.02
        elif txbuf > TXBUF_PLENTY and self.slowdown_s > 0.2:
            self.slowdown_s -= 0.04
        elif txbuf > TXBUF_OK and self.slowdown_s > 0:
            self.slowdown_s = max(0.0, self.slowdown_s - 0.02)

    def due(self, t: float) -> list[int]:
        """The messages due at ``t``; advances their schedule."""
        if self._baseline_at != self.rates.version:
            self.baseline()   # an SRn_ parameter changed: the new rates apply now
        if t + 1e-9 < self.wake:
            return []
        wake, out = math.inf, []
        for msg_id, interval in self.intervals().items():
            if interval is None:
                continue
            due = self.next.get(msg_id, t)
            if t + 1e-9 < due:
                wake = min(wake, due)
                continue
            # keep cadence; never burst after a stall
            self.next[msg_id] = due = max(due + interval + self.slowdown_s, t)
            wake = min(wake, due)
            out.append(msg_id)
        self.wake = wake
        return out


class Telemetry:
    """Builds the streamed messages and keeps each link's rates (``add_link``)."""

    def __init__(self, vehicle: MavlinkVehicle, params: ParamStore,
                 link_stats: Callable[[], tuple[int, int]] | None = None,
                 unix_time: Callable[[], float] = time.time) -> None:
        self.vehicle = vehicle
        self.params = params
        self.link_stats = link_stats or (lambda: (0, 0))
        self.unix_time = unix_time
        self.links: dict[Any, LinkStreams] = {}   # link (the endpoint's Link; any key in tests) -> its schedule
        self.now = 0.0   # the vehicle time of the last tick: time_boot_ms of one-shot replies
        self.builders: dict[int, Callable[[float], Any | None]] = {
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.nav_controller_output,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output_raw,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status_report,
            M.MAVLINK_MSG_ID_FENCE_STATUS: self.fence_status,
            M.MAVLINK_MSG_ID_CURRENT_MODE: lambda t: hb.current_mode(int(self.vehicle.mode)),
            M.MAVLINK_MSG_ID_RC_CHANNELS: lambda t: rc_channels(self.vehicle, t),
            M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: lambda t: position_target_global_int(self.vehicle, t),
            # only when asked for (QGC does): a boat has no VTOL or landed state
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: lambda t: M.MAVLink_extended_sys_state_message(
                M.MAV_VTOL_STATE_UNDEFINED, M.MAV_LANDED_STATE_UNDEFINED),
        }

    # --- rates --------------------------------------------------------------------------------
    def add_link(self, link: Any, index: int | None = None, radio_baud: int | None = None) -> LinkStreams:
        """Stream to ``link``: its SRn_ parameters are those of ``index``, a radio if ``radio_baud``."""
        streams = self.links[link] = LinkStreams(index, radio_baud, self.params)
        return streams

    def streams(self, link: Any) -> LinkStreams:
        """The schedule of ``link`` (a link not added yet gets the defaults)."""
        return self.links.get(link) or self.add_link(link)

    def set_interval(self, msg_id: int, interval_us: float, link: Any = None) -> str:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics on ``link``; returns the MAV_RESULT name."""
        if msg_id not in self.builders or not math.isfinite(interval_us):
            return "UNSUPPORTED" if msg_id not in self.builders else "DENIED"
        streams = self.streams(link)
        if interval_us < 0:
            streams.request(msg_id, None)
        elif interval_us == 0:
            streams.request(msg_id, None, default=True)
        else:
            streams.request(msg_id, max(interval_us / 1e6, 1.0 / MAX_RATE_HZ))
        return "ACCEPTED"

    def interval_us(self, msg_id: int, link: Any = None) -> int:
        """MESSAGE_INTERVAL semantics on ``link``: -1 disabled, 0 not available, else µs."""
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return 1_000_000
        if msg_id not in self.builders:
            return 0
        interval = self.streams(link).interval(msg_id)
        return -1 if interval is None else int(interval * 1e6)

    def request_data_stream(self, msg: Any, link: Any = None) -> None:
        """REQUEST_DATA_STREAM on ``link``: a rate for a whole ArduPilot stream group (0 = ALL)."""
        groups = STREAM_GROUPS.values() if msg.req_stream_id == M.MAV_DATA_STREAM_ALL \
            else [STREAM_GROUPS.get(msg.req_stream_id, ())]
        rate = min(float(msg.req_message_rate), MAX_RATE_HZ)
        streams = self.streams(link)
        for group in groups:
            for msg_id in group:
                streams.request(msg_id, 1.0 / rate if msg.start_stop and rate > 0 else None)

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        link = sender.route.link if sender.route is not None else None
        kind = msg.get_type()
        if kind == "REQUEST_DATA_STREAM":
            self.request_data_stream(msg, link)
        elif kind in ("RADIO_STATUS", "RADIO"):
            self.streams(link).radio_status(int(msg.txbuf))
        return []

    def tick(self, t: float) -> list[Out]:
        """Each link's due messages, addressed to that link; a message is built once per tick."""
        self.now = t
        out: list[Out] = []
        built: dict[int, Any] = {}
        for link, streams in self.links.items():
            for msg_id in streams.due(t):
                if msg_id not in built:
                    built[msg_id] = self.builders[msg_id](t)
                if built[msg_id] is not None:
                    out.append(Out(built[msg_id], link=link))
        return out

    def build(self, msg_id: int, t: float) -> Any | None:
        builder = self.builders.get(msg_id)
        return builder(t) if builder else None

    # --- builders -------------------------------------------------------------------------------
    @staticmethod
    def _boot_ms(t: float) -> int:
        return int(max(t, 0.0) * 1000) & 0xFFFFFFFF

    def _nav(self) -> Any | None:
        """The navigation state, or None if there is none or it holds a non-finite value."""
        nav = self.vehicle.nav
        if nav is None:
            return None
        values = (nav.lat, nav.lon, nav.psi, nav.u, nav.r, nav.vel_n, nav.vel_e, nav.pos_sigma_m, nav.heading_sigma_rad)
        return nav if all(math.isfinite(x) for x in values) else None

    def _fence_present(self) -> bool:
        return bool(self.vehicle.plan.missions.get(1))

    def sensors(self) -> tuple[int, int, int]:
        """SYS_STATUS present/enabled/health from the INS (or EKF), DbW units, pre-arm checks and the fence.

        The geofence is present while a fence is loaded, enabled with FENCE_ENABLE, and healthy unless
        the boat is outside it now, as ArduPilot sets the bits: a ground station reads an unhealthy
        fence as a breach (MAVProxy says "fence breach"), so health is never left unset without one.
        """
        nav, dbw = self._nav(), self.vehicle.dbw
        present = GPS | AHRS | GYRO_ACCEL_MAG | MOTORS | RC | PREARM
        enabled = present
        health = 0 if self.vehicle.fence_status.breached else GEOFENCE
        if self._fence_present():
            present |= GEOFENCE
            if self.params.get_int("FENCE_ENABLE"):
                enabled |= GEOFENCE
        if nav is not None and nav.trusted:
            health |= GPS | AHRS | GYRO_ACCEL_MAG
        units = dbw.units if dbw is not None else {}
        if dbw is not None and dbw.bus_ok and units.get("TCU") == UnitState.OK and units.get("NCU") == UnitState.OK:
            health |= MOTORS
        if units.get("RCU") == UnitState.OK:
            health |= RC
        if not self.vehicle.prearm_failures():
            health |= PREARM
        return present, enabled, health

    def sys_status(self, t: float) -> Any:
        present, enabled, health = self.sensors()
        received, bad = self.link_stats()
        drop = int(min(10000, 10000 * bad / max(1, received + bad)))
        return M.MAVLink_sys_status_message(present, enabled, health, 0, UNKNOWN_U16, self._power()[0], -1,
                                            drop, min(bad, UNKNOWN_U16), 0, 0, 0, 0)

    def global_position_int(self, t: float) -> Any | None:
        nav = self._nav()
        if nav is None:
            return None
        home = self.vehicle.plan.home   # (lat, lon, alt AMSL) or None before the first fix
        rel_alt = -int(home[2] * 1000) if home else 0
        return M.MAVLink_global_position_int_message(
            self._boot_ms(t), int(round(nav.lat * 1e7)), int(round(nav.lon * 1e7)), 0, rel_alt,
            int(round(nav.vel_n * 100)), int(round(nav.vel_e * 100)), 0, _cdeg(nav.psi))

    def attitude(self, t: float) -> Any | None:
        nav = self._nav()
        if nav is None:
            return None
        psi = math.atan2(math.sin(nav.psi), math.cos(nav.psi))
        return M.MAVLink_attitude_message(self._boot_ms(t), 0.0, 0.0, psi, 0.0, 0.0, nav.r)

    def _throttle_pct(self) -> float:
        out = self.vehicle.last_output
        cmd = getattr(out, "command", None)
        if cmd is None:
            return 0.0
        return cmd.throttle_pct - cmd.reverse_pct

    def vfr_hud(self, t: float) -> Any | None:
        nav = self._nav()
        if nav is None:
            return None
        heading = int(math.degrees(nav.psi) % 360.0) % 360
        return M.MAVLink_vfr_hud_message(nav.u, nav.sog, heading, int(round(max(-100, min(100, self._throttle_pct())))),
                                         0.0, 0.0)

    def gps_raw_int(self, t: float) -> Any:
        nav = self._nav()
        if nav is None:
            return M.MAVLink_gps_raw_int_message(0, M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, UNKNOWN_U16, UNKNOWN_U16,
                                                 UNKNOWN_U16, UNKNOWN_U16, 255)
        fix = M.GPS_FIX_TYPE_3D_FIX if nav.trusted else M.GPS_FIX_TYPE_NO_FIX
        eph = int(min(UNKNOWN_U16 - 1, nav.pos_sigma_m * 100))
        cog = _cdeg(math.atan2(nav.vel_e, nav.vel_n)) if nav.sog > 0.1 else UNKNOWN_U16
        return M.MAVLink_gps_raw_int_message(int(self.unix_time() * 1e6), fix, int(round(nav.lat * 1e7)),
                                             int(round(nav.lon * 1e7)), 0, eph, UNKNOWN_U16,
                                             int(min(UNKNOWN_U16 - 1, nav.sog * 100)), cog, 255)

    def home_position(self, t: float) -> Any | None:
        home = self.vehicle.plan.home   # (lat, lon, alt AMSL) or None before the first fix
        if home is None:
            return None
        lat, lon, alt = home
        return M.MAVLink_home_position_message(int(round(lat * 1e7)), int(round(lon * 1e7)), int(alt * 1000),
                                               0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    def _power(self) -> tuple[int, int]:
        """(current cA, temperature cdegC) from the PDU's log1PDU, each -1 / INT16_MAX when it sends none."""
        dbw = self.vehicle.dbw
        power = dbw.pdu_power if dbw is not None else None
        if power is None:
            return -1, INT16_UNKNOWN
        return int(min(32767, round(power.total_ma / 10))), int(max(-32768, min(32766, round(power.temperature_c * 100))))

    def battery_status(self, t: float) -> Any:
        """The 12 V supply of the ACU and DbW as the PDU measures it: the current of its branches summed
        and its own temperature. It measures no voltage and nothing counts charge, so those say "unknown"
        (and everything does while no log1PDU comes: the boat's PDU keeps its CAN silent)."""
        current, temperature = self._power()
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_AVIONICS, M.MAV_BATTERY_TYPE_UNKNOWN,
                                                temperature, [UNKNOWN_U16] * 10, current, -1, -1, -1)

    def fence_status(self, t: float) -> Any | None:
        """FENCE_STATUS while a fence is loaded: breached now, breaches so far, and the last one's time.
        The boat answers a breach with FENCE_ACTION (RTL or HOLD), not by limiting its speed."""
        if not self._fence_present():
            return None
        fs = self.vehicle.fence_status
        last_ms = self._boot_ms(fs.last_breach_t) if fs.last_breach_t is not None else 0
        return M.MAVLink_fence_status_message(int(fs.breached), min(fs.count, UNKNOWN_U16),
                                              M.FENCE_BREACH_BOUNDARY if fs.breached else M.FENCE_BREACH_NONE,
                                              last_ms, M.FENCE_MITIGATE_NONE)

    def mission_current(self, t: float) -> Any:
        v = self.vehicle
        total = mission_total(v)
        state = int(v.mission_state)
        running = state in (MissionState.ACTIVE, MissionState.PAUSED)
        mode = 1 if int(v.mode) == ModeNumber.AUTO else (2 if running else 0)
        return M.MAVLink_mission_current_message(int(v.mission_seq), total, state, mode)

    def nav_controller_output(self, t: float) -> Any | None:
        v = self.vehicle
        s = v.nav_status
        if int(v.mode) not in hb.GUIDED_FLAG_MODES or s is None:
            return None

        def finite(x: float) -> float:
            return x if math.isfinite(x) else 0.0
        return M.MAVLink_nav_controller_output_message(
            0.0, 0.0, int(round(finite(s.nav_bearing))), int(round(finite(s.target_bearing))),
            int(min(UNKNOWN_U16, max(0.0, finite(s.wp_dist)))), 0.0, 0.0, finite(s.xtrack))

    def servo_output_raw(self, t: float) -> Any:
        """Rover channel layout: SERVO1 steering (1000 = full port), SERVO3 throttle (1500 neutral)."""
        out = self.vehicle.last_output
        cmd = out.command if out is not None else None
        steer_max = float(self.params["MARV_STEER_MAX"])
        if cmd is None:
            steer_pwm, thr_pwm = 1500, 1500
        else:
            steer = max(-1.0, min(1.0, cmd.steering_deg / steer_max))
            steer_pwm = int(round(1500 - 500 * steer))
            thr_pwm = int(round(1500 + 5 * max(-100.0, min(100.0, self._throttle_pct()))))
        return M.MAVLink_servo_output_raw_message(int(max(t, 0) * 1e6) & 0xFFFFFFFF, 0, steer_pwm, 0, thr_pwm,
                                                  0, 0, 0, 0, 0)

    def system_time(self, t: float) -> Any:
        return M.MAVLink_system_time_message(int(self.unix_time() * 1e6), self._boot_ms(t))

    def ekf_status_report(self, t: float) -> Any:
        """Flags and test ratios (1 = the limit) from the estimator's own sigmas."""
        nav = self._nav()
        if nav is None or not nav.trusted:
            return M.MAVLink_ekf_status_report_message(0, 0.0, 0.0, 0.0, 0.0, 0.0)
        flags = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_REL | M.EKF_POS_HORIZ_ABS
                 | M.EKF_PRED_POS_HORIZ_REL | M.EKF_PRED_POS_HORIZ_ABS)
        pos = nav.pos_sigma_m / POS_SIGMA_OK_M
        return M.MAVLink_ekf_status_report_message(flags, pos, pos, 0.0, nav.heading_sigma_rad / HEADING_SIGMA_OK_RAD,
                                                   0.0)

