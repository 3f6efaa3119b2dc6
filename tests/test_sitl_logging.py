"""`--log DIR`: a run leaves a standard .tlog, a python-can CAN log and the signal log behind."""

import argparse

import can
import pytest
from pymavlink import mavutil

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.commands import plot as plot_cmd
from marv_autopilot.files.signals import read_signal_log

pytestmark = pytest.mark.slow


@pytest.mark.timeout(120)
def test_a_sitl_run_logs_mavlink_can_and_signals_in_readable_standard_formats(tmp_path):
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=20, log_dir=str(tmp_path),
                            mavlink=["udpout:127.0.0.1:14596"]))
    try:
        report = sitl.run()
    finally:
        sitl.close()
    run = sitl.log_dir                                  # the run's own folder inside --log DIR
    assert run.parent == tmp_path and report["log_dir"] == str(run) and report["log_errors"] == []
    tlog = mavutil.mavlink_connection(str(run / "mavlink.tlog"))
    kinds = set()
    while (msg := tlog.recv_match()) is not None:
        kinds.add(msg.get_type())
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "SYS_STATUS", "MISSION_CURRENT"} <= kinds
    frame_ids = {msg.arbitration_id for msg in can.LogReader(str(run / "can.log"))}
    assert {33, 1281, 673, 1284, 1285} <= frame_ids       # commands, heartbeats, scenario state
    signals = read_signal_log(run / "signals.csv")
    assert len(signals.t) == pytest.approx(20 * 50, abs=2)
    assert signals["armed"][-1] == 1 and signals["mode"][-1] == 10      # armed in AUTO by the end
    assert abs(signals["est_north"][-1] - signals["north"][-1]) < 3.0     # estimate beside the true state


@pytest.mark.timeout(120)
def test_marv_plot_draws_the_thesis_figures_from_a_sitl_log(tmp_path):
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=15, log_dir=str(tmp_path / "log")))
    try:
        sitl.run()
    finally:
        sitl.close()
    parser = argparse.ArgumentParser()
    plot_cmd.add_arguments(parser)
    args = parser.parse_args([str(tmp_path / "log"), "--out", str(tmp_path / "png"),   # DIR: its newest run
                              "--mission", "missions/thesis_course.plan"])
    assert plot_cmd.run(args) == 0
    assert len(list((tmp_path / "png").glob("*.png"))) >= 4
