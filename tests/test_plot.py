"""``marv plot``: thesis-style PNGs of a run, headless, from any log the project reads."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from marv_autopilot.commands import plot as plot_cmd
from marv_autopilot.core.mission.items import change_speed, home_item, waypoint
from marv_autopilot.files.mission_plan import MissionPlan
from marv_autopilot.files.missions import save_mission
from marv_autopilot.files.signals import SignalLog
from marv_autopilot.tools.plots import waypoints_from_mission

from tests.support import BAGS, SEA_TRIALS as _SEA

SEA_TRIALS = str(_SEA)
REF = (57.6667, 11.8333)
PNG = b"\x89PNG\r\n\x1a\n"
ALL = ["path.png", "speed.png", "heading.png", "throttle.png", "steering.png"]


def _plot(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    plot_cmd.add_arguments(parser)
    return plot_cmd.run(parser.parse_args(argv))


def _pngs(folder) -> list[str]:
    names = sorted(p.name for p in folder.glob("*.png"))
    for name in names:
        data = (folder / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, name
    return names


def _mission(path) -> None:
    """Two 6 m waypoints, 100 m north then 100 m north-east of the reference, at 5 m/s."""
    lat_per_m = 1.0 / 111_300.0
    lon_per_m = lat_per_m / np.cos(np.radians(REF[0]))
    items = [home_item(*REF), change_speed(1, 5.0),
             waypoint(2, REF[0] + 100 * lat_per_m, REF[1], radius=6.0),
             waypoint(3, REF[0] + 100 * lat_per_m, REF[1] + 100 * lon_per_m, radius=8.0)]
    save_mission(MissionPlan(home=(*REF, 0.0), items=items), path)


@pytest.mark.slow
def test_a_signal_log_with_a_mission_gives_all_five_figures(tmp_path, capsys) -> None:
    log_path = tmp_path / "run.csv"
    cols = ["t", "north", "east", "psi", "u", "u_ref", "psi_ref", "throttle_cmd_pct", "throttle_actual_pct",
            "steering_cmd_deg", "steering_actual_deg", "logging_marker"]
    with SignalLog(log_path, cols) as log:
        for k in range(600):
            t = k * 0.05
            log.write([t, 5.0 * t if t < 20 else 100.0, 0.0 if t < 20 else 5.0 * (t - 20), 0.0 if t < 20 else 1.57,
                       5.0, 5.0, 0.0 if t < 20 else 1.57, 40.0, 38.0, 0.0 if t < 20 else -10.0, 0.0 if t < 20 else -9.0,
                       -1 if t < 5 else 0])
    mission = tmp_path / "course.waypoints"
    _mission(mission)
    assert _plot([str(log_path), "--out", str(tmp_path / "fig"), "--mission", str(mission)]) == 0
    assert _pngs(tmp_path / "fig") == sorted(ALL)
    assert len(capsys.readouterr().out.splitlines()) == 5


def test_mission_waypoints_are_placed_in_local_ned_about_the_reference(tmp_path) -> None:
    from marv_autopilot.files.missions import load_mission

    mission = tmp_path / "course.waypoints"
    _mission(mission)
    wps = waypoints_from_mission(load_mission(mission), REF)
    assert [(round(w.north), round(w.east), w.radius, w.speed) for w in wps] == [(100, 0, 6.0, 5.0),
                                                                                (100, 100, 8.0, 5.0)]


@pytest.mark.slow
@pytest.mark.parametrize("source", [f"{SEA_TRIALS}/dev_0923_vastervik_sok_auto.csv",
                                    str(BAGS / "marv_2021_07_20_zcourse_auto")], ids=["csv", "bag"])
def test_a_sea_trial_csv_or_a_bag_plots_what_it_carries(tmp_path, source: str) -> None:
    assert _plot([source, "--out", str(tmp_path), "--start", "10", "--end", "60"]) == 0
    assert _pngs(tmp_path) == sorted(ALL)


def test_a_log_with_only_some_signals_plots_only_those(tmp_path) -> None:
    log_path = tmp_path / "thr.csv"
    with SignalLog(log_path, ["t", "throttle_cmd_pct"]) as log:
        for k in range(100):
            log.write([k * 0.05, float(k % 40)])
    assert _plot([str(log_path), "--out", str(tmp_path / "fig")]) == 0
    assert _pngs(tmp_path / "fig") == ["throttle.png"]


def test_bad_input_is_an_error_not_a_traceback(tmp_path, capsys) -> None:
    assert _plot([str(tmp_path / "missing.csv"), "--out", str(tmp_path)]) == 2
    assert "no such segment or log" in capsys.readouterr().err
    empty = tmp_path / "nothing.csv"
    with SignalLog(empty, ["t", "mode"]) as log:
        log.write([0.0, "HOLD"])
    assert _plot([str(empty), "--out", str(tmp_path / "fig")]) == 2
    assert "nothing to plot" in capsys.readouterr().err
    bad_mission = tmp_path / "bad.waypoints"
    bad_mission.write_text("QGC WPL 110\n0\t1\t0\t16\tx\n")
    assert _plot([f"{SEA_TRIALS}/dev_0623_accel_coast_1.csv", "--out", str(tmp_path), "--mission",
                  str(bad_mission)]) == 2
    assert "bad.waypoints" in capsys.readouterr().err
