"""``marv sysid`` moves a group of laws only as far as every training day, held out, allows: part of the way
(``--acceptance shrink``, the default) or all or nothing (``--acceptance by-day``)."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import yaml

from marv_autopilot.commands import sysid as sysid_cmd
from marv_autopilot.core.model import THESIS_MODEL, VesselModel
from marv_autopilot.files.modelfile import load_model
from marv_autopilot.files.segments import load_segment
from marv_autopilot.tools import sysid, sysid_checks
from marv_autopilot.tools.sysid_accept import GROUPS, STEPS, Unstable, blend, fit_by_day, fit_shrunk, group_of
from sitl.trial_replay import prepare_inputs, simulate

from tests.support import SEA_TRIALS

STEERED = "dev_0623_turning_circles"
"""A run with both throttle and nozzle moving, cut into one stretch per synthetic day."""


def _days(truths: dict[str, VesselModel], length_s: float = 15.0) -> tuple[list[sysid.Window], sysid.Simulator]:
    """One stretch of the real run's inputs per day, with what that day's boat (``truths``) logged."""
    inputs = prepare_inputs(load_segment(SEA_TRIALS / f"{STEERED}.csv"))
    n = round(length_s / inputs.ts)
    windows = []
    for k, (day, truth) in enumerate(truths.items()):
        start = inputs.first + k * n
        logged = simulate(inputs, truth, start, start + n)
        windows.append(sysid.Window(f"{STEERED}@{day}", start, start + n, logged, group=day))
    return windows, lambda model, w: simulate(inputs, model, w.start, w.stop)


def test_every_fittable_parameter_belongs_to_one_group_judged_on_its_axis() -> None:
    assert {n for g in GROUPS for n in g.names} == set(sysid.BOUNDS)
    assert sum(len(g.names) for g in GROUPS) == len(sysid.BOUNDS)
    assert group_of("k_ft").axes == ("u",) and group_of("steering_bias_deg").axes == ("r",)


def test_a_group_that_makes_a_held_out_day_worse_stays_at_the_start_and_is_named() -> None:
    """Three days share a thrust scale of 0.33; two ran straight at +2.5 deg of nozzle, the third
    (a knocked sensor, say) at -3 deg. Fitted without any one day, the straight-running angle
    makes that day worse in yaw rate than the thesis's 0: the yaw laws stay at the thesis, each
    day's refusal is named, and the thrust scale, which every day agrees on, is fitted."""
    common = THESIS_MODEL.with_(k_ft=0.33)
    windows, sim = _days({"day-a": common.with_(steering_bias_deg=2.5), "day-b": common.with_(steering_bias_deg=2.5),
                          "day-c": common.with_(steering_bias_deg=-3.0)})
    calls = []
    fit = fit_by_day(THESIS_MODEL, windows, sim, ["k_ft", "steering_bias_deg"], max_nfev=30, progress=calls.append)
    assert fit.accepted == ("surge",) and fit.untested == ()
    assert fit.result.model.steering_bias_deg == THESIS_MODEL.steering_bias_deg
    assert fit.result.model.k_ft == pytest.approx(0.33, rel=0.02)
    assert [(r.group, r.day, r.axis) for r in fit.refusals] == [("yaw and sway", d, "r")
                                                               for d in ("day-a", "day-b", "day-c")]
    assert all(r.after > 1.01 * r.before for r in fit.refusals)
    assert calls == list(range(1, fit.nfev + 1))        # the held-out days' fits are counted too


def test_a_wrong_surge_is_refused_before_the_yaw_it_drags_along() -> None:
    """One day's boat was much faster on the same throttle (k_ft 0.60 against 0.33): fitted without
    it, or with it, the thrust scale is wrong on some day, and so is the speed the yaw moment rides
    on. The surge laws are refused first; the yaw laws are judged again with the surge at the start."""
    common = THESIS_MODEL.with_(steering_bias_deg=2.5)
    windows, sim = _days({"day-a": common.with_(k_ft=0.33), "day-b": common.with_(k_ft=0.33),
                          "day-c": common.with_(k_ft=0.60)})
    fit = fit_by_day(THESIS_MODEL, windows, sim, ["k_ft", "steering_bias_deg"], max_nfev=30)
    groups = [r.group for r in fit.refusals]
    assert groups[0] == "surge" and "surge" not in fit.accepted
    assert ("surge", "day-c") in {(r.group, r.day) for r in fit.refusals}
    assert groups == sorted(groups, key=lambda g: g != "surge")     # every surge refusal comes first
    assert fit.result.model.k_ft == THESIS_MODEL.k_ft


