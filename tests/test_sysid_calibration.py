"""A day's calibration (``marv sysid --calibrate``), a fit that never trades one run for another,
and the model every command reports it used."""

from __future__ import annotations

import argparse
import json

import pytest

from marv_autopilot import cli
from marv_autopilot.commands import sysid as sysid_cmd
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.files.modelfile import load_model, model_identity, save_model
from marv_autopilot.files.segments import load_segment
from sitl.trial_replay import replay_segment

from tests.support import SEA_TRIALS

SHIPPED = "params/marv_fitted.yaml"
HEADING, ZCOURSE = SEA_TRIALS / "dev_0720_heading_test_auto.csv", SEA_TRIALS / "dev_0720_zcourse_auto.csv"
"""2021-07-20 in the order driven: the heading test (34 s) and then the Z course (114 s)."""


def _sysid(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    sysid_cmd.add_arguments(parser)
    return sysid_cmd.run(parser.parse_args([*argv, "--no-progress"]))


def test_a_calibration_from_the_first_minute_of_a_day_predicts_the_rest_of_it(tmp_path, capsys) -> None:
    """On the shipped hull, the first 60 s of 2021-07-20 (the heading test and 26 s of the Z course)
    move the thrust scale; the Z course's remaining 88 s, never seen by the calibration, then
    replays at 0.98 m/s RMS in surge instead of 2.20 (yaw rate 5.4 deg/s, base 5.1)."""
    day = tmp_path / "day.yaml"
    assert _sysid(["--calibrate", "--model", SHIPPED, str(HEADING), str(ZCOURSE), "--span", "60",
                   "--max-evals", "40", "--out", str(day)]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.startswith("dev_0720_zcourse_auto")]
    assert [r[1] for r in rows] == ["fit", "check"]              # its first 26 s calibrate, the rest is held out
    calibrated, base = load_model(day), load_model(SHIPPED)
    changed = {n for n in base.to_dict() if getattr(calibrated, n) != getattr(base, n)}
    assert "k_ft" in changed
    assert changed <= {"k_ft", "F_k", "F_ss", "X_u_lin", "N_r_lin"}     # and the design constants that follow it
    rest = load_segment(ZCOURSE).window(26.0, None)
    before, after = replay_segment(rest, base), replay_segment(rest, calibrated)
    assert after["rms_u"] < 0.6 * before["rms_u"]
    assert after["rms_r"] < 1.15 * before["rms_r"]
    assert float(rows[1][2]) == pytest.approx(after["rms_u"], abs=1e-3)
    identity = model_identity(day)
    assert identity["calibrated"] and identity["base"] == SHIPPED and len(identity["sha256"]) == 12

    assert cli.main(["estimate", str(HEADING), "--end", "15", "--model", str(day), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == identity
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    sitl = Sitl(SitlOptions(speedup=0, duration=1.0, model_file=str(day)))
    try:
        report = sitl.run()
        assert sitl.model == calibrated and sitl.vessel.model == calibrated
        assert report["model"] == identity and report["plant_model"] == identity
        assert "calibrated on top of" in sitl.describe()
    finally:
        sitl.close()


def test_a_calibration_needs_a_base_hull_and_forward_driving(tmp_path, capsys) -> None:
    out = tmp_path / "day.yaml"
    assert _sysid(["--calibrate", str(HEADING), "--out", str(out)]) == 2
    assert "--calibrate needs --model HULL" in capsys.readouterr().err
    reverse = str(SEA_TRIALS / "dev_2022_reverse.csv")             # 2022-08-30 began backing up
    assert _sysid(["--calibrate", "--model", SHIPPED, reverse, "--span", "60", "--out", str(out)]) == 2
    assert "cannot be calibrated from reversing" in capsys.readouterr().err
    assert _sysid([str(HEADING), "--span", "60", "--out", str(out)]) == 2
    assert "--span S needs --calibrate" in capsys.readouterr().err
    assert not out.exists()


def test_the_span_is_the_first_seconds_of_driving_across_the_logs_in_order() -> None:
    heading, zcourse = load_segment(HEADING), load_segment(ZCOURSE)
    used, rest = sysid_cmd.split_span([heading, zcourse], 60.0)
    assert [s.name for s in used] == [heading.name, zcourse.name] and [s.name for s in rest] == [zcourse.name]
    assert used[1].t[-1] == pytest.approx(60.0 - heading.t[-1], abs=0.05)
    assert used[1].t[-1] + rest[0].t[-1] == pytest.approx(zcourse.t[-1], abs=0.06)
    used, rest = sysid_cmd.split_span([heading, zcourse], 30.0)
    assert len(used) == 1 and used[0].t[-1] == pytest.approx(30.0)
    assert [s.name for s in rest] == [zcourse.name]           # the heading test's last 4 s: too short to score
    with pytest.raises(ValueError, match="nothing to calibrate on"):
        sysid_cmd.split_span([heading], 5.0)


@pytest.mark.slow
def test_each_run_counts_the_same_and_a_run_the_fit_cannot_help_is_named(tmp_path, capsys) -> None:
    """Fitted on 2021-07-20 alone, the thrust scale that makes the Z course plane (it held 7 m/s on
    30-35 %) makes the heading test (3.4 m/s on 30 %) worse than the thesis model. Weighted by
    sample, the 114 s Z course outvotes the 34 s heading test; weighted by run, the heading test
    is not traded away, and the fit says which run of which day it could not fit. (The raw fits,
    ``--acceptance none``: the default moves no law that makes a run worse.)"""
    thesis = replay_segment(load_segment(HEADING), THESIS_MODEL)["rms_u"]
    scores = {}
    for weighting in ("samples", "runs"):
        out = tmp_path / f"{weighting}.yaml"
        assert _sysid([str(HEADING), str(ZCOURSE), "--fit", "k_ft", "--weighting", weighting, "--max-evals", "30",
                       "--acceptance", "none", "--out", str(out)]) == 0
        scores[weighting] = replay_segment(load_segment(HEADING), load_model(out))["rms_u"], capsys.readouterr().err
    assert scores["samples"][0] > 1.1 * thesis
    assert scores["runs"][0] < scores["samples"][0]
    assert scores["runs"][0] < 1.03 * thesis
    named = [line for line in scores["samples"][1].splitlines()
             if "warning: 2021-07-20 dev_0720_heading_test_auto" in line]
    assert named and "surge" in named[0] and "cannot fit this run together with the others" in named[0]


def test_replay_and_estimate_report_the_model_they_used(tmp_path, capsys) -> None:
    path = tmp_path / "other.yaml"
    save_model(THESIS_MODEL.with_(k_ft=0.5), path)
    assert cli.main(["replay", str(HEADING), "--end", "10", "--model", str(path), "--json"]) == 0
    reported = json.loads(capsys.readouterr().out)["model"]
    assert reported == {"path": str(path), "name": "other.yaml", "sha256": model_identity(path)["sha256"],
                        "calibrated": False}
    assert cli.main(["replay", str(HEADING), "--end", "10"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "model: thesis (built-in)"
    assert cli.main(["estimate", str(HEADING), "--end", "10", "--model", str(path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == f"model: {path} (sha256 {reported['sha256']}, not calibrated)"
    save_model(THESIS_MODEL.with_(k_ft=0.51), path)
    assert model_identity(path)["sha256"] != reported["sha256"]       # same name, other numbers


def test_a_calibration_on_a_day_the_hull_never_drove_is_never_worse_than_the_thesis(tmp_path, capsys) -> None:
    """2022-08-30, a year after the trials the shipped hull was fitted on (only its reverse bucket saw
    that day, backing up): calibrated on the first minute of the throttle steps, the rest of the day
    (their last 135 s and the reverse-lever run) is never worse than the thesis in surge or yaw rate."""
    steps, reverse = SEA_TRIALS / "dev_2022_throttle_steps_reverse.csv", SEA_TRIALS / "dev_2022_reverse.csv"
    day = tmp_path / "day.yaml"
    assert _sysid(["--calibrate", "--model", SHIPPED, str(steps), str(reverse), "--span", "60",
                   "--max-evals", "30", "--out", str(day)]) == 0
    capsys.readouterr()
    rest = [load_segment(steps).window(60.0, None), load_segment(reverse)]
    for seg in rest:
        thesis, calibrated = replay_segment(seg, THESIS_MODEL), replay_segment(seg, load_model(day))
        assert calibrated["rms_u"] <= thesis["rms_u"] and calibrated["rms_r"] <= thesis["rms_r"], seg.name
