"""System identification: least squares on restarted open-loop replays recovers the model."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from marv_autopilot.commands import sysid as sysid_cmd
from marv_autopilot.core.model import THESIS_MODEL, VesselModel
from marv_autopilot.files.modelfile import load_model, save_model
from marv_autopilot.files.segments import Segment, load_segment
from marv_autopilot.tools import sysid
from sitl.trial_replay import prepare_inputs, replay_segment, simulate

from tests.support import BAGS, SEA_TRIALS as _SEA

SEA_TRIALS = str(_SEA)
FITTED = "params/marv_fitted.yaml"
FIT_RUNS = ("dev_0623_accel_coast_1", "dev_0623_accel_coast_3", "dev_0623_turning_circles",
            "dev_0720_heading_test_auto", "dev_0720_zcourse_auto", "dev_0923_vastervik_sok_auto")
"""What the shipped hull was fitted on (README, "Fit, check, fly")."""
BUCKET_RUN = "dev_2022_reverse"
"""What the shipped reverse bucket was fitted on, the hull held; every other dev segment is held out."""
DAYS = ("2021-06-23", "2021-07-20", "2021-09-23")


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


@pytest.mark.slow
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


def test_a_drag_that_falls_with_speed_is_unphysical_except_over_the_planing_hump() -> None:
    """A cubic with d2 < 0 and d3 ~ 0 turns down above ~12 m/s: the simulated boat would run away
    at full throttle. A hump is allowed to fall off (that is what planing is), but past it the
    resistance must grow again."""
    turning_down = THESIS_MODEL.with_(d1=278.0, d2=-11.8, d3=0.0)
    assert turning_down.surge_drag(20.0) < turning_down.surge_drag(12.0)
    assert any("grows by less" in p for p in sysid.physical_problems(turning_down))
    hump = THESIS_MODEL.with_(x_hump=600.0, u_hump=4.0, w_hump=1.2)
    assert hump.surge_drag(5.5) < hump.surge_drag(4.0)
    assert sysid.physical_problems(hump) == []
    sagging_plane = THESIS_MODEL.with_(d1=150.0, d2=-30.0, d3=1.0)   # cubic slope < 0 at 10 m/s
    assert any("grows by less" in p for p in sysid.physical_problems(sagging_plane))


def test_the_turning_hull_slips_outward_and_the_integrated_law_is_the_models() -> None:
    """With the centripetal term a starboard turn (r > 0) gives a sideslip to port (v < 0), as
    every logged turn does; with both coupling terms at 0 the thesis's decoupled hull is kept."""
    from sitl.dynamics import VesselSim

    coupled = THESIS_MODEL.with_(y_ur=500.0, n_uv=300.0)
    assert coupled.coriolis(4.0, -0.5, 0.4) == pytest.approx((0.0, 800.0, -600.0))
    assert THESIS_MODEL.coriolis(4.0, -0.5, 0.4) == (0.0, 0.0, 0.0)
    slips = {}
    for name, model in (("thesis", THESIS_MODEL), ("coupled", coupled)):
        sim = VesselSim(model, nu=(4.0, 0.0, 0.0))
        for _ in range(1500):
            sim.step(40.0, -12.0)                  # nozzle to starboard
        slips[name] = sim.nu
    assert slips["coupled"][2] > 0.1 and slips["coupled"][1] < -0.2
    assert slips["thesis"][1] > 0.0                # the thesis hull slips inward: only the jet pushes it sideways
    u, v, r = slips["coupled"]
    sim = VesselSim(coupled, nu=(u, v, r))
    sim.step(40.0, -12.0)
    vdot = sim.nu_dot[1]
    side = coupled.tau(40.0, math.radians(-12.0), u)[1]
    _, y_coupling, _ = coupled.coriolis(u, v, r)
    assert vdot * coupled.m_v == pytest.approx(side - coupled.sway_damping(v) - y_coupling, abs=2.0)


