"""The autopilot side of the boat, as one unit: INS bytes and CAN in, CAN and MAVLink out.

``marv sitl`` and ``marv run`` both drive this; they differ only in where the bytes come from
(the simulator or the real INS serial port and SocketCAN) and in how the clock advances.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Callable, NoReturn

import can

from canbridge.acu import AcuBridge
from canbridge.bus import LoggedBus
from canbridge.sender import CommandSender
from marv_autopilot import PRODUCT_NAME, __version__
from marv_autopilot.core.control.adaptation import Adaptation, ThrustEvidence
from marv_autopilot.core.estimation.ekf import DEAD_RECKONING_S
from marv_autopilot.core.estimation.navigator import Navigator
from marv_autopilot.core.events import StatusText, VehicleOutput
from marv_autopilot.core.mission.items import MissionItem, MissionType
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore, definition
from marv_autopilot.core.types import NavSource, NavState, Severity
from marv_autopilot.core.vehicle import Vehicle
from marv_autopilot.files.mission_store import MissionStore
from marv_autopilot.wire.sbgecom import SbgParser


SIGNAL_COLUMNS = (
    "t", "mode", "armed", "failsafe", "mission_seq", "mission_state", "auto_12v", "logging_marker",
    "source", "trusted", "north", "east", "psi", "u", "v", "r", "lat", "lon",
    "speed_ref", "psi_ref", "xtrack", "wp_dist", "throttle_cmd_pct", "steering_cmd_deg", "steering_measured_deg",
    "true_north", "true_east", "true_psi", "true_u", "true_v", "true_r", "throttle_actual_pct",
    "steering_actual_deg", "mavlink_rejected", "thrust_scale", "thrust_est", "thrust_sigma", "adapt_frozen",
)
"""Signal-log columns; ``true_*`` and ``*_actual_*`` are filled by the SITL only; ``mavlink_rejected``
counts the packets signing has refused so far. ``thrust_scale`` is the jet thrust (x the model's)
control is designed for, ``thrust_est`` and ``thrust_sigma`` the fallback EKF's 1 + s_t and its
1-sigma, ``adapt_frozen`` the ``core.control.adaptation`` bits that hold the scale (0: adapting)."""
LEAD_COLUMNS = ("true_lead_north", "true_lead_east", "true_lead_psi", "true_lead_u", "foll_true_along",
                "foll_true_across", "foll_true_sep", "lead_heard_age")
"""The SITL's lead columns (``--lead``): the lead's true state, FOLLOW's offset error against it (along and
across its track), the true separation and the age of the newest report heard (``app.sitl_lead``)."""
SIGNAL_COLUMNS += LEAD_COLUMNS
OCU_SEVERITY = Severity.WARNING   # what is worth a popup on the operator's panel
REBOOT_ENV = "MARV_REBOOTED"      # set in a process that a MAVLink reboot started


def rebooted() -> bool:
    """Whether this process is the restart of a MAVLink reboot: its state is in the state folder,
    and the command line's parameters, key, missions and auto start are not applied again."""
    return os.environ.get(REBOOT_ENV) == "1"


def restart_process() -> NoReturn:
    """A MAVLink reboot, once everything is closed: the same command line replaces this process
    (same pid, same link URLs), and finds its parameters, missions and signing state stored."""
    os.environ[REBOOT_ENV] = "1"
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, sys.orig_argv)


