"""`marv sitl` at a terminal: it flies by default, says how to connect, and tells what happens when."""

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from marv_autopilot.app.run_events import RunWatcher
from marv_autopilot.commands.sitl import DEFAULT_MAVLINK, connect_hints
from marv_autopilot.core.events import ArmedChanged, ItemReached, ModeChanged, Takeover
from marv_autopilot.core.mission.sequencer import MissionState
from tests.support import free_udp_port

ROOT = Path(__file__).resolve().parents[1]
MARV = [sys.executable, "-m", "marv_autopilot.cli"]
STAMPED = re.compile(r"^\[\s*\d+\.\d s\] ")


def marv_sitl(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*MARV, "sitl", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def event_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if STAMPED.match(line)]


# --- the lines, from the vehicle's events ---------------------------------------------------------

def test_each_event_is_one_line_with_the_simulated_time():
    watcher = RunWatcher({0: "MANUAL", 10: "AUTO"}, waypoints=[2, 3], legs=2, xte_rms=lambda: 0.5)
    lines = watcher.events(12.0, [ModeChanged(10), ArmedChanged(True), ItemReached(1), ItemReached(2)])
    assert lines == ["[    12.0 s] mode AUTO", "[    12.0 s] armed",
                     "[    12.0 s] waypoint 1/2 reached (item 2), XTE RMS so far 0.50 m"]   # item 1 is no waypoint
    assert watcher.events(20.0, [Takeover("Operator takeover"), ArmedChanged(False)]) == [
        "[    20.0 s] Operator takeover: the operator has the boat (MANUAL)", "[    20.0 s] disarmed"]


def test_failsafes_are_told_as_they_enter_and_clear_and_completion_once():
    watcher = RunWatcher({}, waypoints=[2], legs=1, xte_rms=lambda: 0.25)
    active = int(MissionState.ACTIVE)
    assert watcher.state(1.0, {}, active) == []
    assert watcher.state(2.0, {"DBW": "DbW failure: NCU NC"}, active) == ["[     2.0 s] FAILSAFE DBW: DbW failure: NCU NC"]
    assert watcher.state(3.0, {"DBW": "DbW failure: NCU NC"}, active) == []
    assert watcher.state(4.0, {}, active) == ["[     4.0 s] failsafe DBW cleared"]
    done = int(MissionState.COMPLETE)
    assert watcher.state(5.0, {}, done) == ["[     5.0 s] mission complete: 0 waypoints reached in 5.0 s, XTE RMS 0.25 m"]
    assert watcher.state(6.0, {}, done) == []


def test_the_default_endpoints_are_explained_for_qgroundcontrol_mavsdk_and_another_machine():
    text = "\n".join(connect_hints(DEFAULT_MAVLINK, auto=True))
    assert "UDP 14550" in text and "MAVSDK udpout://127.0.0.1:14540" in text and "--mavlink udpout:HOST:14550" in text
    assert "armed, AUTO" in text
    assert "waiting disarmed in MANUAL" in "\n".join(connect_hints(DEFAULT_MAVLINK, auto=False))


# --- the command ------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.timeout(120)
def test_with_no_flag_it_arms_flies_the_mission_in_auto_and_tells_each_waypoint_and_a_takeover():
    gcs, mavsdk = free_udp_port(), free_udp_port()
    proc = marv_sitl("--speedup", "0", "--duration", "145", "--operator", "takeover@140s",
                     "--mavlink", f"udpout:127.0.0.1:{gcs}", "--mavlink", f"udpin:127.0.0.1:{mavsdk}")
    assert proc.returncode == 0, proc.stderr
    assert f"QGroundControl there listens on UDP {gcs}" in proc.stderr
    assert f"MAVSDK udpout://127.0.0.1:{mavsdk}" in proc.stderr
    assert "--mavlink udpout:HOST:14550" in proc.stderr
    events = [STAMPED.sub("", line) for line in event_lines(proc.stderr)]
    assert events[:3] == ["mode MANUAL", "mode AUTO", "armed"]
    assert re.fullmatch(r"waypoint 1/26 reached \(item 2\), XTE RMS so far \d+\.\d\d m", events[3])
    assert events[-3:] == ["disarmed", "mode MANUAL", "Operator takeover: the operator has the boat (MANUAL)"]
    assert proc.stderr.splitlines()[-1].startswith("marv sitl: not completed: 1/26 waypoints")


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_wait_starts_disarmed_in_manual_for_a_ground_station_to_arm(tmp_path):
    report = tmp_path / "r.json"
    proc = marv_sitl("--wait", "--speedup", "0", "--duration", "20", "--mavlink", "none", "--report", str(report))
    assert proc.returncode == 0, proc.stderr
    assert "waiting disarmed in MANUAL" in proc.stderr
    assert [STAMPED.sub("", line) for line in event_lines(proc.stderr)] == ["mode MANUAL"]
    assert json.loads(report.read_text())["options"]["auto"] is False


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_a_failsafe_is_told_with_its_reason():
    proc = marv_sitl("--speedup", "0", "--duration", "40", "--mavlink", "none", "--operator", "ncu:silent@30s")
    assert proc.returncode == 0, proc.stderr
    events = [STAMPED.sub("", line) for line in event_lines(proc.stderr)]
    assert any(line.startswith("FAILSAFE DBW: ") and "NCU" in line for line in events), events


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_quiet_prints_only_the_summary():
    proc = marv_sitl("--quiet", "--speedup", "0", "--duration", "20", "--mavlink", "none")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("marv sitl: not completed: 0/26 waypoints in 20.0 s"), lines


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_sigterm_ends_a_real_time_run_as_ctrl_c_does_summary_and_report_written(tmp_path):
    report = tmp_path / "r.json"
    proc = subprocess.Popen([*MARV, "sitl", "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", "--report",
                             str(report), "--log", str(tmp_path / "logs")],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:          # the lines come as they happen, at the terminal's pace
        seen.append(line)
        if line.rstrip().endswith("] armed"):
            break
    proc.send_signal(signal.SIGTERM)
    _out, rest = proc.communicate(timeout=30)
    err = "".join(seen) + rest
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert err.splitlines()[-1].startswith("marv sitl: not completed: 0/26 waypoints")
    written = json.loads(report.read_text())
    assert written["completed"] is False and written["failure"] == "terminated (SIGTERM)"
    assert 3.0 <= written["sim_time_s"] <= 10.0
    logs = list((tmp_path / "logs").rglob("signals.csv"))   # closed: the last row is whole
    assert logs and logs[0].read_text().endswith("\n")
