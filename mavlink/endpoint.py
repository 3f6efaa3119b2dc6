"""The MAVLink endpoint: links in, services, vehicle, links out.

``poll(t)`` handles everything that has arrived (never blocks), ``tick(t)`` sends what is due:
one HEARTBEAT per second on every link and one at once after a mode or arm change, telemetry at
its rates, mission re-requests and time-outs, parameter streams, and the vehicle's events as
STATUSTEXT / MISSION_ITEM_REACHED / MISSION_CURRENT. Replies go back on the link and peer the
request came from; streams go to every peer of their link, at that link's rates.
"""

from __future__ import annotations

import select
import time
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from marv_autopilot.core.events import Event, ItemReached, MissionChanged, StatusText
from marv_autopilot.core.interfaces import MavlinkVehicle
from marv_autopilot.core.params import ParamStore

from mavlink import heartbeat as hb
from mavlink.commands import CommandService
from mavlink.core import AUTOPILOT_COMPID, Out, Sender, Service, addressed_to, reply, statustext
from mavlink.dialect import mav
from mavlink.follow import LeadInput
from mavlink.ftp import FtpService
from mavlink.guided import GuidedTargets
from mavlink.links import Link, open_link
from mavlink.logs import LogService, RunLogs
from mavlink.manual_control import ManualControlService
from mavlink.mission import MissionService
from mavlink.params import STREAM_RATE_HZ, ParamService
from mavlink.signing import Signing, SigningService
from mavlink.telemetry import Telemetry

if TYPE_CHECKING:
    from marv_autopilot.files.mission_store import MissionStore
    from mavlink.tlog import TlogWriter