def _day_model(day: str) -> VesselModel:
    return load_model(FITTED.replace(".yaml", f".{day}.yaml"))


def test_the_shipped_fit_and_its_day_models_are_physical_and_share_one_hull() -> None:
    mean = load_model(FITTED)
    assert sysid.physical_problems(mean) == []
    for day in DAYS:
        model = _day_model(day)
        assert sysid.physical_problems(model) == []
        for name in sysid.DEFAULT_FIT:          # only the day's calibration differs from the mean
            if name not in ("k_ft", "steering_bias_deg"):
                assert getattr(model, name) == getattr(mean, name)
    u = np.linspace(0.5, 25.0, 200)
    drag = np.array([mean.surge_drag(x) for x in u])
    assert np.all(np.diff(drag[u > mean.u_hump + 2 * mean.w_hump]) > 0)   # grows again past the hump


@pytest.mark.slow
def test_the_shipped_fit_beats_the_thesis_on_every_run_it_saw() -> None:
    """Yaw rate on all six, surge on all but the heading test: on 2021-07-20 30 % throttle held
    3.4 m/s there and planed at 7 m/s in the Z course, and one hull is wrong on one of them."""
    for name in FIT_RUNS:
        seg = load_segment(f"{SEA_TRIALS}/{name}.csv")
        thesis = replay_segment(seg, THESIS_MODEL)
        fitted = replay_segment(seg, _day_model(sysid.day_of(seg["unix_time"])))
        assert fitted["rms_r"] < 0.8 * thesis["rms_r"], name
        if name != "dev_0720_heading_test_auto":
            assert fitted["rms_u"] < 0.85 * thesis["rms_u"], name


@pytest.mark.slow
def test_the_shipped_fit_halves_both_errors_on_the_held_out_fast_turns() -> None:
    """The issue's criterion on the shipped split, scored as ``marv replay --model`` scores it with
    the day's model: the only turns above 6 m/s in the set (7-9 m/s, both directions), never seen by
    the fit, cut from 2.28 to 0.39 m/s RMS in surge and from 9.8 to 4.8 deg/s in yaw rate."""
    seg = load_segment(f"{SEA_TRIALS}/dev_0623_turning_fast.csv")
    thesis = replay_segment(seg, THESIS_MODEL)
    fitted = replay_segment(seg, _day_model("2021-06-23"))
    assert fitted["rms_u"] <= 0.5 * thesis["rms_u"]
    assert fitted["rms_r"] <= 0.5 * thesis["rms_r"]
    mean = replay_segment(seg, load_model(FITTED))     # without the day's calibration: -67 %, -48 %
    assert mean["rms_u"] <= 0.5 * thesis["rms_u"] and mean["rms_r"] <= 0.55 * thesis["rms_r"]


@pytest.mark.slow
def test_the_shipped_bucket_halves_both_errors_on_the_held_out_braking_steps() -> None:
    """The 2022 throttle steps, each ended by full reverse-lever braking, on a day the hull never
    saw and scored with the day-free model: from 2.18 to 0.73 m/s RMS in surge, 9.9 to 4.1 deg/s."""
    seg = load_segment(f"{SEA_TRIALS}/dev_2022_throttle_steps_reverse.csv")
    thesis = replay_segment(seg, THESIS_MODEL)
    fitted = replay_segment(seg, load_model(FITTED))
    without_bucket = replay_segment(seg, load_model(FITTED).with_(k_rev=0.0))
    assert fitted["rms_u"] <= 0.5 * thesis["rms_u"] and fitted["rms_r"] <= 0.5 * thesis["rms_r"]
    assert without_bucket["rms_u"] > 0.8 * thesis["rms_u"]          # the braking is what was missing