def test_laws_every_held_out_day_agrees_on_are_all_fitted() -> None:
    truth = THESIS_MODEL.with_(k_ft=0.33, steering_bias_deg=2.5)
    windows, sim = _days({"day-a": truth, "day-b": truth})
    fit = fit_by_day(THESIS_MODEL, windows, sim, ["k_ft", "steering_bias_deg"], max_nfev=24)
    assert fit.refusals == () and set(fit.accepted) == {"surge", "yaw and sway"}
    assert fit.result.model.k_ft == pytest.approx(0.33, rel=0.02)
    assert fit.result.model.steering_bias_deg == pytest.approx(2.5, abs=0.1)


def test_a_bucket_only_one_day_uses_is_fitted_but_reported_untested() -> None:
    truth = THESIS_MODEL.with_(k_ft=0.33)
    windows, sim = _days({"day-a": truth, "day-b": truth}, length_s=8.0)
    reversing = {windows[0].source}
    fit = fit_by_day(THESIS_MODEL, windows, sim, ["k_ft", *sysid.REVERSE_FIT], max_nfev=12, reversing=reversing)
    assert "reverse bucket" in fit.accepted and fit.untested == ("reverse bucket",)


def test_a_single_day_cannot_judge_anything() -> None:
    windows, sim = _days({"day-a": THESIS_MODEL.with_(k_ft=0.33)}, length_s=8.0)
    fit = fit_by_day(THESIS_MODEL, windows, sim, ["k_ft"], max_nfev=6)
    assert fit.refusals == () and fit.untested == ("surge",) and fit.nfev == fit.result.nfev


def _sysid(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    sysid_cmd.add_arguments(parser)
    return sysid_cmd.run(parser.parse_args([*argv, "--no-progress"]))


def test_marv_sysid_says_which_day_refused_which_laws_and_keeps_them_at_the_start(tmp_path, capsys) -> None:
    """A coast-down of 2021-06-23 and the heading test of 2021-07-20: fitted on both, the thrust
    scale trades the coast-down away (0.46 -> 0.63 m/s); fitted without 2021-07-20, the straight
    angle makes the heading test worse in yaw rate. Nothing is moved, and the file says why."""
    logs = [str(SEA_TRIALS / "dev_0623_accel_coast_3.csv"), str(SEA_TRIALS / "dev_0720_heading_test_auto.csv")]
    out = tmp_path / "fit.yaml"
    assert _sysid([*logs, "--fit", "k_ft,steering_bias_deg", "--max-evals", "12", "--acceptance", "by-day",
                   "--out", str(out)]) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if "laws refused by" in line]
    assert any("surge laws refused by 2021-06-23: fitted on every day they make dev_0623_accel_coast_3 worse "
               "in surge (0.46 -> 0.63 m/s rms, traded for the others)" in w for w in warnings)
    assert any("yaw and sway laws refused by 2021-07-20: fitted without that day" in w for w in warnings)
    assert "kept at the starting model: surge, yaw and sway" in captured.out
    fitted = load_model(out)
    assert fitted.k_ft == THESIS_MODEL.k_ft and fitted.steering_bias_deg == THESIS_MODEL.steering_bias_deg
    about = yaml.safe_load(out.read_text())["about"]["fit"]
    assert about["acceptance"] == "by-day" and len(about["refused"]) == 2

    assert _sysid([*logs, "--fit", "k_ft,steering_bias_deg", "--max-evals", "12", "--acceptance", "none",
                   "--out", str(out)]) == 0
    assert "refused" not in capsys.readouterr().err
    assert load_model(out).k_ft != THESIS_MODEL.k_ft            # the raw fit: every parameter at once


FOLD_0623_YAW = THESIS_MODEL.with_(n0=1.14, n1=286.4, n_u=220.6, k_mr=1.04, y0=76.3, y1=1.21, y_ur=11.8, n_uv=196.5)
"""The yaw and sway laws that 2021-07-20, 2021-09-23 and 2022-08-30 accepted, fitted without 2021-06-23
(``--max-evals 150``): almost no yaw damping at low speed beside a Munk moment."""