HEARTBEAT_S = 1.0
PREARM_REPORT_S = 30.0   # ArduPilot's cadence for repeating failing pre-arm checks while disarmed
RADIO_PARAM_RATE_HZ = 40.0   # PARAM_VALUE per second that leaves room for telemetry on a 57.6 kbit/s radio
GCS_CONTROL_MESSAGES = frozenset({"HEARTBEAT", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"})
NOT_IN_TLOG = frozenset({"LOG_DATA", "FILE_TRANSFER_PROTOCOL"})
"""Outgoing file contents (a log or file download): copies of files already on disk, at up to
90 kB/s, which would double the tlog and crowd the flight's own traffic out of its queue."""


class MavlinkEndpoint:
    """The vehicle on MAVLink. ``urls`` are pymavlink-style link URLs (see ``mavlink.links``)."""

    def __init__(self, urls: list[str], vehicle: MavlinkVehicle, params: ParamStore,
                 identity: hb.Identity | None = None,
                 store: "MissionStore | None" = None, signing: Signing | None = None,
                 reboot: Callable[[], None] | None = None, unix_time: Callable[[], float] = time.time,
                 protocol_clock: Callable[[], float] | None = None,
                 events: Callable[[], list[Event]] | None = None, tlog: "TlogWriter | None" = None,
                 log_root: Path | None = None, current_run: Path | None = None,
                 extra_links: tuple[Link, ...] = ()) -> None:
        """``protocol_clock`` (e.g. ``time.monotonic``) runs transfer timers on the wall clock; by
        default they follow the vehicle time ``t``, which is the same thing at real time and keeps
        lockstep runs deterministic. ``signing`` is the vehicle's signing state (default: in
        memory, off until a ground station sends SETUP_SIGNING). ``log_root`` is the ``--log DIR``
        whose run folders the log protocol and MAVFTP serve; ``current_run`` the one being written.
        ``extra_links`` are links already open (the SITL's simulated lead radio), after the URLs'."""
        self.vehicle = vehicle
        self._drain_events = events or vehicle.drain_events   # the stack fans events out to the CAN side too
        self.tlog = tlog
        self._unix_time = unix_time
        self.params = params
        self.protocol_clock = protocol_clock
        self.identity = identity or hb.Identity(sysid=params.get_int("SYSID_THISMAV"))
        self.signing = signing if signing is not None else Signing(params=params)
        self.links: list[Link] = []
        try:
            for i, url in enumerate(urls):
                try:
                    link = open_link(url, self.identity.sysid, self.identity.compid, self.signing, link_id=i)
                except OSError as exc:   # "Address already in use" says nothing of which one
                    raise OSError(exc.errno, f"{url}: {exc.strerror or exc}") from None
                self.links.append(link)
            self.links.extend(extra_links)
        except Exception:
            self.close()
            raise
        self.telemetry = Telemetry(vehicle, params, self._link_stats, unix_time)
        for i, link in enumerate(self.links):
            self.telemetry.add_link(link, i, link.radio_baud)
        radios = [link.radio_baud for link in self.links if link.radio_baud]
        # one pace for all downloads: the slowest radio's (a PARAM_VALUE is ~50 bytes signed)
        param_rate = min([STREAM_RATE_HZ] + [RADIO_PARAM_RATE_HZ * baud / 57600 for baud in radios])
        self.param_service = ParamService(params, rate_hz=param_rate)
        self.mission = MissionService(vehicle, store, self.telemetry)
        run_logs = RunLogs(log_root, current_run)
        self.logs = LogService(run_logs, lambda: bool(vehicle.armed), _on_radio)
        self.ftp = FtpService(params, run_logs, _on_radio)
        self.commands = CommandService(vehicle, params, self.telemetry, self.identity, self.mission, reboot)
        self.signing_service = SigningService(self.signing, self.links, lambda: bool(vehicle.armed))
        self.manual_control = ManualControlService(vehicle, params, self.identity.sysid, lambda: self.telemetry.now)
        self._routes: dict[str, Service] = {}
        for names, service in (
            (("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"), self.param_service),
            (("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST", "MISSION_REQUEST",
              "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST",
              "MISSION_ACK"), self.mission),
            (("FILE_TRANSFER_PROTOCOL",), self.ftp),
            (("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE"), self.logs),
            (("COMMAND_LONG", "COMMAND_INT", "SET_MODE"), self.commands),
            (("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"), GuidedTargets(vehicle)),
            (("REQUEST_DATA_STREAM", "RADIO_STATUS", "RADIO"), self.telemetry),
            (("SETUP_SIGNING",), self.signing_service),
            (("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"), self.manual_control),
            (("GLOBAL_POSITION_INT", "FOLLOW_TARGET"), LeadInput(vehicle)),
        ):
            for name in names:
                self._routes[name] = service
        self._services: tuple[Service, ...] = (self.telemetry, self.param_service, self.mission, self.ftp,
                                               self.commands, self.signing_service, self.logs)
        self._next_heartbeat = float("-inf")
        self._reported: tuple | None = None    # (mode, armed, failsafe) last sent in a HEARTBEAT
        self._mission_report: tuple | None = None
        self._home_report: Any = None
        self._gcs_peers: weakref.WeakSet = weakref.WeakSet()   # peers already greeted
        self._next_prearm_report = float("-inf")
        self._banner_sent = False
        self._pending: list[Out] = [Out(m) for w in params.warnings for m in statustext(w, mav.MAV_SEVERITY_WARNING)]
        self.errors = 0   # messages whose handling raised (a bug): counted, logged by the caller

    # --- public -------------------------------------------------------------------------------
    def poll(self, t: float) -> None:
        """Handle everything that has arrived on every link; returns at once if nothing has.

        A message handled may have changed the mode, arming or mission: reported at once."""
        self.telemetry.now = t
        handled = False
        for link in self.links:
            for peer, msg in link.receive():
                self._dispatch(peer, msg, t)
                handled = True
        if handled:
            self._report_state(t)

    def tick(self, t: float) -> None:
        """Send what is due at ``t``, first what the vehicle changed since the last tick."""
        self._report_state(t)
        out: list[Out] = []
        if not self._banner_sent:
            self._banner_sent = True
            out += [Out(m) for m in statustext(self.identity.banner)] + self._pending
            self._pending = []
        if t >= self._next_heartbeat:
            self._next_heartbeat = t + HEARTBEAT_S
            out.append(Out(self._heartbeat()))
        protocol_t = self._protocol_time(t)   # read once for all the transfer services
        for service in self._services:
            try:
                out += service.tick(t if service is self.telemetry else protocol_t)
            except Exception:   # a bug in one service must not stop the heartbeat or the others
                self.errors += 1
        out += self._events(t)
        out += self._prearm_report(t)
        self._send_all(out)

    def wait(self, timeout: float) -> bool:
        """Sleep until data arrives on a link or ``timeout`` (wall seconds) passes; True if data."""
        fds = [fd for link in self.links for fd in link.filenos()]
        if not fds:
            time.sleep(max(0.0, timeout))
            return False
        try:
            ready, _w, _x = select.select(fds, [], [], max(0.0, timeout))
        except (OSError, ValueError):   # a descriptor closed under us: the next poll drops it
            return True
        return bool(ready)

    def close(self) -> None:
        service = getattr(self, "signing_service", None)
        if service is not None:
            service.close()
        for transfer in (getattr(self, "logs", None), getattr(self, "ftp", None)):
            if transfer is not None:
                transfer.close()
        for link in self.links:
            link.close()
        self.links = []

    @property
    def bad_frames(self) -> int:
        return sum(link.stats.bad for link in self.links)

    @property
    def rejected(self) -> int:
        """Packets refused by signing on all links (unsigned, bad signature, replayed)."""
        return sum(s.unsigned + s.bad_signature + s.replayed for s in (link.stats for link in self.links))

    # --- receive ------------------------------------------------------------------------------
    def _dispatch(self, peer: Any, msg: Any, t: float) -> None:
        kind = msg.get_type()
        if self.tlog is not None and kind != "SETUP_SIGNING":   # the key never goes into a log
            self.tlog.record(msg, self._unix_time())
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if src_sys == self.identity.sysid and src_comp == AUTOPILOT_COMPID:
            return   # our own packets looped back by a router
        sender = Sender(src_sys, src_comp, peer)
        out: list[Out] = []
        if kind in GCS_CONTROL_MESSAGES:
            out += self._gcs_presence(msg, sender, t)
        if kind == "TIMESYNC" and msg.tc1 == 0:
            out.append(reply(mav.MAVLink_timesync_message(int(t * 1e9), msg.ts1), sender))
        service = self._routes.get(kind)
        if service is not None and addressed_to(msg, self.identity.sysid):
            try:
                out += service.handle(msg, sender, self._time_for(service, t))
            except Exception:   # a bug in a handler must not take the link down with it
                self.errors += 1
                out += [reply(s, sender) for s in statustext(f"Internal error handling {kind}",
                                                             mav.MAV_SEVERITY_ERROR)]
        self._send_all(out)

    def _time_for(self, service: Service, t: float) -> float:
        """Telemetry runs on vehicle time; the transfer protocols on the protocol clock."""
        return t if service is self.telemetry else self._protocol_time(t)

    def _protocol_time(self, t: float) -> float:
        """The transfer protocols' time: the protocol clock if there is one, else vehicle time."""
        return t if self.protocol_clock is None else self.protocol_clock()

    def _gcs_presence(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        """Feed the GCS-loss watchdog (the vehicle filters by SYSID_MYGCS); greet a new GCS."""
        is_gcs = msg.get_type() != "HEARTBEAT" or msg.type == mav.MAV_TYPE_GCS
        if not is_gcs:
            return []
        self.vehicle.gcs_heartbeat(t, sender.sysid)
        if sender.route is None or sender.route in self._gcs_peers:
            return []
        self._gcs_peers.add(sender.route)
        return [reply(m, sender) for m in statustext(self.identity.banner)]

    # --- send ---------------------------------------------------------------------------------
    def _send_all(self, out: list[Out]) -> None:
        for o in out:
            if o.link is not None:
                o.link.send(o.msg)
            elif o.to is None:
                for link in self.links:
                    link.send(o.msg)
            elif o.to.route is not None:
                o.to.route.link.send(o.msg, o.to.route)
            else:
                continue
            if self.tlog is not None and o.msg.get_type() not in NOT_IN_TLOG:
                self.tlog.record(o.msg, self._unix_time())

    def _heartbeat(self) -> Any:
        v = self.vehicle
        self._reported = (int(v.mode), bool(v.armed), bool(v.failsafes_active))
        return hb.heartbeat(*self._reported)

    def _report_state(self, t: float) -> None:
        """HEARTBEAT at once on a mode/arm/failsafe change; MISSION_CURRENT and HOME on change."""
        v = self.vehicle
        out: list[Out] = []
        state = (int(v.mode), bool(v.armed), bool(v.failsafes_active))
        if state != self._reported:
            changed_mode = self._reported is None or state[0] != self._reported[0]
            out.append(Out(self._heartbeat()))
            self._next_heartbeat = t + HEARTBEAT_S
            if changed_mode:
                out.append(Out(hb.current_mode(state[0])))
        mission = (int(v.mission_seq), int(v.mission_state), len(v.plan.missions.get(0) or ()))
        if mission != self._mission_report:
            self._mission_report = mission
            out.append(Out(self.telemetry.mission_current(t)))
        home = v.plan.home
        if home != self._home_report:
            self._home_report = home
            msg = self.telemetry.home_position(t)
            if msg is not None:
                out.append(Out(msg))
        self._send_all(out)

    def _events(self, t: float) -> list[Out]:
        out: list[Out] = []
        for event in self._drain_events():
            if isinstance(event, StatusText):
                out += [Out(m) for m in statustext(event.text, int(event.severity))]
            elif isinstance(event, ItemReached):
                out.append(Out(mav.MAVLink_mission_item_reached_message(int(event.seq))))
            elif isinstance(event, MissionChanged):
                out.append(Out(self.telemetry.mission_current(t)))
        return out

    def _prearm_report(self, t: float) -> list[Out]:
        """The failing pre-arm checks, every ``PREARM_REPORT_S`` while disarmed."""
        if self.vehicle.armed or t < self._next_prearm_report:
            return []
        failures = list(self.vehicle.prearm_failures())
        if not failures:
            return []
        self._next_prearm_report = t + PREARM_REPORT_S
        out: list[Out] = []
        for reason in failures:
            out += [Out(m) for m in statustext(reason, mav.MAV_SEVERITY_CRITICAL)]   # "PreArm: ..." already
        return out

    def _link_stats(self) -> tuple[int, int]:
        return (sum(link.stats.received for link in self.links), sum(link.stats.bad for link in self.links))


def _on_radio(sender: Sender) -> bool:
    """Whether replies to ``sender`` go out on a telemetry radio (a serial link, or a link whose URL
    says ``?radio=BAUD``): file transfers then keep to a radio's pace."""
    link = getattr(sender.route, "link", None)
    return bool(getattr(link, "radio_baud", None))