def _sysid(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    sysid_cmd.add_arguments(parser)
    return sysid_cmd.run(parser.parse_args(argv))


@pytest.mark.slow
def test_marv_sysid_fits_writes_a_model_file_and_prints_the_table(tmp_path, capsys) -> None:
    out = tmp_path / "fit.yaml"
    code = _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--fit", "k_ft,steering_bias_deg",
                   "--window", "6", "--max-evals", "25", "--thesis-compare", "--no-progress",
                   "--check", f"{SEA_TRIALS}/dev_0623_accel_coast_1.csv"])
    text = capsys.readouterr().out
    assert code == 0
    model = load_model(out)
    assert model.k_ft != THESIS_MODEL.k_ft and model.d1 == THESIS_MODEL.d1
    rows = {line.split()[0]: line.split() for line in text.splitlines() if line.startswith("dev_")}
    assert rows["dev_0623_accel_coast_3"][1] == "fit" and rows["dev_0623_accel_coast_1"][1] == "check"
    fit_row = rows["dev_0623_accel_coast_3"]
    assert float(fit_row[2]) == pytest.approx(replay_segment(load_segment(f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv"),
                                                             model)["rms_u"], abs=1e-3)
    assert float(fit_row[4]) == pytest.approx(0.462, abs=0.01)          # the thesis column


@pytest.mark.slow
def test_marv_sysid_fits_the_bucket_by_default_only_from_runs_that_use_it(tmp_path, capsys) -> None:
    hull = tmp_path / "hull.yaml"
    save_model(load_model(FITTED).with_(k_rev=0.0), hull)
    for run, fitted in (("dev_2022_reverse", True), ("dev_0623_accel_coast_1", False)):
        out = tmp_path / f"{run}.yaml"
        assert _sysid([f"{SEA_TRIALS}/{run}.csv", "--model", str(hull), "--out", str(out),
                       "--max-evals", "1", "--acceptance", "none", "--no-progress"]) == 0
        fitting = capsys.readouterr().err.splitlines()[0]
        assert ("k_rev" in fitting) is fitted and "d1" in fitting
        assert (load_model(out).k_rev > 0.0) is fitted       # the fit starts the bucket inside its bounds


@pytest.mark.slow
def test_marv_sysid_reads_a_bag_window(tmp_path, capsys) -> None:
    out = tmp_path / "bag.yaml"
    assert _sysid([str(BAGS / "marv_2021_07_20_zcourse_auto"), "--start", "20", "--end", "40",
                   "--out", str(out), "--fit", "steering_bias_deg", "--window", "10", "--max-evals", "10",
                   "--no-progress"]) == 0
    assert math.isfinite(load_model(out).steering_bias_deg)
    assert "marv_2021_07_20_zcourse_auto" in capsys.readouterr().out


def test_marv_sysid_refuses_bad_input_clearly(tmp_path, capsys) -> None:
    out = tmp_path / "x.yaml"
    assert _sysid([str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert "no such segment or log" in capsys.readouterr().err
    assert _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--fit", "warp"]) == 2
    assert "not a model parameter" in capsys.readouterr().err
    assert _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--fit", "k_ft",
                   "--per-day", "n_u"]) == 2
    assert "--per-day n_u: not among the fitted parameters" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u\n0,abc\n")
    assert _sysid([str(bad), "--out", str(out)]) == 2
    assert "is not a number" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--window", "nan"])


def test_marv_sysid_fits_the_projects_own_signal_log(tmp_path, capsys) -> None:
    from marv_autopilot.files.signals import SignalLog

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
    assert load_model(out).k_ft == pytest.approx(0.3, rel=0.01)
    assert "signals" in capsys.readouterr().out


def test_the_open_loop_residuals_are_the_replay_scores() -> None:
    """The default objective is the criterion itself: the whole run from its logged start."""
    seg = load_segment(f"{SEA_TRIALS}/dev_0720_heading_test_auto.csv")
    inputs = prepare_inputs(seg)
    window = sysid.whole_run("run", inputs.state, inputs.first)
    model = THESIS_MODEL.with_(n_u=100.0)
    e = sysid._weighted_errors(model, window, lambda m, w: simulate(inputs, m, w.start, w.stop))
    n = len(window.reference) - 1              # the replay also counts the start, where the error is 0
    scores = replay_segment(seg, model)
    assert math.sqrt(np.sum(e[:n] ** 2) / (n + 1)) * sysid.SIGMA_U == pytest.approx(scores["rms_u"], rel=1e-9)
    assert (math.degrees(math.sqrt(np.sum(e[2 * n:] ** 2) / (n + 1)) * sysid.SIGMA_R)
            == pytest.approx(scores["rms_r"], rel=1e-9))
    gap = inputs.state.copy()
    gap[100:120] = np.nan                      # a gap is not scored, the run goes on through it
    w = sysid.whole_run("run", gap, inputs.first)
    e_gap = sysid._weighted_errors(model, w, lambda m, w: simulate(inputs, m, w.start, w.stop))
    assert np.count_nonzero(e_gap[:n] == 0.0) >= 20 and np.isfinite(e_gap).all()
    with pytest.raises(ValueError, match="complete logged state"):
        sysid.whole_run("run", gap, 105)


@pytest.mark.slow
def test_per_day_parameters_get_one_value_per_day_and_the_hull_is_shared() -> None:
    truth = {"d1": THESIS_MODEL.with_(k_ft=0.33, n_u=120.0), "d2": THESIS_MODEL.with_(k_ft=0.45, n_u=120.0)}
    data = {"d1": _synthetic("dev_0623_accel_coast_3", truth["d1"], None),
            "d2": _synthetic("dev_0623_turning_circles", truth["d2"], 40.0)}
    prepared = {day: prepare_inputs(s) for day, s in data.items()}
    windows = [sysid.whole_run(day, p.state, p.first, group=day) for day, p in prepared.items()]
    result = sysid.fit_model(THESIS_MODEL, windows, lambda m, w: simulate(prepared[w.source], m, w.start, w.stop),
                             ["k_ft", "n_u"], per_group=["k_ft"])
    assert set(result.groups) == {"d1", "d2"} and result.per_group == ("k_ft",)
    assert result.groups["d1"].k_ft == pytest.approx(0.33, rel=0.01)
    assert result.groups["d2"].k_ft == pytest.approx(0.45, rel=0.01)
    assert result.groups["d1"].n_u == result.groups["d2"].n_u == pytest.approx(120.0, rel=0.03)
    assert 0.33 < result.model.k_ft < 0.45                 # the one value that fits both days best
    with pytest.raises(ValueError, match="among the fitted"):
        sysid.fit_model(THESIS_MODEL, windows, lambda m, w: w.reference, ["n_u"], per_group=["k_ft"])


def test_the_planing_hump_holds_two_speeds_on_one_throttle() -> None:
    """What the 2021-07-20 runs show: 30 % holds 3.3 m/s from below, yet the boat stays on the
    plane at 7 m/s on the same throttle once over the hump."""
    from sitl.dynamics import VesselSim

    hull = THESIS_MODEL.with_(x_hump=800.0, u_hump=4.0, w_hump=1.2, d1=100.0, d2=-5.0, d3=0.3)
    assert THESIS_MODEL.with_(x_hump=450.0).surge_drag(4.0) == pytest.approx(THESIS_MODEL.surge_drag(4.0) + 450.0)
    assert hull.surge_drag(-5.0) == -hull.surge_drag(5.0) and hull.surge_drag(0.0) == 0.0
    speeds = []
    for u0 in (2.0, 8.0):
        sim = VesselSim(hull, nu=(u0, 0.0, 0.0))
        for _ in range(3000):
            sim.step(32.0, 0.0)
        speeds.append(sim.nu[0])
        u = sim.nu[0]                          # at rest in surge: the integrated law is the model's
        assert hull.thrust(32.0, u) - hull.surge_drag(u) == pytest.approx(0.0, abs=1.0)
    assert speeds[0] < 4.0 < 6.0 < speeds[1]


@pytest.mark.slow
def test_marv_sysid_writes_one_model_per_day_with_per_day_parameters(tmp_path, capsys) -> None:
    out = tmp_path / "fit.yaml"
    assert _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", f"{SEA_TRIALS}/dev_0720_heading_test_auto.csv",
                   "--out", str(out), "--fit", "k_ft,n_u", "--per-day", "k_ft", "--max-evals", "20",
                   "--acceptance", "none", "--no-progress"]) == 0
    text = capsys.readouterr().out
    days = {d: load_model(tmp_path / f"fit.{d}.yaml") for d in ("2021-06-23", "2021-07-20")}
    assert days["2021-06-23"].k_ft != days["2021-07-20"].k_ft
    assert days["2021-06-23"].n_u == days["2021-07-20"].n_u == load_model(out).n_u
    assert "2021-07-20: k_ft" in text
    row = next(line.split() for line in text.splitlines() if line.startswith("dev_0720_heading_test_auto"))
    seg = load_segment(f"{SEA_TRIALS}/dev_0720_heading_test_auto.csv")
    assert float(row[2]) == pytest.approx(replay_segment(seg, days["2021-07-20"])["rms_u"], abs=1e-3)


