"""``marv replay``: the thesis model on the sea trials, and the replay's own bookkeeping."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.files.modelfile import save_model
from marv_autopilot.files.segments import Segment, load_segment
from sitl.dynamics import VesselSim
from sitl.trial_replay import replay_segment
from tests.support import SEA_TRIALS as _SEA, marv_command

SEA_TRIALS = str(_SEA)

# An independent implementation of the thesis model (jet thrust, cubic drag, measured steering
# and throttle_cmd held per sample, RK4 at 0.01 s): RMS u (m/s), RMS r (deg/s).
REFERENCE = {
    "dev_0623_accel_coast_1": (0.72, 7.7),
    "dev_0623_accel_coast_3": (0.46, 10.5),
    "dev_0623_turning_circles": (3.68, 10.0),
    "dev_0623_turning_fast": (2.28, 9.8),
    "dev_0720_heading_test_auto": (1.03, 5.7),
    "dev_0720_zcourse_auto": (1.50, 8.7),
    "dev_0923_vastervik_sok_auto": (1.07, 8.6),
}
KEYS = {"rms_u", "rms_v", "rms_r", "rms_yaw_deg", "final_position_error_m", "restart10_p95_m", "duration_s"}


def marv_replay(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*marv_command(), "replay", *args], capture_output=True, text=True, timeout=60)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_the_thesis_model_replays_each_sea_trial_as_the_independent_implementation_does(name: str) -> None:
    done = marv_replay(f"{SEA_TRIALS}/{name}.csv", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert KEYS <= set(result)
    rms_u, rms_r = REFERENCE[name]
    assert result["rms_u"] == pytest.approx(rms_u, rel=0.10)
    assert result["rms_r"] == pytest.approx(rms_r, rel=0.10)
    assert result["duration_s"] == pytest.approx(load_segment(f"{SEA_TRIALS}/{name}.csv").duration_s)


def synthetic_segment(throttle: list[float], steering: list[float], holes: tuple[int, ...] = ()) -> Segment:
    """A segment logged from the simulator itself: replay must reproduce it exactly."""
    n = len(throttle)
    sim = VesselSim(eta=(3.0, -4.0, 0.5), nu=(6.0, 0.1, 0.02))
    rows = []
    held_thr, held_st = 0.0, 0.0
    for i in range(n):
        rows.append(sim.eta + sim.nu)
        held_thr = held_thr if math.isnan(throttle[i]) else throttle[i]
        held_st = held_st if math.isnan(steering[i]) else steering[i]
        for _ in range(5):
            sim.step(held_thr, held_st)
    data = np.array(rows)
    cols = {"t": np.arange(n) * 0.05, "throttle_cmd": np.array(throttle), "steering_angle": np.array(steering)}
    for j, name in enumerate(("north", "east", "yaw", "u", "v", "r")):
        cols[name] = data[:, j]
    cols["yaw"] = (cols["yaw"] + np.pi) % (2 * np.pi) - np.pi
    for i in holes:
        cols["north"][i] = np.nan
    return Segment("synthetic", cols)


def test_a_segment_logged_from_the_simulator_replays_with_no_error() -> None:
    n = 500                                         # 25 s: two restart windows
    throttle = [30.0 + 20.0 * math.sin(i / 40.0) for i in range(n)]
    steering = [12.0 * math.sin(i / 25.0) for i in range(n)]
    result = replay_segment(synthetic_segment(throttle, steering))
    for key in ("rms_u", "rms_v", "rms_r", "rms_yaw_deg", "final_position_error_m", "restart10_p95_m"):
        assert result[key] < 1e-9, key
    assert result["restart10_windows"] == 2 and result["duration_s"] == pytest.approx(24.95)


def test_missing_inputs_hold_the_last_logged_value_and_start_at_zero() -> None:
    throttle = [math.nan] * 10 + [40.0] * 100 + [math.nan] * 50 + [25.0] * 100
    steering = [math.nan] * 30 + [5.0] * 100 + [math.nan] * 130
    segment = synthetic_segment(throttle, steering, holes=(200,))
    result = replay_segment(segment)
    assert result["rms_u"] < 1e-9 and result["rms_r"] < 1e-9 and result["final_position_error_m"] < 1e-9


def test_the_reverse_lever_drives_a_bucket_and_only_a_real_pull_engages_it() -> None:
    """dev_2022_reverse backs up at 0.3-1.5 m/s on 35-70 % reverse lever with the forward lever
    idle: a model with a bucket backs up with it, the thesis model (no bucket) drifts to rest."""
    segment = load_segment(f"{SEA_TRIALS}/dev_2022_reverse.csv")
    bucket = THESIS_MODEL.with_(k_rev=0.15, k_rev_thr=0.55, k_yaw_rev=1.9, steering_bias_rev_deg=4.0)
    thesis, backing = replay_segment(segment), replay_segment(segment, bucket)
    assert thesis["rms_u"] == pytest.approx(0.68, abs=0.01)
    assert backing["rms_u"] < 0.6 * thesis["rms_u"]
    idle = synthetic_segment([20.0] * 200, [0.0] * 200)
    idle.columns["reverse_lever"] = np.full(200, 0.6)        # the lever's idle reading
    assert replay_segment(idle, bucket)["rms_u"] < 1e-9


@pytest.mark.slow
def test_the_model_file_is_the_model_replayed(tmp_path) -> None:
    path = tmp_path / "fitted.yaml"
    save_model(THESIS_MODEL.with_(thrust_model="linear", steering_bias_deg=2.5), path)
    segment = f"{SEA_TRIALS}/dev_0720_heading_test_auto.csv"
    fitted = json.loads(marv_replay(segment, "--json", "--model", str(path)).stdout)
    thesis = replay_segment(load_segment(segment))
    assert fitted["thrust_model"] == "linear"
    assert fitted["rms_r"] != pytest.approx(thesis["rms_r"], rel=0.01)


def test_commanded_steering_through_the_ncu_model_stays_close_to_the_measured_replay() -> None:
    segment = load_segment(f"{SEA_TRIALS}/dev_0720_zcourse_auto.csv")
    measured = replay_segment(segment)
    commanded = replay_segment(segment, steering="cmd")
    assert commanded["steering"] == "cmd"
    assert commanded["rms_r"] == pytest.approx(measured["rms_r"], rel=0.15)


@pytest.mark.slow
def test_a_time_window_replays_only_that_part() -> None:
    done = marv_replay(f"{SEA_TRIALS}/dev_0623_turning_circles.csv", "--start", "20", "--end", "45", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["duration_s"] == pytest.approx(25.0) and result["restart10_windows"] == 2


@pytest.mark.slow
def test_commanded_steering_on_a_manual_drive_is_refused_clearly() -> None:
    done = marv_replay(f"{SEA_TRIALS}/dev_0623_accel_coast_1.csv", "--steering", "cmd")
    assert done.returncode == 2
    assert "no steering_cmd" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.slow
@pytest.mark.parametrize("content, message", [
    ("t,north\n0.0,abc\n", "not a number"),
    ("north,east\n1,2\n", "no 't' column"),
    ("t,throttle_cmd\n0.0,1\n0.05,2\n", "missing state column"),
])
def test_malformed_segments_get_an_error_not_a_traceback(tmp_path, content: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    done = marv_replay(str(path), "--json")
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr


@pytest.mark.slow
def test_a_step_that_does_not_divide_the_sample_period_is_refused() -> None:
    done = marv_replay(f"{SEA_TRIALS}/dev_0623_accel_coast_1.csv", "--dt", "0.003")
    assert done.returncode == 2 and "divide" in done.stderr
    done = marv_replay(f"{SEA_TRIALS}/dev_0623_accel_coast_1.csv", "--dt", "0")
    assert done.returncode == 2 and "positive" in done.stderr
    done = marv_replay(f"{SEA_TRIALS}/no_such_segment.csv")
    assert done.returncode == 2 and "no such segment" in done.stderr