class AutopilotStack:
    """Estimator, vehicle, CAN bridge and MAVLink endpoint wired together."""

    def __init__(self, params: ParamStore, model: VesselModel, ref: tuple[float, float], bus: can.BusABC,
                 mavlink_urls: list[str], state_dir: Path | None = None,
                 sender: CommandSender | None = None, protocol_clock=None, log_dir: Path | None = None,
                 unix_time=None, signing_key: bytes | None = None, extra_links: tuple = ()) -> None:
        """``signing_key`` (``--signing-key``) replaces the stored MAVLink signing key; ``extra_links``
        are open MAVLink links beside the URLs' (the SITL's simulated lead radio)."""
        self.params = params
        self.parser = SbgParser()
        self.navigator = Navigator(params, model, ref[0], ref[1])
        self.vehicle = Vehicle(params, model, home=(ref[0], ref[1], 0.0))
        self.adaptation = Adaptation(params, model)
        self.store = MissionStore(state_dir) if state_dir else None
        self.bridge = AcuBridge(bus, params, sender=sender)
        self.can_log = bus if isinstance(bus, LoggedBus) else None
        if self.can_log is not None:
            self.can_log.on_error = self._log_error
        self.endpoint = None
        self.reboot_requested = False   # PREFLIGHT_REBOOT_SHUTDOWN accepted: the app ends its loop and restarts
        self.unix_time = unix_time or time.time
        self.tlog = None
        self.signals = None
        self.dataflash = None
        if log_dir is not None:
            from marv_autopilot.files.dataflash import DataFlashLog
            from marv_autopilot.files.runs import DATAFLASH_LOG, SIGNAL_LOG
            from marv_autopilot.files.signals import SignalLog
            from mavlink.tlog import TlogWriter

            self.tlog = TlogWriter(log_dir / "mavlink.tlog", on_error=self._log_error)
            self.signals = SignalLog(log_dir / SIGNAL_LOG, SIGNAL_COLUMNS, on_error=self._log_error)
            self.dataflash = DataFlashLog(log_dir / DATAFLASH_LOG, on_error=self._log_error,
                                          params={p.name: (params[p.name], p.default) for p in params},
                                          title=f"{PRODUCT_NAME} {__version__}, Rover modes")
            dataflash = self.dataflash
            params.subscribe(lambda name, value: dataflash.parameter(name, value, definition(name).default))
        if mavlink_urls or extra_links:
            from mavlink.endpoint import MavlinkEndpoint
            from mavlink.signing import STORE_NAME, Signing

            signing = Signing(state_dir / STORE_NAME if state_dir else None, signing_key, params)
            try:
                self.endpoint = MavlinkEndpoint(mavlink_urls, self.vehicle, params, store=self.store, signing=signing,
                                                reboot=self.request_reboot,
                                                protocol_clock=protocol_clock, events=self._drain_events,
                                                tlog=self.tlog, unix_time=self.unix_time,
                                                log_root=log_dir.parent if log_dir is not None else None,
                                                current_run=log_dir, extra_links=tuple(extra_links))
            except BaseException:
                self.close()
                raise
        self.output: VehicleOutput | None = None
        self.navigator_state: NavState | None = None   # this tick's, as the vehicle got it
        self.event_sink: Callable[[list], None] | None = None   # e.g. the SITL's terminal lines

    def request_reboot(self) -> str | None:
        """A ground station's reboot: the missions are stored now (parameters and the signing state
        are at every change, and at close); the app restarts after this tick. Why not, or None."""
        if self.store is None:
            return "no --state-dir: parameters and missions would be lost"
        try:
            for mission_type in MissionType:
                self.store.save(int(mission_type), list(self.vehicle.plan.missions.get(int(mission_type)) or []))
        except (OSError, ValueError) as exc:
            return f"missions not saved ({getattr(exc, 'strerror', None) or exc})"
        self.reboot_requested = True
        return None

    def load_missions(self, missions: dict[int, list[MissionItem]]) -> list[str]:
        """Give the vehicle its missions (stored ones win unless given explicitly); errors as text."""
        errors = []
        for mission_type in MissionType:
            items = missions.get(int(mission_type))
            if not items and self.store is not None:
                items = self.store.load(mission_type)
            if items:
                result = self.vehicle.set_mission(int(mission_type), list(items))
                if not result.ok:
                    errors.append(result.reason)
        return errors

    def feed_ins(self, data: bytes, t: float) -> None:
        """Raw bytes from the INS line (the SITL's simulated INS)."""
        self.feed_logs(self.parser.feed(data), t)

    def feed_logs(self, logs: list, t: float) -> None:
        """Logs already parsed by the serial driver (the boat)."""
        for log in logs:
            self.navigator.handle(log, t)

    def control(self, t: float) -> VehicleOutput:
        """One control tick: CAN in, estimate, vehicle step, CAN out."""
        bridge = self.bridge
        bridge.poll(t)
        nav = self.navigator.update(t)
        self.navigator_state = nav
        status = self.navigator.status
        if status.solution_mode >= 0:
            bridge.ins_update(status.solution_mode, max(0, status.hvp))
        for text in self.navigator.drain_events():
            self.vehicle.report(text)
        self.vehicle.helm.autopilot.set_thrust_scale(self.adaptation.update(t, self._thrust_evidence))
        out = self.vehicle.step(t, nav, bridge.status)
        self.output = out
        self.navigator.command(t, out.command, drives=bridge.status.auto_12v)
        bridge.tick(t, out)
        return out

    def _thrust_evidence(self) -> ThrustEvidence:
        """What the adaptation judges the EKF's thrust estimate by: is it GNSS-aided with the INS
        trusted, is the bucket down (the last command's reverse lever), the speed and yaw rate
        (of this tick's navigation state)."""
        ekf, status, nav = self.navigator.ekf, self.navigator.status, self.navigator_state
        scale, variance = ekf.thrust_scale()
        aided = ekf.initialised and ekf.unaided_s <= DEAD_RECKONING_S and status.source == NavSource.INS
        reversing = self.output is not None and self.output.command.reverse_pct > 0.0
        return ThrustEvidence(scale, variance, aided, reversing, nav.u if nav else 0.0, nav.r if nav else 0.0)

    def communicate(self, t: float) -> None:
        """MAVLink in and out; vehicle events also reach the operator's panel as notifications."""
        if self.endpoint is not None:
            self.endpoint.poll(t)
            self.endpoint.tick(t)
        else:
            self._drain_events()

    def _drain_events(self) -> list:
        """The vehicle's events for MAVLink; warnings and worse also go to the OCU's popup."""
        events = self.vehicle.drain_events()
        if events and self.event_sink is not None:
            self.event_sink(events)
        for event in events:
            if isinstance(event, StatusText):
                if event.severity <= OCU_SEVERITY:
                    self.bridge.notify(event.text)
                if self.dataflash is not None:
                    self.dataflash.message(event.text)
        return events

    def _log_error(self, message: str) -> None:
        """A full disk or a broken log file is reported, never fatal."""
        self.vehicle.report(f"Log: {message}"[:200], severity=Severity.WARNING)

    @property
    def log_errors(self) -> list[str]:
        """What went wrong with each log (a full disk, a broken file), one line each."""
        logs = (self.tlog, self.signals, self.dataflash, self.can_log)
        return [log.error for log in logs if log is not None and log.error]

    def log_signals(self, t: float, extra: dict | None = None) -> None:
        """One signal-log row of the control tick just run (``extra``: e.g. the SITL's true state)."""
        if self.signals is None or self.output is None:
            return
        out, nav, cmd = self.output, self.navigator_state, self.output.command
        row = {
            "t": t, "mode": out.mode, "armed": out.armed, "failsafe": out.failsafe,
            "mission_seq": out.mission_seq, "mission_state": out.mission_state,
            "auto_12v": self.bridge.status.auto_12v, "logging_marker": self.bridge.logging_marker,
            "speed_ref": out.speed_ref, "psi_ref": out.heading_ref, "xtrack": out.xtrack, "wp_dist": out.wp_dist,
            "throttle_cmd_pct": cmd.throttle_pct, "steering_cmd_deg": cmd.steering_deg,
            "steering_measured_deg": self.bridge.status.steering_measured_deg,
            "mavlink_rejected": self.endpoint.rejected if self.endpoint is not None else 0,
            "thrust_scale": self.adaptation.scale, "adapt_frozen": self.adaptation.frozen,
        }
        ekf = self.navigator.ekf
        if ekf.initialised:
            scale, variance = ekf.thrust_scale()
            row.update({"thrust_est": scale, "thrust_sigma": variance ** 0.5})
        if nav is not None:
            row.update({"source": int(nav.source), "trusted": nav.trusted, "north": nav.north, "east": nav.east,
                        "psi": nav.psi, "u": nav.u, "v": nav.v, "r": nav.r, "lat": nav.lat, "lon": nav.lon})
        if extra:
            row.update(extra)
        self.signals.write(row)
        if self.dataflash is not None:
            self.dataflash.write(row)

    def close(self) -> None:
        if self.endpoint is not None:
            self.endpoint.close()
        for log in (self.signals, self.dataflash, self.tlog):
            if log is not None:
                log.close()
