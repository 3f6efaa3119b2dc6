"""System identification: least squares on restarted open-loop replays recovers the model."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from marv_autopilot import sysid
from marv_autopilot.app import sysid_cmd
from marv_autopilot.io.segments import Segment, load_segment
from marv_autopilot.model import THESIS_MODEL, VesselModel
from sitl.replay import prepare_inputs, replay_segment, simulate

SEA_TRIALS = "/work/shared/data/sea-trials"
FITTED = "params/marv_fitted.yaml"
HELD_OUT = ("dev_0720_zcourse_auto", "dev_0720_heading_test_auto")


def _synthetic(name: str, truth: VesselModel, end: float) -> Segment:
    """A real run's inputs driving a known model: what the hull would have logged."""
    real = load_segment(f"{SEA_TRIALS}/{name}.csv").window(None, end)
    inputs = prepare_inputs(real)
    states = simulate(inputs, truth, inputs.first, len(real.t))
    cols = {"t": real.t[inputs.first:], "throttle_cmd": real["throttle_cmd"][inputs.first:],
            "steering_angle": real["steering_angle"][inputs.first:]}
    for k, c in enumerate(("north", "east", "yaw", "u", "v", "r")):
        cols[c] = states[:, k]
    return Segment(f"synthetic_{name}", cols)


def _windows(segments: list[Segment], length_s: float) -> tuple[list[sysid.Window], sysid.Simulator]:
    prepared = {s.name: prepare_inputs(s) for s in segments}
    windows = [w for s in segments for w in sysid.make_windows(s.name, prepared[s.name].state, 0.05, length_s)]
    return windows, lambda model, w: simulate(prepared[w.source], model, w.start, w.stop)


def test_the_fit_recovers_known_parameters_from_their_simulated_response() -> None:
    truth = THESIS_MODEL.with_(k_ft=0.33, steering_bias_deg=2.5, n_u=120.0, x_rr=900.0)
    data = [_synthetic("dev_0623_accel_coast_3", truth, None), _synthetic("dev_0623_turning_circles", truth, 45.0)]
    windows, sim = _windows(data, 10.0)
    calls = []
    result = sysid.fit_model(THESIS_MODEL, windows, sim, ["k_ft", "steering_bias_deg", "n_u", "x_rr"],
                             progress=calls.append)
    assert result.cost < 1e-6 < result.cost_start
    assert result.model.k_ft == pytest.approx(0.33, rel=0.01)
    assert result.model.steering_bias_deg == pytest.approx(2.5, abs=0.05)
    assert result.model.n_u == pytest.approx(120.0, rel=0.03)
    assert result.model.x_rr == pytest.approx(900.0, rel=0.03)
    assert calls == list(range(1, result.nfev + 1))
    assert result.model.d1 == THESIS_MODEL.d1    # what is not fitted is kept


def test_the_controller_design_constants_follow_the_fitted_laws() -> None:
    same = sysid.with_design_constants(THESIS_MODEL, THESIS_MODEL)
    for name in ("X_u_lin", "N_r_lin", "F_k", "F_ss"):
        assert getattr(same, name) == pytest.approx(getattr(THESIS_MODEL, name))
    stiffer = sysid.with_design_constants(THESIS_MODEL.with_(n_u=100.0, k_ft=0.78, k_yaw=2.0), THESIS_MODEL)
    assert stiffer.N_r_lin < THESIS_MODEL.N_r_lin            # more yaw damping at u_ss
    assert stiffer.F_k == pytest.approx(2 * THESIS_MODEL.F_k)  # twice the jet
    assert stiffer.F_ss == pytest.approx(2 * THESIS_MODEL.F_ss)
    assert stiffer.X_u_lin == pytest.approx(THESIS_MODEL.X_u_lin)


def test_windows_restart_after_gaps_and_drop_short_remainders() -> None:
    state = np.zeros((400, 6))
    state[150:155] = np.nan                        # a 0.25 s gap
    windows = sysid.make_windows("run", state, 0.05, length_s=5.0, min_length_s=2.0)
    assert [(w.start, w.stop) for w in windows] == [(0, 101), (101, 150), (155, 256), (256, 357), (357, 400)]
    assert all(np.isfinite(w.reference).all() for w in windows)
    assert sysid.make_windows("run", state[:30], 0.05, length_s=5.0, min_length_s=2.0) == []
    with pytest.raises(ValueError, match=r"\(n, 6\)"):
        sysid.make_windows("run", np.zeros((10, 3)), 0.05)


def test_parameters_are_checked_and_kept_physical() -> None:
    with pytest.raises(ValueError, match="not a model parameter"):
        sysid.check_names(["d1", "warp_factor"])
    with pytest.raises(ValueError, match="not fittable"):
        sysid.check_names(["m"])
    assert sysid.physical_problems(THESIS_MODEL) == []
    negative_drag = THESIS_MODEL.with_(d1=10.0, d2=-40.0)
    assert sysid.drag_penalty(negative_drag).max() > 0
    assert any("surge drag" in p for p in sysid.physical_problems(negative_drag))
    assert any("k_ft" in p for p in sysid.physical_problems(THESIS_MODEL.with_(k_ft=3.0)))


