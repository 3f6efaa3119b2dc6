"""Reboot from the real clients: MAVProxy's ``reboot`` and MAVSDK's ``action.reboot()`` restart
``marv sitl`` (the same process, re-executed) on the same links, with the parameters, the mission
and the signing key it had."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pymavlink import mavutil  # noqa: E402

from marv_autopilot.core.params import PARAMETERS  # noqa: E402
from tests.test_mavlink_mavproxy import MavProxy, write_wpl  # noqa: E402
from tests.test_mavlink_signing_clients import free_udp_port, station, wait_for  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KEY = hashlib.sha256(b"reboot-key").digest()
M = mavutil.mavlink
pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


class Sitl:
    """``marv sitl --wait`` with a state folder, a key, a client link exempt from signing (the
    client under test has no key) and a second link for a signed pymavlink station."""

    def __init__(self, tmp_path: Path) -> None:
        key_file = tmp_path / "boat.key"
        key_file.write_text(KEY.hex() + "\n")
        os.chmod(key_file, 0o600)
        self.client_port, self.signed_port = free_udp_port(), free_udp_port()
        self.state = tmp_path / "state"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "marv_autopilot.cli", "sitl", "--wait", "--speedup", "1", "--duration", "600",
             "--state-dir", str(self.state), "--signing-key", str(key_file),
             "--mavlink", f"udpin:127.0.0.1:{self.client_port}?unsigned=1",
             "--mavlink", f"udpin:127.0.0.1:{self.signed_port}"],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)})
        self.pid = self.proc.pid
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line.rstrip())

    def count(self, text: str) -> int:
        return sum(text in line for line in list(self.lines))

    def wait_line(self, text: str, n: int = 1, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.count(text) >= n:
                return
            assert self.proc.poll() is None, "marv sitl exited:\n" + "\n".join(self.lines[-30:])
            time.sleep(0.1)
        raise AssertionError(f"marv sitl never said {text!r} {n} times:\n" + "\n".join(self.lines[-30:]))

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def check_state_after_reboot(sitl: Sitl, wp_speed: float, items: int) -> None:
    """The signed station on the second link: the key holds, and parameters and mission are back."""
    assert sitl.proc.poll() is None and sitl.proc.pid == sitl.pid   # re-executed in place, not exited
    gcs, plain = station(sitl.signed_port, KEY), station(sitl.signed_port, None)
    try:
        assert wait_for(gcs, "HEARTBEAT", 30, lambda m: m.get_srcComponent() == 1) is not None
        gcs.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
        value = wait_for(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "WP_SPEED", ping=False)
        assert value is not None and value.param_value == pytest.approx(wp_speed)
        gcs.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
        count = wait_for(gcs, "MISSION_COUNT", 5, ping=False)
        assert count is not None and count.count == items
        plain.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)          # unsigned: still refused
        assert wait_for(plain, "PARAM_VALUE", 2, ping=False) is None
    finally:
        gcs.close(), plain.close()


def test_mavproxy_reboot_brings_the_vehicle_back_on_the_same_links_with_params_mission_and_key(tmp_path):
    sitl = Sitl(tmp_path)
    mp = None
    try:
        sitl.wait_line("listening for MAVLink")
        mp = MavProxy(sitl.client_port, tmp_path)
        mp.expect("online system 1", timeout=60)
        mp.expect(f"Received {len(PARAMETERS)} parameters", timeout=60)   # MAVProxy sets only what it knows
        mp.cmd(f"wp load {write_wpl(tmp_path / 'mission.txt', 8)}")
        mp.expect("MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout=30)
        mp.cmd("param set WP_SPEED 6.5")
        mp.collect(1.5)
        mp.cmd("module load misc")                         # MAVProxy's ``reboot`` lives there
        mp.expect("Loaded module misc")
        mp.cmd("reboot")
        sitl.wait_line("rebooting")
        sitl.wait_line("listening for MAVLink", n=2)
        check_state_after_reboot(sitl, 6.5, 8)
        mp.cmd("wp list")                                  # MAVProxy talks to the new run on its link
        mp.expect("Requesting 8 waypoints", timeout=30)
    finally:
        if mp is not None:
            mp.close()
        sitl.close()


def test_mavsdk_action_reboot_brings_the_vehicle_back_with_params_mission_and_key(tmp_path):
    from tests.test_mavlink_mavsdk import Client, raw_mission

    sitl = Sitl(tmp_path)
    client = None
    try:
        sitl.wait_line("listening for MAVLink")
        client = Client(sitl.client_port)
        client.mission.upload_mission(raw_mission(5))
        client.param.set_param_float("WP_SPEED", 3.5)
        client.action.reboot()
        sitl.wait_line("rebooting")
        sitl.wait_line("listening for MAVLink", n=2)
        check_state_after_reboot(sitl, 3.5, 5)
    finally:
        if client is not None:
            client.close()
        sitl.close()


def test_marv_run_reboots_in_place_with_its_parameters_and_key(tmp_path):
    key_file = tmp_path / "boat.key"
    key_file.write_text(KEY.hex() + "\n")
    os.chmod(key_file, 0o600)
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "marv_autopilot.cli", "run", "--can-interface", "virtual", "--can-channel",
         f"reboot-{os.getpid()}", "--ins", "none", "--duration", "120", "--state-dir", str(tmp_path / "state"),
         "--signing-key", str(key_file), "--mavlink", f"udpin:127.0.0.1:{port}"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(line.rstrip() for line in proc.stderr), daemon=True).start()
    gcs = station(port, KEY)
    try:
        assert wait_for(gcs, "HEARTBEAT", 60, lambda m: m.get_srcComponent() == 1) is not None
        gcs.mav.param_set_send(1, 1, b"WP_RADIUS", 9.5, M.MAV_PARAM_TYPE_REAL32)
        assert wait_for(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "WP_RADIUS", ping=False).param_value == 9.5
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = wait_for(gcs, "COMMAND_ACK", 5, lambda m: m.command == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, ping=False)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 60
        while sum("marv run: MARV Autopilot" in line for line in list(lines)) < 2 and time.monotonic() < end:
            assert proc.poll() is None, "\n".join(lines)
            time.sleep(0.1)
        assert proc.poll() is None and any("rebooting" in line for line in lines), "\n".join(lines)
        while gcs.recv_match(blocking=False) is not None:
            pass
        assert wait_for(gcs, "HEARTBEAT", 60, lambda m: m.get_srcComponent() == 1) is not None   # signed: key kept
        gcs.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
        assert wait_for(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "WP_RADIUS", ping=False).param_value == 9.5
    finally:
        gcs.close()
        if proc.poll() is None:
            proc.terminate()
            proc.wait(20)
