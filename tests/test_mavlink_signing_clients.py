"""Signing with the real clients, unmodified: MAVProxy's ``signing setup`` against the running
vehicle, and a pymavlink station against ``marv sitl --signing-key``, each across a restart."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.support.mavlink_harness import Gcs, VehicleHarness  # first: it selects MAVLink 2 for pymavlink
from pymavlink import mavutil  # noqa: E402

from mavlink.dialect import mav  # noqa: E402
from mavlink.signing import split_signature  # noqa: E402
from tests.test_mavlink_mavproxy import MavProxy  # noqa: E402
from tests.support import free_udp_port  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PASSPHRASE = "marv-on-the-water"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()   # what MAVProxy makes of the passphrase
pytestmark = [pytest.mark.slow, pytest.mark.timeout(150)]


def until(condition, timeout: float = 10.0, what: str = "condition") -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


class Relay:
    """A loopback UDP relay that records every datagram: what an eavesdropper on the radio hears."""

    def __init__(self, vehicle_port: int) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.client = None
        self.up: list[bytes] = []
        self.down: list[bytes] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.front.getsockname()[1]

    def _run(self) -> None:
        import select

        while not self._stop.is_set():
            ready, _w, _x = select.select([self.front, self.back], [], [], 0.1)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.front:
                    self.client = addr
                    self.up.append(data)
                    self.back.sendto(data, self.vehicle)
                elif self.client is not None:
                    self.down.append(data)
                    self.front.sendto(data, self.client)

    def inject(self, data: bytes) -> None:
        """Send a recorded datagram to the vehicle again, from the relay's own address."""
        self.back.sendto(data, self.vehicle)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.front.close(), self.back.close()


def decoded(datagrams: list[bytes]):
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    return [(d, m) for d in datagrams for m in parser.parse_buffer(d) or []]


def param_set_datagram(relay: Relay, value: float) -> bytes:
    for data, m in decoded(list(relay.up)):
        if m.get_type() == "PARAM_SET" and m.param_id == "WP_SPEED" and abs(m.param_value - value) < 1e-6:
            return data
    raise AssertionError(f"MAVProxy's PARAM_SET WP_SPEED {value} not seen")


def vehicle_timestamps(datagrams: list[bytes]) -> list[int]:
    return [sig[1] for sig in (split_signature(d) for d in datagrams) if sig is not None]


def test_mavproxy_signing_setup_then_only_its_signed_commands_act_and_the_key_survives_a_restart(tmp_path):
    state = tmp_path / "vehicle"
    port = free_udp_port()
    harness = VehicleHarness(state, extra_urls=[f"udpin:127.0.0.1:{port}"]).start()
    relay = Relay(port)
    # parameters by PARAM_VALUE: an FTP download under way when the key is set is retried and
    # lands after `param fetch`'s own, which MAVProxy then refills under a `param set`
    mp = MavProxy(relay.port, tmp_path, modules="wp,param,mode,arm,cmdlong")
    plain = Gcs(harness.port, sysid=250)
    forger = mavutil.mavlink_connection(f"udpout:127.0.0.1:{harness.port}", source_system=251,
                                        dialect="ardupilotmega", robust_parsing=True)
    forger.setup_signing(bytes(range(32)), sign_outgoing=True)
    try:
        mp.expect("online system 1")
        mp.cmd("module load signing")
        mp.expect("Loaded module signing")
        mp.cmd(f"signing setup {PASSPHRASE}")
        mp.expect("Setup signing key")
        until(lambda: harness.endpoint.signing.key == KEY, what="the key to be set")
        mp.cmd("param fetch")                          # MAVProxy now accepts only signed packets
        mp.expect(f"Received {len(harness.params)} parameters", timeout=30)
        mp.cmd("param set WP_SPEED 4.5")
        until(lambda: harness.params["WP_SPEED"] == 4.5, what="MAVProxy's param set")

        plain.mav.param_set_send(1, 1, b"WP_SPEED", 7.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        forger.mav.param_set_send(1, 1, b"WP_SPEED", 8.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        until(lambda: harness.endpoint.links[0].stats.unsigned >= 1
              and harness.endpoint.links[0].stats.bad_signature >= 1, what="the rejections")
        assert harness.params["WP_SPEED"] == 4.5

        recorded = param_set_datagram(relay, 4.5)
        mp.cmd("param set WP_SPEED 5.5")
        until(lambda: harness.params["WP_SPEED"] == 5.5, what="the second param set")
        relay.inject(recorded)
        plain.conn.write(recorded)                      # the same bytes on the other link
        until(lambda: sum(link.stats.replayed for link in harness.endpoint.links) >= 2, what="the replays")
        assert harness.params["WP_SPEED"] == 5.5
        assert "Link 0 rejected" in "\n".join(mp.collect(1.0) + mp.transcript)   # told, rate-limited

        before = vehicle_timestamps(relay.down)
        harness.stop()
        harness = VehicleHarness(state, extra_urls=[f"udpin:127.0.0.1:{port}"]).start()
        assert harness.endpoint.signing.key == KEY     # from the state dir, nobody set it again
        after_restart = len(relay.down)
        mp.cmd("param set WP_SPEED 6.5")
        until(lambda: harness.params["WP_SPEED"] == 6.5, timeout=15, what="MAVProxy's command after the restart")
        mp.cmd("param fetch")
        mp.expect(f"Received {len(harness.params)} parameters", timeout=30)
        after = vehicle_timestamps(relay.down[after_restart:])
        assert after and min(after) > max(before)
        relay.inject(recorded)
        until(lambda: harness.endpoint.links[1].stats.replayed >= 1, what="the replay after the restart")
        assert harness.params["WP_SPEED"] == 6.5
    finally:
        mp.close(), plain.close(), forger.close(), relay.close()
        harness.stop()


def start_sitl(port: int, state: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "marv_autopilot.cli", "sitl", "--speedup", "1",
                             "--duration", "300", "--mavlink", f"udpin:127.0.0.1:{port}",
                             "--state-dir", str(state), *extra],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop_sitl(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=20)
    return err


def station(port: int, key: bytes | None):
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega",
                                      robust_parsing=True)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)   # unsigned packets from the vehicle: refused
    return conn