def test_the_thesis_hull_runs_straight_at_every_speed_it_reaches() -> None:
    assert sysid_checks.top_speed(THESIS_MODEL) == pytest.approx(16.3, abs=0.1)
    assert sysid_checks.unstable_speed(THESIS_MODEL) is None
    assert sysid_checks.directional_problem(THESIS_MODEL, THESIS_MODEL) is None


def test_the_sway_yaw_linearisation_is_that_of_the_model_s_own_laws() -> None:
    """About straight running at u: m_v v' = -y0 v - y_ur u r, I_r r' = -n_uv u v - (n0 + n_u u) r."""
    m, u = FOLD_0623_YAW, 9.0
    expected = [[-m.y0 / m.m_v, -m.y_ur * u / m.m_v], [-m.n_uv * u / m.I_r, -(m.n0 + m.n_u * u) / m.I_r]]
    assert sysid_checks.sway_yaw_matrix(m, u) == pytest.approx(np.array(expected), rel=1e-4, abs=1e-6)


def test_the_laws_a_fold_accepted_without_2021_06_23_turn_unstable_above_7_m_s() -> None:
    speed, top = sysid_checks.directional_problem(FOLD_0623_YAW, THESIS_MODEL)
    assert 7.0 <= speed <= 7.5 and top == pytest.approx(sysid_checks.top_speed(FOLD_0623_YAW))
    assert sysid_checks.unstable_speed(FOLD_0623_YAW, np.array([2.0, 5.0, 7.0])) is None   # all the days drove


def test_a_fit_written_without_the_acceptance_by_day_warns_of_the_speed_it_turns_unstable_at() -> None:
    warning = sysid_checks.directional_warning("2021-06-23", FOLD_0623_YAW, THESIS_MODEL)
    assert warning.startswith("2021-06-23: straight running unstable in sway and yaw from 7.")
    assert "(top speed " in warning and "--acceptance shrink, such laws are held back" in warning
    assert sysid_checks.directional_warning("mean", THESIS_MODEL, THESIS_MODEL) is None
    assert sysid_checks.directional_warning("mean", FOLD_0623_YAW, FOLD_0623_YAW) is None   # no worse than its start


def test_yaw_laws_every_day_agrees_on_but_unstable_above_their_speeds_are_refused_and_named() -> None:
    """Every day's boat has a Munk moment (n_uv 50) that, with its sway and yaw damping, makes straight
    running unstable from about 9 m/s; the days turned at under 5 m/s, so every held-out day accepts
    the fitted moment. The check of the model at every speed it reaches refuses it: the yaw and sway
    laws stay at the starting model's, and each refusal names the group and the speed."""
    base = THESIS_MODEL.with_(y0=100.0, y_ur=50.0, n_u=200.0)
    truth = base.with_(n_uv=50.0)
    assert 8.0 < sysid_checks.unstable_speed(truth) < sysid_checks.top_speed(truth)
    windows, sim = _days({"day-a": truth, "day-b": truth, "day-c": truth})
    fit = fit_by_day(base, windows, sim, ["n_uv"], max_nfev=12)
    assert fit.accepted == () and fit.result.model == base
    assert fit.refusals and all(isinstance(r, Unstable) and r.group == "yaw and sway" for r in fit.refusals)
    assert {r.day for r in fit.refusals} <= {"day-a", "day-b", "day-c"}
    assert all(sysid_checks.MIN_SPEED < r.speed < r.top for r in fit.refusals)
    assert "yaw and sway laws refused: fitted without day-" in fit.refusals[0].warning()
    assert "unstable in sway and yaw from" in fit.refusals[0].warning()


def _same_turns(truths: dict[str, VesselModel], length_s: float = 10.0) -> tuple[list[sysid.Window], sysid.Simulator]:
    """The same stretch of turns driven on each day, logged by that day's boat (``truths``)."""
    inputs = prepare_inputs(load_segment(SEA_TRIALS / f"{STEERED}.csv"))
    start, stop = inputs.first, inputs.first + round(length_s / inputs.ts)
    windows = [sysid.Window(f"turns@{day}", start, stop, simulate(inputs, truth, start, stop), group=day)
               for day, truth in truths.items()]
    return windows, lambda model, w: simulate(inputs, model, w.start, w.stop)


