"""`marv sitl` end to end: the simulated MARV flies its missions from the command line."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
MARV = [sys.executable, "-m", "marv_autopilot.cli"]


def marv(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([*MARV, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.timeout(300)
def test_the_default_mission_is_the_thesis_course_and_it_is_flown_to_the_end(tmp_path):
    report_path = tmp_path / "r.json"
    proc = marv("sitl", "--auto", "--until-done", "--speedup", "0", "--mavlink", "none",
                "--report", str(report_path))
    assert proc.returncode == 0, proc.stderr
    report = json.loads(report_path.read_text())
    assert report["completed"] is True
    assert report["waypoints_total"] == 26
    assert report["waypoints_reached"] == 26
    for key in ("sim_time_s", "wall_time_s", "xte_rms_m", "xte_p95_m", "xte_max_m", "speed_err_rms_mps"):
        assert isinstance(report[key], float)
    assert len(report["min_wp_distance_m"]) == 26
    assert report["seed"] == 0 and report["options"]["auto"] is True
    # every waypoint was really approached within its 15 m acceptance radius
    assert max(report["min_wp_distance_m"]) <= 15.0
    # and the terminal was told: the last waypoint, then the completion with its one-line summary
    assert "waypoint 26/26 reached" in proc.stderr and "mission complete: 26 waypoints reached in " in proc.stderr


@pytest.mark.timeout(120)
def test_a_mission_that_cannot_be_completed_exits_non_zero_with_a_reason(tmp_path):
    proc = marv("sitl", "--auto", "--until-done", "--speedup", "0", "--mavlink", "none",
                "--operator", "takeover@20s", "--duration", "40", "--report", str(tmp_path / "r.json"))
    assert proc.returncode == 1
    assert "mission not completed" in proc.stderr
    assert json.loads((tmp_path / "r.json").read_text())["completed"] is False


@pytest.mark.parametrize("args, message", [
    (["--mission", "no/such/file.plan"], "no/such/file.plan"),
    (["--param", "WP_RADIUS=-3"], "WP_RADIUS"),
    (["--param", "NO_SUCH_PARAM=1"], "NO_SUCH_PARAM"),
    (["--wind", "8"], "--wind"),
    (["--operator", "dance@3s"], "dance"),
    (["--plant-thrust", "0"], "--plant-thrust"),
    (["--plant-model", "no/such/hull.yaml"], "no/such/hull.yaml"),
])
def test_bad_options_are_refused_with_a_clear_message(args, message):
    proc = marv("sitl", "--speedup", "0", "--duration", "1", "--mavlink", "none", *args, timeout=60)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr


def _short_run(seed: int) -> dict:
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=40, seed=seed, wind=(8.0, 45.0),
                            current=(0.5, 90.0), waves=(0.5, 4.0, 200.0)))
    try:
        report = sitl.run()
    finally:
        sitl.close()
    return {k: v for k, v in report.items() if k != "wall_time_s"}


@pytest.mark.timeout(120)
def test_a_run_is_reproducible_from_its_seed_and_differs_with_another_seed():
    first, again, other = _short_run(3), _short_run(3), _short_run(4)
    assert first == again
    assert first["xte_rms_m"] != other["xte_rms_m"]


@pytest.mark.timeout(120)
def test_a_vehicle_warning_pops_up_on_the_operators_panel_as_on_the_real_boat():
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=30, operator=["ncu:silent@15s"]))
    try:
        sitl.run()
        popups = [text for _t, text in sitl.dbw.ocu.popups]
    finally:
        sitl.close()
    # the OCU shows its own unit warning and the autopilot's notification (897) about it
    assert any("NCU" in text for text in popups)
    assert len(popups) >= 2, popups


@pytest.mark.timeout(60)
def test_ctrl_c_stops_a_real_time_run_cleanly_and_still_writes_the_report(tmp_path):
    import signal

    report = tmp_path / "r.json"
    proc = subprocess.Popen([*MARV, "sitl", "--mavlink", "udpout:127.0.0.1:14594", "--report", str(report)],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:          # flying (the default): interrupt once it is armed, however slow the start
        seen.append(line)
        if line.rstrip().endswith("] armed"):
            break
    proc.send_signal(signal.SIGINT)
    _out, rest = proc.communicate(timeout=30)
    err = "".join(seen) + rest
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert json.loads(report.read_text())["completed"] is False
