"""A SITL run's log fetched home by real clients, unmodified, over UDP: MAVProxy (`log list`/`log download`,
`ftp list`/`ftp get`, parameters over FTP) and MAVSDK (`log_files`, `ftp.list_directory`); DFReader reads
what they fetched with the run's signal-log numbers."""

from __future__ import annotations

import math
import threading
import time

import pytest
from pymavlink.DFReader import DFReader_binary

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.files.dataflash import SIGNAL_MESSAGES
from marv_autopilot.core.params import PARAMETERS
from tests.support.mavlink_harness import VehicleHarness
from tests.test_mavlink_mavproxy import MavProxy

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 10 s SITL run's folder inside its ``--log DIR``."""
    root = tmp_path_factory.mktemp("log")
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=10, log_dir=str(root), mavlink=[]))
    try:
        report = sitl.run()
    finally:
        sitl.close()
    assert report["log_errors"] == []
    return sitl.log_dir


def csv_columns(path) -> dict[str, list[float]]:
    lines = path.read_text().splitlines()[1:]
    header, cells = lines[0].split(","), [line.split(",") for line in lines[1:]]
    return {name: [float(row[j]) if row[j] else math.nan for row in cells] for j, name in enumerate(header)}


def assert_same_numbers_as_the_signal_log(bin_path, csv_path) -> None:
    """Every DataFlash field DFReader reads equals its signal-log column, row for row."""
    signals = csv_columns(csv_path)
    log = DFReader_binary(str(bin_path), zero_time_base=True)
    got: dict[str, list] = {}
    while (m := log.recv_msg()) is not None:
        got.setdefault(m.get_type(), []).append(m)
    assert len(signals["t"]) > 400
    assert len(got["PARM"]) >= len(PARAMETERS) and "Rover" in got["MSG"][0].Message
    assert log.flightmode == "AUTO"                              # the run ends in AUTO, by Rover's numbers
    for message in SIGNAL_MESSAGES:
        if all(math.isnan(v) for f in message.fields for v in signals[f.column]):
            assert message.name not in got   # SIML without a simulated lead: never written
            continue
        records = got[message.name]
        assert [r.TimeUS for r in records] == [round(t * 1e6) for t in signals["t"]]
        for f in message.fields:
            for a, r in zip(signals[f.column], records):
                b = float(getattr(r, f.label))
                assert a == b or (math.isnan(a) and math.isnan(b)), (message.name, f.label, a, b)


def test_mavproxy_lists_and_downloads_the_log_and_reads_parameters_and_files_over_ftp(run, tmp_path):
    bin_path = run / "signals.bin"
    size = bin_path.stat().st_size
    with VehicleHarness(tmp_path / "vehicle", log_root=run.parent) as harness:
        mp = MavProxy(harness.port, tmp_path, modules="param,ftp,log")
        try:
            mp.expect("online system 1")
            mp.expect(f"Received {len(harness.params)} parameters (ftp)")      # param.pck, not PARAM_VALUE
            mp.cmd("param fetch")
            mp.expect("Requested parameter list (ftp)")
            mp.expect(f"Received {len(harness.params)} parameters (ftp)")
            mp.cmd("param show WP_SPEED")
            assert f"{harness.params['WP_SPEED']:g}" in mp.expect("WP_SPEED")

            mp.cmd("log list")
            mp.expect(f"Log 1  numLogs 1 lastLog 1 size {size}")
            t0 = time.monotonic()
            mp.cmd(f"log download 1 {tmp_path / 'log1.bin'}")
            done = mp.expect("Finished downloading", timeout=60)
            print(f"log download of {size} bytes: {time.monotonic() - t0:.1f} s ({done})")
            assert (tmp_path / "log1.bin").read_bytes() == bin_path.read_bytes()

            mp.cmd(f"ftp list /logs/{run.name}")
            mp.expect(f"signals.bin\t{size}")
            mp.cmd(f"ftp get /logs/{run.name}/signals.bin {tmp_path / 'ftp.bin'}")
            mp.expect(f"Wrote {size} bytes", timeout=60)
            fetched = tmp_path / "ftp.bin"
            end = time.monotonic() + 10                 # MAVProxy lets go of (and flushes) the file just after
            while fetched.stat().st_size < size and time.monotonic() < end:
                time.sleep(0.05)
            assert fetched.read_bytes() == bin_path.read_bytes()
        finally:
            mp.close()
    assert_same_numbers_as_the_signal_log(tmp_path / "log1.bin", run / "signals.csv")


def test_mavsdk_log_files_fetches_the_log_and_ftp_lists_the_run(run, tmp_path):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.ftp import Ftp, FtpResult
    from mavsdk.plugins.log_files import LogFiles, LogFilesResult

    size = (run / "signals.bin").stat().st_size
    with VehicleHarness(tmp_path / "vehicle", log_root=run.parent) as harness:
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            mavsdk.add_any_connection(f"udpout://127.0.0.1:{harness.port}")
            system = mavsdk.first_autopilot(10.0)
            assert system is not None
            log_files, ftp = LogFiles(system), Ftp(system)
            entries = log_files.get_entries()
            assert [(e.id, e.size_bytes) for e in entries] == [(1, size)]

            finished, results = threading.Event(), []

            def progress(result, data, _user):
                results.append((result, data.progress))
                if result != LogFilesResult.NEXT:
                    finished.set()

            t0 = time.monotonic()
            log_files.download_log_file_async(entries[0], str(tmp_path / "mavsdk.bin"), progress)
            assert finished.wait(60), f"download never finished: {results[-3:]}"
            print(f"MAVSDK log download of {size} bytes: {time.monotonic() - t0:.1f} s")
            assert results[-1][0] == LogFilesResult.SUCCESS
            assert (tmp_path / "mavsdk.bin").read_bytes() == (run / "signals.bin").read_bytes()

            listing = ftp.list_directory(f"/logs/{run.name}")
            files = {e.name: e.size_bytes for e in listing.entries}
            assert files["signals.bin"] == size and "signals.csv" in files and "signing.json" not in files
            assert run.name in {e.name for e in ftp.list_directory("/logs").entries}

            remote = f"/logs/{run.name}/signals.csv"
            for use_burst in (True, False):                        # BurstReadFile, then ReadFile
                into = tmp_path / ("burst" if use_burst else "read")
                into.mkdir()
                ftp_done, ftp_results = threading.Event(), []

                def ftp_progress(result, data, _user, results=ftp_results, done=ftp_done):
                    results.append(result)
                    if result != FtpResult.NEXT:
                        done.set()

                ftp.download_async(remote, str(into), use_burst, ftp_progress)
                assert ftp_done.wait(60) and ftp_results[-1] == FtpResult.SUCCESS, ftp_results[-3:]
                assert (into / "signals.csv").read_bytes() == (run / "signals.csv").read_bytes()
            assert ftp.are_files_identical(str(tmp_path / "read" / "signals.csv"), remote)   # CalcFileCRC32
            (tmp_path / "changed.csv").write_bytes(b"x" + (run / "signals.csv").read_bytes()[1:])
            assert not ftp.are_files_identical(str(tmp_path / "changed.csv"), remote)
        finally:
            mavsdk.destroy()
    assert_same_numbers_as_the_signal_log(tmp_path / "mavsdk.bin", run / "signals.csv")