def test_a_hump_without_a_width_is_refused_clearly() -> None:
    from sitl.dynamics import VesselSim

    with pytest.raises(ValueError, match="w_hump"):
        VesselModel.from_dict({"x_hump": 300.0, "w_hump": 0.0})
    with pytest.raises(ValueError, match="w_hump"):
        VesselSim(THESIS_MODEL.with_(x_hump=300.0, w_hump=0.0))
    assert any("w_hump" in p for p in sysid.physical_problems(THESIS_MODEL.with_(w_hump=9.0)))


def test_max_evals_bounds_every_evaluation_the_jacobians_and_the_day_free_refit_included() -> None:
    truth = THESIS_MODEL.with_(k_ft=0.33, n_u=120.0)
    windows, sim = _windows([_synthetic("dev_0623_accel_coast_3", truth, 40.0),
                             _synthetic("dev_0623_turning_circles", truth, 20.0)], 10.0)
    calls = []
    result = sysid.fit_model(THESIS_MODEL, windows, sim, ["k_ft", "n_u", "x_rr", "steering_bias_deg"],
                             max_nfev=12, progress=calls.append)
    assert result.nfev == 12 and calls == list(range(1, 13))     # SciPy alone would spend 5 per step
    assert "limit of 12 evaluations" in result.status
    assert result.cost < result.cost_start                       # the best point evaluated is kept
    days = [sysid.Window(w.source, w.start, w.stop, w.reference, group=w.source) for w in windows]
    calls.clear()
    result = sysid.fit_model(THESIS_MODEL, days, sim, ["k_ft", "n_u"], max_nfev=10, per_group=["k_ft"],
                             progress=calls.append)
    assert result.nfev == len(calls) <= 10 and calls == list(range(1, result.nfev + 1))
    assert len(result.groups) == 2


def test_marv_sysid_shows_its_evaluations_against_the_limit(tmp_path, capsys) -> None:
    out = tmp_path / "fit.yaml"
    assert _sysid([f"{SEA_TRIALS}/dev_0623_accel_coast_3.csv", "--out", str(out), "--fit", "k_ft,steering_bias_deg",
                   "--window", "6", "--max-evals", "7"]) == 0
    captured = capsys.readouterr()
    assert "eval 7/7" in captured.err and "after 7 evaluations" in captured.out
    assert f"wrote {out}" in captured.out


@pytest.mark.slow
def test_ctrl_c_in_marv_sysid_says_nothing_was_written(tmp_path) -> None:
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "fit.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "marv_autopilot.cli", "sysid",
                             f"{SEA_TRIALS}/dev_0623_turning_circles.csv", "--out", str(out), "--max-evals", "400"],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline().startswith("fitting ")
        time.sleep(2.0)                                         # into the fit
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and not out.exists()
    assert f"of at most 400 evaluations; nothing written ({out} untouched)" in stderr
    assert "Traceback" not in stderr