def wait_for(conn, kind: str, timeout: float, cond=lambda m: True, ping: bool = True):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if ping:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and cond(m):
            return m
    return None


def test_pymavlink_signs_against_marv_sitl_with_a_key_file_and_the_key_and_timestamp_hold_after_a_restart(tmp_path):
    key_file = tmp_path / "boat.key"
    key_file.write_text(KEY.hex() + "\n")
    os.chmod(key_file, 0o600)
    state, port = tmp_path / "state", free_udp_port()
    proc = start_sitl(port, state, "--signing-key", str(key_file))
    gcs, plain = station(port, KEY), station(port, None)
    try:
        beat = wait_for(gcs, "HEARTBEAT", 30, lambda m: m.get_srcComponent() == 1)
        assert beat is not None, "no signed heartbeat from marv sitl"
        before = split_signature(beat.get_msgbuf())[1]
        plain.mav.param_set_send(1, 1, b"WP_SPEED", 7.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        gcs.mav.param_set_send(1, 1, b"WP_SPEED", 4.5, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        value = wait_for(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "WP_SPEED", ping=False)
        assert value is not None and value.param_value == 4.5
        assert wait_for(plain, "PARAM_VALUE", 2, ping=False) is None   # the unsigned station gets nothing
        last = wait_for(gcs, "HEARTBEAT", 5, lambda m: m.get_srcComponent() == 1)
        before = max(before, split_signature(last.get_msgbuf())[1])
        err = stop_sitl(proc)
        assert "Traceback" not in err and KEY.hex() not in err
        stored = json.loads((state / "signing.json").read_text())
        assert stored["key"] == KEY.hex() and stored["timestamp"] >= before
        while gcs.recv_match(blocking=False) is not None:
            pass                                        # what the first run sent last

        proc = start_sitl(port, state)                  # no --signing-key: the stored one holds
        beat = wait_for(gcs, "HEARTBEAT", 30, lambda m: m.get_srcComponent() == 1)
        assert beat is not None, "no heartbeat signed with the stored key after the restart"
        assert split_signature(beat.get_msgbuf())[1] > stored["timestamp"]
        gcs.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
        value = wait_for(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "WP_SPEED", ping=False)
        assert value is not None and value.param_value == 4.5
        assert oct(os.stat(state / "signing.json").st_mode & 0o777) == "0o600"
    finally:
        gcs.close(), plain.close()
        if proc.poll() is None:
            stop_sitl(proc)
