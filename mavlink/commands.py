"""Command protocol: COMMAND_LONG / COMMAND_INT answered exactly once, retries not re-executed.

``t`` here is protocol time (the retry window); the vehicle acts on its own clock (the time of
its last step), so the endpoint may run protocol timers on the wall clock under a fast SITL.

A retry is the same command with the same parameters from the same sender within ``RETRY_S`` of
the last one, while the vehicle is still in the mode and arming state that command left it in: it
gets the previous COMMAND_ACK again and the command is not run twice (clients resend with
``confirmation`` 0, so it cannot be relied on). Once the vehicle has moved on by itself (the
operator took over, a failsafe changed mode), the same command is a new request and runs: FOLLOW
asked again within 3 s of a takeover was answered ACCEPTED from the cache and left the boat in
MANUAL. Only commands with an effect are
de-duplicated; requests (REQUEST_MESSAGE, GET_HOME_POSITION, ...) are simply answered again.
Unknown commands are UNSUPPORTED at once, never silence.

Arming waits for a person (the operator engaging 12 V Auto), so ARM is never ACCEPTED before the
boat is armed: it is answered IN_PROGRESS (progress 255, "unknown": a person has no percentage)
at once and again every ``ARM_PROGRESS_S``, then ACCEPTED when armed or FAILED, with the reason in
a STATUSTEXT, when the wait ends. MAVSDK (MavlinkCommandSender) restarts its time-out at each
IN_PROGRESS (to retries x 0.5 s = 1.5 s) and returns from ``arm()`` only on the final answer;
QGroundControl keeps the command open, stops retrying it and restarts its 3 s ack time-out at each
IN_PROGRESS (silence past it is "Vehicle did not respond"); MAVProxy prints each COMMAND_ACK.
Repeating at 0.5 s leaves MAVSDK's 1.5 s window room for two lost packets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

from marv_autopilot.core.events import Result
from marv_autopilot.core.interfaces import MavlinkVehicle
from marv_autopilot.core.mission.items import GLOBAL_FRAMES, position_problem
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import finite
from mavlink import heartbeat as hb
from mavlink.core import Out, Sender, reply, statustext
from mavlink.dialect import MAV_RESULT_CODES, mav
from mavlink.telemetry import Telemetry

RETRY_S = 3.0
ARM_FORCE_MAGIC = 21196
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
UNSUPPORTED_MAV_FRAME = 9
STANDARD_TO_CUSTOM = {1: ModeNumber.LOITER, 5: ModeNumber.RTL, 6: ModeNumber.AUTO}
IN_PROGRESS = 5
PROGRESS_UNKNOWN = 255
ARM_PROGRESS_S = 0.5


class _Answered(NamedTuple):
    """A command's answer, kept for its retries."""

    key: tuple
    t: float
    out: list[Out]
    state: tuple[int, bool]   # the vehicle's (mode, armed) as the command left it


@dataclass(frozen=True)
class Command:
    """COMMAND_LONG and COMMAND_INT in one shape: x/y in degrees (NaN when absent)."""

    command: int
    p: tuple[float, float, float, float]
    lat: float
    lon: float
    alt: float
    frame: int | None   # None for COMMAND_LONG

    @classmethod
    def from_msg(cls, msg: Any) -> "Command":
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            if msg.frame in GLOBAL_FRAMES:
                return cls(msg.command, p, msg.x / 1e7, msg.y / 1e7, msg.z, msg.frame)
            return cls(msg.command, p, float(msg.x), float(msg.y), msg.z, msg.frame)
        return cls(msg.command, p, msg.param5, msg.param6, msg.param7, None)

    @property
    def key(self) -> tuple:
        return (self.command, self.p, self.lat, self.lon, self.alt, self.frame)


def command_ack(command: int, result: int | str, to: Sender) -> Out:
    code = MAV_RESULT_CODES.get(result, FAILED) if isinstance(result, str) else result
    progress = PROGRESS_UNKNOWN if code == IN_PROGRESS else 0
    return reply(mav.MAVLink_command_ack_message(command, code, progress, 0, 0, 0), to)


def _link(sender: Sender) -> Any:
    """The link a request came on: message intervals are per link."""
    return sender.route.link if sender.route is not None else None


