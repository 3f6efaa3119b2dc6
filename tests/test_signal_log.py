"""The signal log: a CSV written off the control loop, read back as a replayable segment."""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest

from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.files.logs import load_log
from marv_autopilot.files.signals import MAGIC, SignalLog, marker_intervals, read_signal_log
from sitl.dynamics import VesselSim
from sitl.trial_replay import replay_segment

COLUMNS = ["t", "true_north", "true_east", "true_psi", "true_u", "true_v", "true_r",
           "north", "east", "psi", "u", "v", "r", "nav_source", "throttle_cmd_pct", "throttle_actual_pct",
           "steering_cmd_deg", "steering_actual_deg", "mode", "armed", "mission_seq", "failsafe",
           "logging_marker"]


def _sitl_rows(seconds: float = 20.0) -> list[dict]:
    """A 20 Hz log of a simulated hull: a throttle step and a turn, estimate = truth + offset."""
    sim = VesselSim(THESIS_MODEL, dt=0.01, nu=(2.0, 0.0, 0.0))
    rows = []
    for k in range(round(seconds / 0.05) + 1):
        t = k * 0.05
        throttle = 20.0 if t < 5 else 45.0
        steering = 0.0 if t < 10 else 8.0
        (n, e, psi), (u, v, r) = sim.eta, sim.nu
        rows.append({"t": t, "true_north": n, "true_east": e, "true_psi": psi, "true_u": u, "true_v": v,
                     "true_r": r, "north": n + 0.5, "east": e, "psi": psi, "u": u + 0.1, "v": v, "r": r,
                     "nav_source": "INS", "throttle_cmd_pct": throttle, "throttle_actual_pct": throttle,
                     "steering_cmd_deg": steering, "steering_actual_deg": steering, "mode": "AUTO",
                     "armed": True, "mission_seq": 1 + (t >= 10), "failsafe": 0,
                     "logging_marker": -1 if t < 5 else (0 if t < 12 else 1)})
        for _ in range(5):
            sim.step(throttle, steering)
    return rows


def test_rows_come_back_as_named_columns_with_text_and_empty_fields(tmp_path):
    path = tmp_path / "signals.csv"
    with SignalLog(path, ["t", "x", "mode", "armed"]) as log:
        log.write({"t": 0.0, "x": 1.5, "mode": "MANUAL", "armed": False})
        log.write([0.05, float("nan"), "AUTO", True])
        log.write({"t": 0.1, "mode": "AUTO"})
    assert log.rows_written == 3 and log.dropped == 0 and log.error is None
    assert path.read_text().splitlines()[:2] == [MAGIC, "t,x,mode,armed"]
    seg = read_signal_log(path)
    assert seg["t"].tolist() == [0.0, 0.05, 0.1]
    assert seg["x"][0] == 1.5 and math.isnan(seg["x"][1]) and math.isnan(seg["x"][2])
    assert seg["mode"].tolist() == ["MANUAL", "AUTO", "AUTO"]
    assert seg["armed"][:2].tolist() == [0.0, 1.0]


def test_a_sitl_log_replays_exactly_through_the_same_model(tmp_path):
    path = tmp_path / "run.csv"
    log = SignalLog(path, COLUMNS)
    for row in _sitl_rows():
        log.write(row)
    log.close()
    seg = load_log(path)
    # the true state is preferred for replay; the estimate stays available
    assert np.allclose(seg["north"], seg["true_north"]) and np.allclose(seg["est_north"], seg["true_north"] + 0.5)
    assert np.array_equal(seg["throttle_cmd"], seg["throttle_actual_pct"])
    assert np.array_equal(seg["steering_angle"], seg["steering_actual_deg"])
    scores = replay_segment(seg, THESIS_MODEL)
    assert scores["rms_u"] < 1e-9 and scores["rms_r"] < 1e-7 and scores["final_position_error_m"] < 1e-6


def test_logging_markers_become_labelled_intervals(tmp_path):
    path = tmp_path / "run.csv"
    with SignalLog(path, COLUMNS) as log:
        for row in _sitl_rows(15.0):
            log.write(row)
    seg = read_signal_log(path)
    intervals = marker_intervals(seg.t, seg["logging_marker"])
    assert [v for v, _, _ in intervals] == [0, 1]
    assert intervals[0][1] == pytest.approx(5.0) and intervals[0][2] == pytest.approx(11.95)
    assert intervals[1][1] == pytest.approx(12.0) and intervals[1][2] == pytest.approx(15.0)


def test_write_never_blocks_when_the_writer_is_stalled_and_counts_the_drops(tmp_path):
    fifo = tmp_path / "stalled"
    os.mkfifo(fifo)                     # the writer thread blocks opening it until a reader comes
    log = SignalLog(fifo, ["t"], queue_rows=8)
    t0 = time.perf_counter()
    for k in range(2000):
        log.write([k * 0.02])
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.5                 # 2000 writes, none waited for the disk
    assert log.dropped == 2000 - 8
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_text()))
    reader.start()
    log.close()
    reader.join(5)
    assert received[0].splitlines()[2:] == [repr(k * 0.02) for k in range(8)]


def test_a_full_disk_is_reported_not_fatal():
    warnings: list[str] = []
    log = SignalLog("/dev/full", ["t", "x"], on_error=warnings.append)
    for k in range(50):
        log.write([k * 0.02, 1.0])
        time.sleep(0.001)
    log.close()
    assert log.error is not None and "No space left" in log.error
    assert warnings == [log.error]       # reported once
    assert log.dropped > 0 and log.rows_written + log.dropped == 50


def test_an_unwritable_path_is_reported_and_every_row_dropped(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    warnings: list[str] = []
    log = SignalLog(blocker / "sub" / "log.csv", ["t"], on_error=warnings.append)
    log.write([0.0])
    log.close()
    assert log.error and len(warnings) == 1 and log.rows_written == 0


def test_bad_rows_and_columns_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="duplicate"):
        SignalLog(tmp_path / "a.csv", ["t", "t"])
    with pytest.raises(ValueError, match="at least one"):
        SignalLog(tmp_path / "a.csv", [])
    with SignalLog(tmp_path / "b.csv", ["t", "x"]) as log:
        with pytest.raises(ValueError, match="unknown signal-log column"):
            log.write({"t": 0.0, "y": 1.0})
        with pytest.raises(ValueError, match="1 values, the log has 2"):
            log.write([0.0])


def test_a_row_cut_short_by_a_power_cut_is_dropped_but_a_malformed_row_is_an_error(tmp_path):
    path = tmp_path / "cut.csv"
    path.write_text(f"{MAGIC}\nt,x\n0.0,1\n0.05,2\n0.1,")
    assert read_signal_log(path)["x"].tolist() == [1.0, 2.0]
    path.write_text(f"{MAGIC}\nt,x\n0.0,1\n0.05\n")
    with pytest.raises(ValueError, match=r"cut.csv:4: 1 fields, expected 2"):
        read_signal_log(path)
    path.write_text("t,x\n0,1\n")
    with pytest.raises(ValueError, match="not a MARV signal log"):
        read_signal_log(path)