def test_the_default_fit_is_never_worse_than_the_start_on_a_day_it_never_saw() -> None:
    """Four days' boats share the hull and a straight-running angle of +2.5 deg, but two were light
    (thrust scale 0.30, 0.31) and two loaded (0.58, 0.60). Fitted on three of them, the raw fit's
    thrust scale lies between the days and makes the light day left out worse in surge. The default
    fit sees the training days disagree (each, held out, is made worse by the others' thrust scale):
    the surge stays at the thesis, the angle every day agrees on is fitted, and the day left out is
    no worse in surge and better in yaw rate."""
    common = THESIS_MODEL.with_(steering_bias_deg=2.5)
    windows, sim = _same_turns({"a": common.with_(k_ft=0.30), "b": common.with_(k_ft=0.60),
                                "c": common.with_(k_ft=0.31), "d": common.with_(k_ft=0.58)})
    train, left_out = [w for w in windows if w.group != "c"], [w for w in windows if w.group == "c"]
    fit = fit_shrunk(THESIS_MODEL, train, sim, ["k_ft", "steering_bias_deg"], max_nfev=12)

    def rms(model: VesselModel, data: list[sysid.Window]) -> np.ndarray:
        return np.array(list(sysid.run_rms(lambda w: model, data, sim).values()))

    thesis, shrunk, raw = (rms(m, left_out)[0] for m in (THESIS_MODEL, fit.result.model, fit.raw.model))
    assert raw[0] > 1.05 * thesis[0]                              # the raw fit trades the light day away
    assert fit.steps["surge"] == 0.0 and fit.result.model.k_ft == THESIS_MODEL.k_ft
    assert shrunk[0] <= 1.01 * thesis[0] and shrunk[1] < 0.5 * thesis[1]
    assert fit.steps["yaw and sway"] > 0.0 and fit.result.model.steering_bias_deg > 1.0
    assert np.all(rms(fit.result.model, train) <= 1.01 * rms(THESIS_MODEL, train))   # and no training day worse


def test_a_group_moves_a_share_of_the_way_and_the_fit_says_what_held_it_back() -> None:
    """One day's boat steers straight at +2.5 deg, the other's at -1 deg: fitted on both, an angle
    between them is traded for one of the days, so it moves only part of the way, and the warning
    names the run it would make worse and by how much."""
    windows, sim = _same_turns({"a": THESIS_MODEL.with_(steering_bias_deg=2.5),
                                "b": THESIS_MODEL.with_(steering_bias_deg=-1.0)}, length_s=8.0)
    fit = fit_shrunk(THESIS_MODEL, windows, sim, ["steering_bias_deg"], max_nfev=8)
    assert fit.steps["yaw and sway"] in STEPS and fit.steps["yaw and sway"] < 1.0
    assert fit.result.model == blend(THESIS_MODEL, fit.raw.model, fit.steps)
    assert fit.limits and fit.limits[0].group == "yaw and sway" and fit.limits[0].axis == "r"
    warning = fit.limits[0].warning()
    assert warning.startswith(f"yaw and sway laws moved {fit.steps['yaw and sway']:.0%} of the way")
    assert "a step further makes turns@" in warning and "worse in yaw rate" in warning


def test_marv_sysid_by_default_moves_each_group_only_as_far_as_no_run_gets_worse(tmp_path, capsys) -> None:
    """The coast-down of 2021-06-23 and the heading test of 2021-07-20 again: by default the thrust
    scale and the straight angle move part of the way, the written model is no worse than the thesis
    on either run, and the file and the warnings say how far each group moved and why no further."""
    logs = [str(SEA_TRIALS / "dev_0623_accel_coast_3.csv"), str(SEA_TRIALS / "dev_0720_heading_test_auto.csv")]
    out = tmp_path / "fit.yaml"
    assert _sysid([*logs, "--fit", "k_ft,steering_bias_deg", "--max-evals", "12", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    about = yaml.safe_load(out.read_text())["about"]["fit"]
    assert about["acceptance"] == "shrink" and set(about["steps"]) == {"surge", "yaw and sway"}
    assert about["worse_than_base"] == [] and "worse than the starting model" not in captured.err
    assert "moved from the starting model toward that fit: surge " in captured.out
    held_back = [g for g, step in about["steps"].items() if step < 1.0]
    assert len(about["limited"]) >= len(held_back)
    assert all(f"{g} laws moved" in captured.err for g in held_back)