class CommandService:
    """Executes commands on the vehicle; answers requests from telemetry and identity."""

    def __init__(self, vehicle: MavlinkVehicle, params: ParamStore, telemetry: Telemetry, identity: hb.Identity,
                 mission: Any | None = None, reboot: Callable[[], str | None] | None = None) -> None:
        """``reboot`` asks the application to restart once this tick is done; it returns why it
        cannot (e.g. nowhere to keep the state), None when it will."""
        self.vehicle = vehicle
        self.params = params
        self.telemetry = telemetry
        self.identity = identity
        self.mission = mission
        self.reboot = reboot
        self._last: dict[tuple[int, int, int], _Answered] = {}
        self._arm_waits: dict[tuple[int, int], tuple[Sender, float]] = {}   # requester -> (route, next progress)
        self._handlers: dict[int, Callable[[Command, Sender, float], list[Out]]] = {
            mav.MAV_CMD_COMPONENT_ARM_DISARM: self._arm,
            mav.MAV_CMD_DO_SET_MODE: self._set_mode,
            mav.MAV_CMD_MISSION_START: self._mission_start,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            mav.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_current,
            mav.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            mav.MAV_CMD_DO_REPOSITION: self._reposition,
            mav.MAV_CMD_DO_SET_HOME: self._set_home,
            mav.MAV_CMD_DO_FENCE_ENABLE: self._fence_enable,
            mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self._reboot,
            mav.MAV_CMD_PREFLIGHT_STORAGE: self._storage,
            mav.MAV_CMD_DO_SET_STANDARD_MODE: self._set_standard_mode,
            # requests: idempotent, never de-duplicated
            mav.MAV_CMD_GET_HOME_POSITION: self._get_home,
            mav.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            mav.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_interval,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
            mav.MAV_CMD_RUN_PREARM_CHECKS: self._prearm_checks,
            mav.MAV_CMD_DO_SEND_BANNER: self._banner,
        }
        self._requests = {mav.MAV_CMD_GET_HOME_POSITION, mav.MAV_CMD_REQUEST_MESSAGE,
                          mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_CMD_GET_MESSAGE_INTERVAL,
                          mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mav.MAV_CMD_RUN_PREARM_CHECKS,
                          mav.MAV_CMD_DO_SEND_BANNER}

    # --- dispatch -----------------------------------------------------------------------
    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self.execute(Command.from_msg(msg), sender, t)
        if kind == "SET_MODE":
            return self._set_mode_msg(msg, sender, t)
        return []

    def execute(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        handler = self._handlers.get(cmd.command)
        if handler is None:
            return [command_ack(cmd.command, UNSUPPORTED, sender)]
        if cmd.command in self._requests:
            return handler(cmd, sender, t)
        key = (sender.sysid, sender.compid, cmd.command)
        last = self._last.get(key)
        if last is not None and last.key == cmd.key and t - last.t < RETRY_S and last.state == self._state():
            return [o for o in last.out if o.msg.get_type() == "COMMAND_ACK"]   # a retry: same answer
        out = handler(cmd, sender, t)
        self._last[key] = _Answered(cmd.key, t, out, self._state())
        return out

    def _state(self) -> tuple[int, bool]:
        return int(self.vehicle.mode), self.vehicle.armed

    def tick(self, t: float) -> list[Out]:
        if self._last:   # answers kept for retries, forgotten after RETRY_S
            self._last = {k: v for k, v in self._last.items() if t - v.t < RETRY_S}
        return self._arm_progress(t) if self._arm_waits else []

    def _arm_progress(self, t: float) -> list[Out]:
        """IN_PROGRESS while the operator is awaited; the final answer once the wait is over."""
        out: list[Out] = []
        arm = mav.MAV_CMD_COMPONENT_ARM_DISARM
        for key, (sender, next_t) in list(self._arm_waits.items()):
            if self.vehicle.armed or not self.vehicle.arm_waiting:
                del self._arm_waits[key]
                final = [command_ack(arm, ACCEPTED if self.vehicle.armed else FAILED, sender)]
                if not self.vehicle.armed:
                    reason = self.vehicle.arm_failure or "Arming failed"
                    final += [reply(s, sender) for s in statustext(reason, mav.MAV_SEVERITY_WARNING)]
                # the command is over: an ARM after its final answer is a new request, not a retry
                # (a station arming again at once after a FAILED must not be answered FAILED again)
                self._last.pop((*key, arm), None)
                out += final
            elif t >= next_t:
                self._arm_waits[key] = (sender, t + ARM_PROGRESS_S)
                out.append(command_ack(arm, IN_PROGRESS, sender))
        return out

    # --- helpers ----------------------------------------------------------------------------
    def _result(self, cmd: Command, result: Any, sender: Sender, prefix: str = "") -> list[Out]:
        out = [command_ack(cmd.command, result.code, sender)]
        if result.code != "ACCEPTED" and result.reason:
            out += [reply(s, sender) for s in statustext(f"{prefix}{result.reason}", mav.MAV_SEVERITY_WARNING)]
        return out

    # --- commands with an effect ------------------------------------------------------------
    def _arm(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        arm_p, force_p = cmd.p[0], cmd.p[1]
        if arm_p not in (0.0, 1.0):
            return [command_ack(cmd.command, DENIED, sender)]
        force = finite(force_p) and int(force_p) == ARM_FORCE_MAGIC
        result = self.vehicle.request_arm(arm_p == 1.0, force=force)
        if result.code == "IN_PROGRESS":
            self._arm_waits[(sender.sysid, sender.compid)] = (sender, t + ARM_PROGRESS_S)
            return [command_ack(cmd.command, IN_PROGRESS, sender)]
        if result.reason.startswith("PreArm:"):
            return [command_ack(cmd.command, result.code, sender)]   # the vehicle reports each check
        return self._result(cmd, result, sender, "Arm: ")

    def _mode(self, custom_mode: float, command: Command | None, sender: Sender, t: float) -> list[Out]:
        if not finite(custom_mode) or custom_mode != int(custom_mode) or not 0 <= custom_mode < 2**32:
            return [command_ack(command.command if command else mav.MAVLINK_MSG_ID_SET_MODE, DENIED, sender)]
        result = self.vehicle.request_mode(int(custom_mode))
        cmd_id = command.command if command else mav.MAVLINK_MSG_ID_SET_MODE
        out = [command_ack(cmd_id, result.code, sender)]
        if result.code != "ACCEPTED" and result.reason:
            name = hb.MODE_NAMES.get(int(custom_mode), str(int(custom_mode)))
            out += [reply(s, sender) for s in statustext(f"Mode {name} refused: {result.reason}",
                                                         mav.MAV_SEVERITY_WARNING)]
        return out

    def _set_mode(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        base = cmd.p[0]
        if not finite(base) or not int(base) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return [command_ack(cmd.command, UNSUPPORTED, sender)]
        return self._mode(cmd.p[1], cmd, sender, t)

    def _set_mode_msg(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        """Legacy SET_MODE: no ACK defined; ArduPilot answers COMMAND_ACK for command 11, so do we."""
        if msg.target_system not in (0, self.identity.sysid):
            return []
        if not msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return [command_ack(mav.MAVLINK_MSG_ID_SET_MODE, UNSUPPORTED, sender)]
        return self._mode(float(msg.custom_mode), None, sender, t)

    def _set_standard_mode(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        custom = STANDARD_TO_CUSTOM.get(int(cmd.p[0]) if finite(cmd.p[0]) else -1)
        if custom is None:
            return [command_ack(cmd.command, FAILED, sender)]
        return self._mode(float(custom), cmd, sender, t)

    def _mission_start(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        first, last = cmd.p[0], cmd.p[1]
        if not finite(first, last) or first != 0 or last != 0:
            return [command_ack(cmd.command, DENIED, sender)]   # partial missions: ArduPilot's rule
        return self._result(cmd, self.vehicle.start_mission(), sender, "Mission start: ")

    def _rtl(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        return self._mode(float(ModeNumber.RTL), cmd, sender, t)

    def _set_current(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        seq = cmd.p[0]
        if not finite(seq) or seq != int(seq):
            return [command_ack(cmd.command, DENIED, sender)]
        seq = int(self.vehicle.mission_seq) if seq == -1 else int(seq)
        result = self.vehicle.set_mission_current(seq)
        if result.code != "ACCEPTED":
            return [command_ack(cmd.command, DENIED, sender)] + [reply(s, sender) for s in statustext(
                f"Set current item failed: {result.reason}", mav.MAV_SEVERITY_WARNING)]
        out = [command_ack(cmd.command, ACCEPTED, sender)]
        if self.mission is not None:
            out += self.mission.current_now()
        return out

    def _change_speed(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        speed = cmd.p[1]
        if not finite(speed):
            return [command_ack(cmd.command, DENIED, sender)]
        if speed in (-2.0, -1.0, 0.0):
            return [command_ack(cmd.command, ACCEPTED, sender)]   # "no change" / "default": nothing to do
        return self._result(cmd, self.vehicle.set_speed(float(speed)), sender, "Speed: ")

    def _reposition(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        if cmd.frame is not None and cmd.frame not in GLOBAL_FRAMES:
            return [command_ack(cmd.command, UNSUPPORTED_MAV_FRAME, sender)]
        if position_problem(cmd.lat, cmd.lon, null_island_ok=True):
            return [command_ack(cmd.command, DENIED, sender)]
        speed, flags = cmd.p[0], cmd.p[1]
        change_mode = finite(flags) and int(flags) & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if int(self.vehicle.mode) != ModeNumber.GUIDED and not change_mode:
            return [command_ack(cmd.command, DENIED, sender)]   # ArduPilot: only in GUIDED unless asked
        speed_arg = float(speed) if finite(speed) and speed > 0 else None
        return self._result(cmd, self.vehicle.goto(cmd.lat, cmd.lon, speed=speed_arg), sender, "Go-to: ")

    def _set_home(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        if cmd.p[0] == 1:
            result = self.vehicle.set_home(0.0, 0.0, use_current=True)
        elif cmd.frame is not None and cmd.frame not in GLOBAL_FRAMES:   # x=5, y=5 in LOCAL_NED is not 5° N 5° E
            result = Result("DENIED", f"frame {cmd.frame} is not a global frame")
        else:
            alt = cmd.alt if finite(cmd.alt) else 0.0
            problem = position_problem(cmd.lat, cmd.lon)
            result = Result("DENIED", problem[1]) if problem else self.vehicle.set_home(cmd.lat, cmd.lon, alt)
        out = self._result(cmd, result, sender, "Set home: ")
        home = self.telemetry.home_position(self.telemetry.now)
        if result.code == "ACCEPTED" and home is not None:
            out.append(Out(home))
        return out

    def _fence_enable(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        if cmd.p[0] not in (0.0, 1.0):
            return [command_ack(cmd.command, DENIED, sender)]
        self.params.set("FENCE_ENABLE", cmd.p[0])
        return [command_ack(cmd.command, ACCEPTED, sender)]

    def _reboot(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        if cmd.p[0] == 0:
            return [command_ack(cmd.command, ACCEPTED, sender)]   # "do nothing" for the autopilot
        if cmd.p[0] != 1 or self.reboot is None:
            return [command_ack(cmd.command, UNSUPPORTED, sender)]
        refusal = "disarm first" if self.vehicle.armed else self.reboot()
        if refusal:
            return [command_ack(cmd.command, DENIED, sender)] + [reply(s, sender) for s in statustext(
                f"Reboot refused: {refusal}", mav.MAV_SEVERITY_WARNING)]
        return [command_ack(cmd.command, ACCEPTED, sender)] + [reply(s, sender) for s in statustext(
            "Rebooting", mav.MAV_SEVERITY_NOTICE)]

    def _storage(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        """PREFLIGHT_STORAGE as ArduPilot has it: only param1 2 (reset every parameter to its
        default); read (0) and write (1) are UNSUPPORTED, parameters persist at every set anyway.
        Refused while armed: new gains and limits under way are not a reset but a surprise."""
        if cmd.p[0] != 2:
            return [command_ack(cmd.command, UNSUPPORTED, sender)]
        if self.vehicle.armed:
            return [command_ack(cmd.command, DENIED, sender)] + [reply(s, sender) for s in statustext(
                "Parameter reset refused: disarm first", mav.MAV_SEVERITY_WARNING)]
        try:
            self.params.set_many({p.name: p.default for p in self.params})   # one atomic save
        except OSError as exc:
            return [command_ack(cmd.command, FAILED, sender)] + [reply(s, sender) for s in statustext(
                f"Parameter reset not saved: {exc.strerror}", mav.MAV_SEVERITY_ERROR)]
        return [command_ack(cmd.command, ACCEPTED, sender)] + [Out(s) for s in statustext(
            "All parameters reset to defaults", mav.MAV_SEVERITY_WARNING)]

    # --- requests -----------------------------------------------------------------------------
    def _get_home(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        home = self.telemetry.home_position(self.telemetry.now)
        if home is None:
            return [command_ack(cmd.command, FAILED, sender)]
        return [command_ack(cmd.command, ACCEPTED, sender), reply(home, sender)]

    def message(self, msg_id: int, index: float) -> list[Any] | None:
        """The messages REQUEST_MESSAGE asks for; None if we do not have that message."""
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [hb.autopilot_version(self.identity)]
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            v = self.vehicle
            return [hb.heartbeat(int(v.mode), bool(v.armed), bool(v.failsafes_active))]
        if msg_id == mav.MAVLINK_MSG_ID_AVAILABLE_MODES:
            modes = hb.available_modes(hb.selectable_modes(self.implemented_modes()))
            if index == 0:
                return modes
            return [modes[int(index) - 1]] if finite(index) and 1 <= index <= len(modes) else []
        if msg_id in self.telemetry.builders:
            msg = self.telemetry.build(msg_id, self.telemetry.now)
            return [msg] if msg is not None else []
        return None

    def implemented_modes(self) -> list[int]:
        return sorted(int(n) for n, m in self.vehicle.modes.items() if m.user_selectable)

    def _request_message(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        msg_id = cmd.p[0]
        if not finite(msg_id) or msg_id != int(msg_id):
            return [command_ack(cmd.command, DENIED, sender)]
        msgs = self.message(int(msg_id), cmd.p[1])
        if msgs is None:
            return [command_ack(cmd.command, UNSUPPORTED, sender)]
        if not msgs:
            return [command_ack(cmd.command, FAILED, sender)]   # we have it, but not now (no fix, no home)
        return [command_ack(cmd.command, ACCEPTED, sender)] + [reply(m, sender) for m in msgs]

    def _capabilities(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        return [command_ack(cmd.command, ACCEPTED, sender), reply(hb.autopilot_version(self.identity), sender)]

    def _prearm_checks(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        """RUN_PREARM_CHECKS: each failing check as a STATUSTEXT (ArduPilot: rejected while armed)."""
        if self.vehicle.armed:
            return [command_ack(cmd.command, TEMPORARILY_REJECTED, sender)]
        failures = list(self.vehicle.prearm_failures())
        texts = [m for f in failures for m in statustext(f, mav.MAV_SEVERITY_CRITICAL)] if failures \
            else statustext("PreArm: all checks passed", mav.MAV_SEVERITY_INFO)
        return [command_ack(cmd.command, ACCEPTED, sender)] + [reply(s, sender) for s in texts]

    def _banner(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        """DO_SEND_BANNER: the lines the vehicle said at boot, to the station that asked."""
        return [command_ack(cmd.command, ACCEPTED, sender)] + [reply(s, sender) for s in statustext(self.identity.banner)]

    def _set_interval(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        msg_id, interval = cmd.p[0], cmd.p[1]
        if not finite(msg_id, interval):
            return [command_ack(cmd.command, DENIED, sender)]
        if int(msg_id) == mav.MAVLINK_MSG_ID_HEARTBEAT:
            return [command_ack(cmd.command, DENIED, sender)]   # heartbeat stays at 1 Hz
        result = self.telemetry.set_interval(int(msg_id), interval, _link(sender))
        return [command_ack(cmd.command, result, sender)]

    def _get_interval(self, cmd: Command, sender: Sender, t: float) -> list[Out]:
        msg_id = cmd.p[0]
        if not finite(msg_id):
            return [command_ack(cmd.command, DENIED, sender)]
        interval = self.telemetry.interval_us(int(msg_id), _link(sender))
        if interval == 0:
            return [command_ack(cmd.command, UNSUPPORTED, sender)]
        return [command_ack(cmd.command, ACCEPTED, sender),
                reply(mav.MAVLink_message_interval_message(int(msg_id), interval), sender)]
