"""`marv` as a well-kept command-line tool: a version, help for everything, errors that name
what is at fault, reasons for every figure it cannot give, and no stray warnings on the way out."""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
from importlib.metadata import version

import pytest

from marv_autopilot import __version__, cli
from marv_autopilot.app.sitl_runner import Sitl, SitlOptions


def marv_process(*argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "marv_autopilot.cli", *argv], capture_output=True, text=True,
                          timeout=timeout)


def test_marv_version_prints_the_installed_version(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"marv {version('marv-autopilot')}"
    assert cli.version() in (version("marv-autopilot"), __version__)


def _undocumented(parser: argparse.ArgumentParser, path: str) -> list[str]:
    missing = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            for name, sub in action.choices.items():
                if not helps.get(name) or not sub.description:
                    missing.append(f"{path} {name}")
                missing += _undocumented(sub, f"{path} {name}")
        elif not action.help:
            missing.append(f"{path} {'/'.join(action.option_strings) or action.dest}")
    return missing


def test_every_subcommand_sub_action_and_argument_has_help():
    assert _undocumented(cli.build_parser(load=list(cli.SUBCOMMANDS)), "marv") == []


@pytest.mark.slow
def test_an_endpoint_in_use_is_named_and_nothing_is_left_open():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        url = f"udpin:127.0.0.1:{taken.getsockname()[1]}"
        proc = marv_process("sitl", "--speedup", "0", "--duration", "1", "--mavlink", url)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"marv sitl: --mavlink: {url}: Address already in use"
    assert "not properly shut down" not in proc.stderr and "Traceback" not in proc.stderr


@pytest.fixture(scope="module")
def sitl_signal_log(tmp_path_factory):
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=40, log_dir=str(tmp_path_factory.mktemp("log"))))
    try:
        sitl.run()
    finally:
        sitl.close()
    return sitl.log_dir / "signals.csv"


@pytest.mark.slow
def test_estimate_says_why_each_figure_is_not_available(sitl_signal_log, capsys):
    assert cli.main(["estimate", str(sitl_signal_log)]) == 0
    out = capsys.readouterr().out
    assert "GNSS outage: none requested, so no drift figures" in out
    assert ("n/a (fallback tracking, heading rms, max published speed): the log has no INS velocity "
            "(vel_n, vel_e)") in out
    assert cli.main(["estimate", str(sitl_signal_log), "--gnss-outage", "10:15"]) == 0
    out = capsys.readouterr().out
    assert "drift at 30 s, 1-sigma at 30 s): the outage lasts only 15 s" in out
    assert cli.main(["estimate", str(sitl_signal_log), "--gnss-outage", "32:20", "--json"]) == 0
    why = json.loads(capsys.readouterr().out)["why_na"]
    assert why["drift_at_10s_m"] == "the log ends 8.0 s into the outage"
    assert why["drift_at_30s_m"] == "the outage lasts only 20 s"
    assert all(why.get(key) for key in ("position_rms_m", "max_speed_mps", "drift_end_m"))
