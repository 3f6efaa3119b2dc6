"""No work is lost to an output path: every `marv` output is checked before the work starts,
logs of one run never overwrite another's, a full disk under --log is reported and the run, its
summary and its report survive, and files follow the user's umask."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import can
import pytest

from marv_autopilot import cli
from marv_autopilot.app.outputs import OutputError, check_file, check_folder, run_folder
from marv_autopilot.files.runs import latest_run_folder, new_run_folder, signal_log_in
from marv_autopilot.files.signals import SignalLog, read_signal_log
from marv_autopilot.files.storage import atomic_write_text
from mavlink.tlog import TlogWriter
from tests.support import free_udp_port

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "thesis_course.plan"


@pytest.fixture(scope="module")
def signal_log(tmp_path_factory) -> Path:
    """A signal log of 20 s straight ahead at 3 m/s, for the commands that read one."""
    path = tmp_path_factory.mktemp("log") / "signals.csv"
    columns = ["t", "true_north", "true_east", "true_psi", "true_u", "true_v", "true_r",
               "throttle_actual_pct", "steering_actual_deg"]
    with SignalLog(path, columns) as log:
        for k in range(1000):
            log.write([k * 0.02, 3.0 * k * 0.02, 0.0, 0.0, 3.0, 0.0, 0.0, 20.0, 0.0])
    return path


@pytest.fixture(scope="module")
def campaign_spec(tmp_path_factory) -> Path:
    spec = tmp_path_factory.mktemp("spec") / "tiny.yaml"
    spec.write_text(f"missions: [{ROOT / 'missions' / 'trekant.plan'}]\nguidance: [los]\n"
                    "sea_states:\n  calm: {}\nseeds: 1\ntime_limit_s: 5\n")
    return spec


def marv(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# --- each command, each way an output path can be bad ------------------------------------

COMMANDS = {
    "sitl --report": lambda bad, log, spec: ["sitl", "--mavlink", "none", "--speedup", "0", "--duration", "1",
                                             "--report", bad / "report.json"],
    "sitl --log": lambda bad, log, spec: ["sitl", "--mavlink", "none", "--speedup", "0", "--duration", "1",
                                          "--log", bad],
    "run --log": lambda bad, log, spec: ["run", "--can-interface", "virtual", "--can-channel", "outputs-test",
                                         "--ins", "none", "--mavlink", "udpout:127.0.0.1:9", "--duration", "0.1",
                                         "--state-dir", bad.parent.parent / "state", "--log", bad],
    "sysid --out": lambda bad, log, spec: ["sysid", log, "--fit", "k_ft", "--max-evals", "2", "--no-progress",
                                           "--out", bad / "model.yaml"],
    "plot --out": lambda bad, log, spec: ["plot", log, "--out", bad],
    "campaign --out": lambda bad, log, spec: ["campaign", spec, "--workers", "1", "--out", bad],
    "mission convert": lambda bad, log, spec: ["mission", "convert", MISSION, bad / "course.waypoints"],
    "params write-defaults": lambda bad, log, spec: ["params", "write-defaults", bad / "defaults.parm"],
    "params markdown": lambda bad, log, spec: ["params", "markdown", bad / "parameters.md"],
}


def blocked_folder(tmp_path: Path, monkeypatch) -> Path:
    """A folder that cannot be created: its parent is a regular file."""
    (tmp_path / "a-file").write_text("not a folder\n")
    return tmp_path / "a-file" / "out"


def read_only_folder(tmp_path: Path, monkeypatch) -> Path:
    """A folder the user may not write to (the tests run as root, who ignores mode bits, so the
    permission the system would report is what is set here)."""
    folder = tmp_path / "read-only" / "out"
    folder.mkdir(parents=True)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == folder else real_access(p, mode, **kw))
    return folder


@pytest.mark.parametrize("bad_path", [blocked_folder, read_only_folder], ids=["parent-is-a-file", "read-only"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_bad_output_path_stops_the_command_before_any_work_with_one_line_naming_it(
        command, bad_path, tmp_path, monkeypatch, capsys, signal_log, campaign_spec):
    bad = bad_path(tmp_path, monkeypatch)
    code, out, err = marv(COMMANDS[command](bad, signal_log, campaign_spec), capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0], err
    assert "Traceback" not in err and out == ""        # no work done, nothing printed as done


def test_the_checks_name_the_path_and_the_reason(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match=r"--out .*/f/x: cannot create the folder: Not a directory"):
        check_folder(tmp_path / "f" / "x", "--out")
    with pytest.raises(OutputError, match=r"--report .*: is a folder"):
        check_file(tmp_path, "--report")
    assert check_file(tmp_path / "new" / "r.json", "--report").parent.is_dir()   # a missing folder is made
    assert list((tmp_path / "new").iterdir()) == []                              # and the probe is gone


# --- --log DIR: a folder per run --------------------------------------------------------

@pytest.mark.slow
def test_two_runs_into_the_same_log_folder_keep_both_and_readers_take_the_newest(tmp_path, capsys):
    reports = []
    for _ in range(2):
        code, _, err = marv(["sitl", "--mavlink", "none", "--speedup", "0", "--duration", "2", "--auto",
                             "--log", tmp_path, "--report", tmp_path / "report.json"], capsys)
        assert code == 0
        reports.append(json.loads((tmp_path / "report.json").read_text()))
        assert f"logging to {reports[-1]['log_dir']}" in err
    first, second = (Path(r["log_dir"]) for r in reports)
    assert first != second and first.parent == second.parent == tmp_path
    for run in (first, second):
        assert {p.name for p in run.iterdir()} == {"can.log", "mavlink.tlog", "signals.csv", "signals.bin"}
        assert len(read_signal_log(run / "signals.csv").t) == pytest.approx(2 * 50, abs=2)
    assert latest_run_folder(tmp_path) == second and signal_log_in(tmp_path) == second / "signals.csv"


def test_runs_started_in_the_same_second_get_numbered_folders(tmp_path):
    now = 1_798_105_865.0
    folders = [new_run_folder(tmp_path, now) for _ in range(3)]
    assert [f.name[-2:] for f in folders[1:]] == ["-2", "-3"] and folders[0].name[-2:] != "-2"
    assert latest_run_folder(tmp_path) == folders[2]
    assert run_folder(tmp_path) not in folders


@pytest.mark.slow
def test_marv_run_logs_into_a_run_folder_of_its_own(tmp_path, capsys):
    argv = ["run", "--can-interface", "virtual", "--can-channel", "outputs-boat", "--ins", "none",
            "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", "--duration", "0.3",
            "--state-dir", tmp_path / "state", "--log", tmp_path / "logs"]
    runs = []
    for _ in range(2):
        code, _, err = marv(argv, capsys)
        assert code == 0
        runs.append(next(line.split(" logs in ")[1] for line in err.splitlines() if " logs in " in line))
    assert runs[0] != runs[1]
    for run in map(Path, runs):
        assert run.parent == tmp_path / "logs" and (run / "signals.csv").is_file() and (run / "can.log").is_file()


# --- a full disk under --log ----------------------------------------------------------

def no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.slow
def test_a_full_disk_while_logging_is_reported_and_the_run_its_summary_and_report_survive(
        tmp_path, monkeypatch, capsys):
    # every log's writes fail as on a full disk: the signal log, the tlog and the CAN log
    monkeypatch.setattr(SignalLog, "_write_item", no_space)
    monkeypatch.setattr(TlogWriter, "_write_item", no_space)
    monkeypatch.setattr(can.CanutilsLogWriter, "on_message_received", no_space)
    report_path = tmp_path / "report.json"
    code, _, err = marv(["sitl", "--mission", MISSION, "--auto", "--speedup", "0", "--duration", "5",
                         "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", "--log", tmp_path / "logs",
                         "--report", report_path], capsys)
    assert code == 0 and "Traceback" not in err
    report = json.loads(report_path.read_text())
    assert report["sim_time_s"] == pytest.approx(5.0)                      # the run went on to the end
    assert "XTE RMS" in err                                                # its summary
    errors = report["log_errors"]
    assert len(errors) == 3 and all("No space left on device" in e for e in errors)
    assert {e.split()[0] for e in errors} == {"tlog", "signal", "CAN"}
    for e in errors:
        assert f"marv sitl: {e}" in err                                    # one line each


@pytest.mark.slow
def test_a_report_that_cannot_be_written_at_the_end_is_printed_instead(tmp_path, monkeypatch, capsys):
    import marv_autopilot.files.storage as storage

    def full_disk(path, text):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(storage, "atomic_write_text", full_disk)
    code, out, err = marv(["sitl", "--mavlink", "none", "--speedup", "0", "--duration", "1",
                           "--report", tmp_path / "r.json"], capsys)
    assert code == 1
    assert f"--report {tmp_path / 'r.json'}: No space left on device; the report follows on stdout" in err
    assert json.loads(out)["sim_time_s"] == pytest.approx(1.0)


# --- files follow the umask ---------------------------------------------------------------

@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield
    os.umask(old)


def test_written_files_follow_the_users_umask(tmp_path, capsys, umask_027):
    atomic_write_text(tmp_path / "a.txt", "x")
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o640
    code, _, _ = marv(["mission", "convert", MISSION, tmp_path / "course.waypoints"], capsys)
    assert code == 0 and (tmp_path / "course.waypoints").stat().st_mode & 0o777 == 0o640
    code, _, _ = marv(["params", "write-defaults", tmp_path / "defaults.parm"], capsys)
    assert code == 0 and (tmp_path / "defaults.parm").stat().st_mode & 0o777 == 0o640


def test_rewriting_a_file_keeps_its_mode(tmp_path):
    path = tmp_path / "shared.yaml"
    path.write_text("old\n")
    path.chmod(0o664)
    atomic_write_text(path, "new\n")
    assert path.read_text() == "new\n" and path.stat().st_mode & 0o777 == 0o664
