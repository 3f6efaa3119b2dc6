"""MAVProxy 1.8 (unmodified), scripted through its console, flies the vehicle over loopback UDP."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.support.mavlink_harness import HOME, VehicleHarness

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
pytestmark = [pytest.mark.slow, pytest.mark.timeout(90)]


class MavProxy:
    """A MAVProxy process whose console we type into and read from."""

    def __init__(self, port: int, cwd: Path, modules: str = "wp,param,mode,arm,cmdlong,ftp") -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}", "--no-state", "--nowait",
             f"--default-modules={modules}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, cwd=cwd)
        self.lines: queue.Queue[str] = queue.Queue()
        self.transcript: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def expect(self, text: str, timeout: float = 15.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.transcript.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}; transcript:\n" + "\n".join(self.transcript[-40:]))

    def collect(self, seconds: float) -> list[str]:
        end, got = time.monotonic() + seconds, []
        while time.monotonic() < end:
            try:
                got.append(self.lines.get(timeout=0.05))
            except queue.Empty:
                pass
        self.transcript += got
        return got

    def cmd(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


def write_wpl(path: Path, n: int) -> Path:
    rows = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]:.7f}\t{HOME[1]:.7f}\t0\t1"]
    rows += [f"{i}\t0\t3\t16\t0\t2\t0\t0\t{HOME[0] + i * 1e-4:.7f}\t{HOME[1]:.7f}\t0\t1" for i in range(1, n)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_mavproxy_loads_lists_and_sets_waypoints_sets_params_modes_and_arms(tmp_path):
    with VehicleHarness(tmp_path / "vehicle") as harness:
        mp = MavProxy(harness.port, tmp_path)
        try:
            mp.expect("online system 1")
            mp.expect(f"Received {len(harness.params)} parameters")
            mp.cmd(f"wp load {write_wpl(tmp_path / 'mission.txt', 8)}")
            mp.expect("MISSION_ACK: TYPE_MISSION: ACCEPTED")
            with harness.lock:
                lats = [i.x for i in harness.vehicle.plan.missions[0][1:]]
            assert lats == [round((HOME[0] + i * 1e-4) * 1e7) for i in range(1, 8)]

            mp.cmd("wp list")
            mp.expect("Requesting 8 waypoints")
            listed = [line for line in mp.collect(2.0) if line.lstrip().startswith("16 ")]
            assert len(listed) == 8

            mp.cmd("wp set 3")
            mp.collect(1.0)
            with harness.lock:
                assert harness.vehicle.mission_seq == 3

            mp.cmd("param fetch")
            mp.expect(f"Received {len(harness.params)} parameters")
            mp.cmd("param set WP_SPEED 4.5")
            mp.cmd("param set FS_GCS_ENABLE 1")
            mp.collect(1.5)
            assert harness.params["WP_SPEED"] == 4.5 and harness.params["FS_GCS_ENABLE"] == 1

            mp.cmd("mode HOLD")
            mp.expect("Mode HOLD")
            mp.cmd("arm throttle")
            mp.expect("ARMED")
            mp.cmd("mode AUTO")
            mp.expect("DO_SET_MODE: ACCEPTED")
            with harness.lock:
                assert harness.vehicle.mode == 10 and harness.vehicle.armed
            mp.cmd("mode RTL")
            mp.expect("RTL>")   # the prompt shows the mode; at home RTL keeps station there
        finally:
            mp.close()


def test_mavproxy_arm_throttle_shows_the_wait_for_the_operator_and_then_the_result(tmp_path):
    with VehicleHarness(tmp_path / "vehicle") as harness:
        harness.operator_delay_s = 3.0
        mp = MavProxy(harness.port, tmp_path)
        try:
            mp.expect("online system 1")
            mp.cmd("arm throttle")
            mp.expect("Arming: engage 12 V Auto within 30 s")
            mp.expect("COMPONENT_ARM_DISARM: IN_PROGRESS")
            waiting = mp.collect(1.5)
            assert not any("ACCEPTED" in line for line in waiting)
            assert sum("COMPONENT_ARM_DISARM: IN_PROGRESS" in line for line in waiting) >= 2   # repeated
            mp.expect("COMPONENT_ARM_DISARM: ACCEPTED", timeout=5.0)
            with harness.lock:
                assert harness.vehicle.armed
            mp.cmd("disarm")
            mp.expect("DISARMED")

            with harness.lock:
                harness.operator_engages = False   # lets go: the disarmed ACU stops asking for control
                harness.params.set("MARV_ARM_WAIT", 2.0)
            mp.expect("Operator takeover: 12 V Auto off")
            mp.cmd("arm throttle")
            mp.expect("COMPONENT_ARM_DISARM: IN_PROGRESS")
            mp.expect("COMPONENT_ARM_DISARM: FAILED", timeout=5.0)
            mp.collect(0.5)
            assert any("Arming timed out: 12 V Auto not engaged" in line for line in mp.transcript[-10:])
            with harness.lock:
                assert not harness.vehicle.armed
        finally:
            mp.close()
