"""Harness for MAVLink protocol tests: the real Vehicle, ParamStore, MissionStore and
MavlinkEndpoint stepped in a background thread at real time on loopback UDP.

This is a harness for protocol tests only. The boat does not move: navigation is a constant
trusted fix at ``lat``/``lon``, and the DbW is a healthy bus whose operator engages 12 V Auto
``operator_delay_s`` after the ACU asks for control (so arming completes as on the boat), or
never while ``operator_engages`` is False. Dynamics, the CAN bus
and the INS byte stream are the SITL's (``marv_autopilot.app.sitl_runner``), not this file's.
"""

from __future__ import annotations

import os
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")   # MAVLink 2 even if mavutil was imported before the variable was set

from marv_autopilot.core.model import VesselModel  # noqa: E402
from marv_autopilot.core.params import ParamStore  # noqa: E402
from marv_autopilot.core.types import CommandSource, DbwStatus, NavState, UnitState  # noqa: E402
from marv_autopilot.core.vehicle import Vehicle  # noqa: E402
from marv_autopilot.files.mission_store import MissionStore  # noqa: E402
from marv_autopilot.files.storage import CheckedFile
from mavlink.endpoint import MavlinkEndpoint  # noqa: E402
from mavlink.signing import STORE_NAME, Signing  # noqa: E402

HOME = (57.6667, 11.8333)
LOOP_HZ = 50.0


def healthy_dbw(acu_in_control: bool) -> DbwStatus:
    dbw = DbwStatus(auto_12v=acu_in_control)
    dbw.units = {name: UnitState.OK for name in dbw.units}
    if acu_in_control:
        dbw.sources = {"PDU": CommandSource.ACU, "NCU": CommandSource.ACU, "TCU": CommandSource.ACU}
    return dbw


class VehicleHarness:
    """``with VehicleHarness(tmp_path) as h:`` then connect a client to ``h.url``."""

    def __init__(self, directory: Path, lat: float = HOME[0], lon: float = HOME[1], psi: float = 0.5,
                 extra_urls: list[str] | None = None, nav: bool = True, log_root: Path | None = None) -> None:
        directory = Path(directory)
        self.params = ParamStore(CheckedFile(directory / "params.json"))
        self.store = MissionStore(directory / "missions")
        self.vehicle = Vehicle(self.params, VesselModel())
        self.endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0"] + list(extra_urls or []), self.vehicle, self.params,
                                        store=self.store, signing=Signing(directory / STORE_NAME, params=self.params),
                                        log_root=log_root)
        self.port = self.endpoint.links[0].port
        self.lat, self.lon, self.psi = lat, lon, psi
        self.nav_enabled = nav
        self.operator_delay_s = 0.0
        self.operator_engages = True
        self._asked_at: float | None = None   # when the ACU began asking for control
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vehicle-harness", daemon=True)
        self.errors: list[BaseException] = []

    @property
    def url(self) -> str:
        """Where a pymavlink/MAVProxy client connects (it sends first; the vehicle answers)."""
        return f"udpout:127.0.0.1:{self.port}"

    def nav_state(self, t: float) -> NavState | None:
        if not self.nav_enabled:
            return None
        return NavState(t, 0.0, 0.0, self.psi, 0.0, 0.0, 0.0, self.lat, self.lon)

    def _run(self) -> None:
        t0 = time.monotonic()
        next_t = 0.0
        try:
            while not self._stop.is_set():
                t = time.monotonic() - t0
                with self.lock:
                    out = self.vehicle.last_output
                    dbw = healthy_dbw(self._operator_engaged(t, bool(out and out.want_control)))
                    self.vehicle.step(t, self.nav_state(t), dbw)
                    self.endpoint.poll(t)
                    self.endpoint.tick(t)
                next_t += 1.0 / LOOP_HZ
                while (delay := next_t - (time.monotonic() - t0)) > 0:
                    if self.endpoint.wait(delay):   # answer requests at once, not at the next step
                        with self.lock:
                            self.endpoint.poll(time.monotonic() - t0)
                if delay < -0.5:
                    next_t = time.monotonic() - t0   # fell far behind (debugger, loaded CI): resync
        except BaseException as exc:  # surfaced by stop() so a test fails loudly
            self.errors.append(exc)

    def _operator_engaged(self, t: float, asked: bool) -> bool:
        if not asked:
            self._asked_at = None
            return False
        if self._asked_at is None:
            self._asked_at = t
        return self.operator_engages and t - self._asked_at >= self.operator_delay_s

    def start(self) -> "VehicleHarness":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.endpoint.close()
        if self.errors:
            raise self.errors[0]

    def __enter__(self) -> "VehicleHarness":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class Gcs:
    """A pymavlink ground station (sysid 255 by default) on the harness's port."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=compid, dialect="ardupilotmega")
        self.mav = self.conn.mav
        self.heartbeat()

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait_vehicle(self, timeout: float = 5.0):
        hb = self.recv("HEARTBEAT", timeout, lambda m: m.get_srcComponent() == 1)
        assert hb is not None, "no vehicle heartbeat"
        return hb

    def recv(self, kind: str | list[str], timeout: float = 2.0, cond=None):
        """The next message of ``kind`` (matching ``cond``) or None after ``timeout``."""
        kinds = [kind] if isinstance(kind, str) else kind
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.conn.recv_match(type=kinds, blocking=True, timeout=max(0.01, end - time.monotonic()))
            if msg is not None and (cond is None or cond(msg)):
                return msg
        return None

    def drain(self) -> None:
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, command, confirmation, *p)

    def ack(self, command: int, timeout: float = 2.0):
        return self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)

    def close(self) -> None:
        self.conn.close()


def stepped_vehicle(params: ParamStore | None = None, t: float = 0.0, lat: float = HOME[0],
                    lon: float = HOME[1]) -> Vehicle:
    """A real Vehicle that has seen one trusted fix (home set, out of INITIALISING) for socket-free tests."""
    vehicle = Vehicle(params or ParamStore(), VesselModel())
    vehicle.step(t, NavState(t, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, lat, lon), healthy_dbw(False))
    vehicle.drain_events()
    return vehicle


@contextmanager
def sitl_station() -> Iterator[tuple[Any, Gcs]]:
    """A real-time SITL in this process and a pymavlink station on its udpin link, heard in MANUAL: (sitl, station)."""
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
    from tests.support import free_udp_port

    port = free_udp_port()
    sim = Sitl(SitlOptions(mavlink=[f"udpin:127.0.0.1:{port}"], speedup=1.0))
    sim.start()
    gcs = None
    try:
        gcs = Gcs(port)
        assert gcs.recv("HEARTBEAT", 10, lambda m: m.get_srcComponent() == 1 and m.custom_mode == 0), "no MANUAL"
        yield sim, gcs
    finally:
        if gcs is not None:
            gcs.close()
        sim.close()
