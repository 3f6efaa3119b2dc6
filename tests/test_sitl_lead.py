"""``marv sitl --lead``: the lead sails inside the lockstep SITL, the boat follows it in FOLLOW, and the run
report, the signal log and ``marv plot`` carry how well it followed; a seed gives the same run."""

from __future__ import annotations

import argparse
import json
import subprocess

import numpy as np
import pytest

from marv_autopilot.app.sitl_runner import Sitl, SitlError, SitlOptions
from marv_autopilot.commands import plot as plot_cmd
from marv_autopilot.files.runs import SIGNAL_LOG
from marv_autopilot.files.signals import read_signal_log
from marv_autopilot.tools.plots import lead_track, track
from tests.support import REPO, marv_command

STRAIGHT = str(REPO / "missions" / "lead" / "straight.waypoints")


@pytest.mark.slow
def test_a_lockstep_follow_run_reports_its_follow_figures_logs_them_and_plots_both_tracks(tmp_path):
    report_path = tmp_path / "report.json"
    result = subprocess.run([*marv_command(), "sitl", "--lead", STRAIGHT, "--lead-speed", "6", "--speedup", "0",
                             "--duration", "60", "--mavlink", "none", "--report", str(report_path),
                             "--log", str(tmp_path / "logs")], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "mode FOLLOW" in result.stderr and "armed" in result.stderr
    report = json.loads(report_path.read_text())
    assert report["failure"] is None
    assert report["follow_time_s"] > 50.0                       # in FOLLOW from 2 s, armed a second later
    assert report["follow_sep_min_m"] >= 10.0                   # MARV_FOLL_SEP
    assert 0.0 < report["follow_err_rms_m"] < 30.0
    assert report["follow_age_mean_s"] == pytest.approx(0.2 + 0.1, abs=0.03)   # latency + half a 5 Hz period
    assert report["lead_packets_sent"] > 300 and report["lead_packets_lost"] == 0

    log = next((tmp_path / "logs").glob(f"*/{SIGNAL_LOG}"))
    segment = read_signal_log(log)
    moving = np.isfinite(segment["foll_true_along"])
    assert moving.sum() > 2500 and np.nanmin(segment["foll_true_sep"]) >= 10.0
    assert np.nanmax(segment["true_lead_north"]) > 250.0        # the lead sailed north ...
    assert np.nanmax(segment["north"]) > 200.0                   # ... and the boat after it

    parser = argparse.ArgumentParser()
    plot_cmd.add_arguments(parser)
    assert plot_cmd.run(parser.parse_args([str(log), "--out", str(tmp_path / "png")])) == 0
    assert {"path.png", "follow.png"} <= {p.name for p in (tmp_path / "png").glob("*.png")}
    lead = lead_track(segment, track(segment))
    assert lead is not None and np.nanmax(lead[0]) == pytest.approx(np.nanmax(segment["true_lead_north"]))


@pytest.mark.slow
def test_a_seed_gives_the_same_follow_run_with_a_lossy_noisy_radio():
    def run(seed: int) -> dict:
        sitl = Sitl(SitlOptions(lead=STRAIGHT, lead_speed=5.0, lead_loss=0.2, lead_noise=1.0, lead_latency=0.3,
                                speedup=0, duration=25, auto=True, mavlink=[], seed=seed))
        try:
            report = sitl.run()
        finally:
            sitl.close()
        return {k: v for k, v in report.items() if k.startswith(("follow", "lead"))}

    first = run(3)
    assert first["lead_packets_lost"] > 0 and first["follow_time_s"] > 20.0
    assert run(3) == first
    assert run(4) != first


def test_a_lead_mission_that_cannot_be_sailed_is_refused_before_the_run(tmp_path):
    with pytest.raises(SitlError, match="--lead"):
        Sitl(SitlOptions(lead=str(tmp_path / "nowhere.plan"), speedup=0, mavlink=[]))
    with pytest.raises(SitlError, match="latency"):
        Sitl(SitlOptions(lead=STRAIGHT, lead_latency=-1.0, speedup=0, mavlink=[]))


def test_follow_is_asked_for_again_until_the_first_report_has_come_over_a_slow_radio():
    sitl = Sitl(SitlOptions(lead=STRAIGHT, lead_rate=0.2, lead_latency=5.0, speedup=0, duration=8, auto=True,
                            mavlink=[]))
    try:
        report = sitl.run()
    finally:
        sitl.close()
    assert report["failure"] is None
    assert 0.5 < report["follow_time_s"] < 3.0    # FOLLOW once the first fix arrived at 5.01 s, then armed


@pytest.mark.slow
def test_when_the_lead_stops_short_the_boat_stops_behind_it_never_inside_the_minimum_separation():
    sitl = Sitl(SitlOptions(lead=str(REPO / "missions" / "lead" / "stop_and_go.waypoints"), lead_speed=6.0,
                            speedup=0, duration=110, auto=True, mavlink=[], model_file=str(REPO / "params" /
                                                                                         "marv_fitted.yaml"),
                            params={"FOLL_OFS_TYPE": 1, "FOLL_OFS_X": -12.0}))   # 12 m astern: inside 1.5 x SEP
    closest_stopped = []
    try:
        while not sitl.done():
            sitl.step()
            lead = sitl.lead.publisher.state()
            if lead.u < 0.3 and lead.t > 30.0:        # the lead at rest at its first stop (500 m)
                closest_stopped.append(sitl.lead.scorer.last[2])
        report = sitl.report()
    finally:
        sitl.close()
    assert closest_stopped, "the lead never stopped"
    assert report["follow_sep_min_m"] >= sitl.params["MARV_FOLL_SEP"]
    assert min(closest_stopped) < 2.0 * sitl.params["MARV_FOLL_SEP"]   # it did close up behind the lead