def test_the_shipped_fitted_model_is_within_design_accuracy_on_the_thesis_course() -> None:
    fitted = VesselModel.load(FITTED)
    assert sysid.physical_problems(fitted) == []
    seg = load_segment(f"{SEA_TRIALS}/dev_0923_vastervik_sok_auto.csv")     # one of the fit runs
    scores = replay_segment(seg, fitted)
    assert scores["rms_u"] <= 0.5 and scores["rms_r"] <= 4.0


def test_the_shipped_fitted_model_beats_the_thesis_model_on_held_out_runs() -> None:
    """Held out: the two 2021-07-20 autonomous runs. On that day the boat ran ~40 % faster per
    throttle % than on the fit days (7 m/s at 34 % against 5 m/s in Vastervik), which no one
    model reproduces, so its surge error is only bounded; yaw rate must improve on both."""
    fitted = VesselModel.load(FITTED)
    scores = {}
    for name in HELD_OUT:
        seg = load_segment(f"{SEA_TRIALS}/{name}.csv")
        scores[name] = replay_segment(seg, THESIS_MODEL), replay_segment(seg, fitted)
    for thesis, new in scores.values():
        assert new["rms_r"] < 0.95 * thesis["rms_r"]
    thesis, new = scores["dev_0720_heading_test_auto"]
    assert new["rms_u"] <= 0.55 * thesis["rms_u"]
    thesis, new = scores["dev_0720_zcourse_auto"]
    assert new["rms_u"] <= 1.25 * thesis["rms_u"] and new["rms_r"] <= 0.8 * thesis["rms_r"]


def _sysid(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    sysid_cmd.add_arguments(parser)
    return sysid_cmd.run(parser.parse_args(argv))


def test_marv_sysid_fits_writes_a_model_file_and_prints_the_table(tmp_path, capsys) -> None:
    out = tmp_path / "fit.yaml"
    code = _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--fit", "k_ft,steering_bias_deg",
                   "--window", "6", "--max-evals", "25", "--thesis-compare", "--no-progress",
                   "--check", f"{SEA_TRIALS}/dev_0623_accel_coast_1.csv"])
    text = capsys.readouterr().out
    assert code == 0
    model = VesselModel.load(out)
    assert model.k_ft != THESIS_MODEL.k_ft and model.d1 == THESIS_MODEL.d1
    rows = {line.split()[0]: line.split() for line in text.splitlines() if line.startswith("dev_")}
    assert rows["dev_0623_accel_coast_3"][1] == "fit" and rows["dev_0623_accel_coast_1"][1] == "check"
    fit_row = rows["dev_0623_accel_coast_3"]
    assert float(fit_row[2]) == pytest.approx(replay_segment(load_segment(f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv"),
                                                             model)["rms_u"], abs=1e-3)
    assert float(fit_row[4]) == pytest.approx(0.462, abs=0.01)          # the thesis column


def test_marv_sysid_reads_a_bag_window(tmp_path, capsys) -> None:
    out = tmp_path / "bag.yaml"
    assert _sysid(["/work/shared/data/ros2-bags/marv_2021_07_20_zcourse_auto", "--start", "20", "--end", "40",
                   "--out", str(out), "--fit", "steering_bias_deg", "--window", "10", "--max-evals", "10",
                   "--no-progress"]) == 0
    assert math.isfinite(VesselModel.load(out).steering_bias_deg)
    assert "marv_2021_07_20_zcourse_auto" in capsys.readouterr().out


def test_marv_sysid_refuses_bad_input_clearly(tmp_path, capsys) -> None:
    out = tmp_path / "x.yaml"
    assert _sysid([str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert "no such segment or log" in capsys.readouterr().err
    assert _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--fit", "warp"]) == 2
    assert "not a model parameter" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u\n0,abc\n")
    assert _sysid([str(bad), "--out", str(out)]) == 2
    assert "is not a number" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--window", "nan"])


def test_marv_sysid_fits_the_projects_own_signal_log(tmp_path, capsys) -> None:
    from marv_autopilot.logs.signals import SignalLog

    truth = THESIS_MODEL.with_(k_ft=0.3)
    seg = _synthetic("dev_0623_accel_coast_1", truth, None)
    log_path = tmp_path / "signals.csv"
    names = ["t", "true_north", "true_east", "true_psi", "true_u", "true_v", "true_r",
             "throttle_actual_pct", "steering_actual_deg"]
    sources = ["t", "north", "east", "yaw", "u", "v", "r", "throttle_cmd", "steering_angle"]
    with SignalLog(log_path, names) as log:
        for k in range(len(seg.t)):
            log.write([float(seg[c][k]) for c in sources])
    out = tmp_path / "fit.yaml"
    assert _sysid([str(log_path), "--out", str(out), "--fit", "k_ft", "--window", "5", "--no-progress"]) == 0
    assert VesselModel.load(out).k_ft == pytest.approx(0.3, rel=0.01)
    assert "signals" in capsys.readouterr().out
