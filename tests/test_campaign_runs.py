"""Campaigns for real: `marv campaign` on a LocalCluster, killed and resumed, and on a Dask cluster.

Every campaign here is the same small design (2 guidance laws x 2 sea states x 3 seeds on a
two-leg course), so each way of running it must give back the very same results table.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marv_autopilot.files.marv_course import parse_course_csv
from marv_autopilot.files.missions import save_mission
from marv_autopilot.tools.campaign.design import expand
from marv_autopilot.tools.campaign.execute import execute
from marv_autopilot.tools.campaign.results import encode, read_results
from marv_autopilot.tools.campaign.spec import load_spec

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
MARV = str(BIN / "marv")
DASK = str(BIN / "dask")
DESIGN = """
name: small
missions: [course.plan]
guidance: [pure_pursuit, los]
sea_states:
  calm: {}
  choppy:
    waves: {hs: 0.8, period: 3.5, from_deg: {uniform: [0, 360]}}
    wind: [6, 200]
seeds: 3
time_limit_s: 90
"""
VARYING = {"wall_time_s"}     # the one figure that may differ between two runs of the same run


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("campaign")
    save_mission(parse_course_csv("40,0,5,8\n40,35,5,8\n", (57.6667, 11.8333)), d / "course.plan")
    (d / "small.yaml").write_text(DESIGN)
    return d / "small.yaml"


def campaign(*args: str, **kw: object) -> subprocess.CompletedProcess:
    return subprocess.run([MARV, "campaign", *args], capture_output=True, text=True, timeout=240, **kw)


def by_id(rows: list[dict]) -> dict[str, dict]:
    return {r["run_id"]: {k: v for k, v in r.items() if k not in VARYING} for r in rows}


@pytest.fixture(scope="module")
def local_rows(spec_path: Path) -> list[dict]:
    out = spec_path.parent / "local"
    done = campaign(str(spec_path), "--out", str(out), "--workers", "2")
    assert done.returncode == 0, done.stderr[-3000:]
    return read_results(out)


def test_a_small_campaign_runs_the_whole_design_on_a_local_cluster(spec_path: Path, local_rows: list) -> None:
    expected = [r.run_id for r in expand(load_spec(spec_path))]
    assert len(expected) == 12
    assert sorted(r["run_id"] for r in local_rows) == sorted(expected)
    assert all(r["status"] == "ok" and r["completed"] == "true" for r in local_rows), local_rows
    assert {(r["guidance"], r["sea_state"]) for r in local_rows} == {
        (g, s) for g in ("pure_pursuit", "los") for s in ("calm", "choppy")}
    for r in local_rows:
        assert float(r["xte_rms_m"]) > 0 and len(json.loads(r["min_wp_distance_m"])) == 2
        assert r["command"].startswith("marv sitl --mission ") and f"--seed {r['seed']}" in r["command"]
    out = spec_path.parent / "local"
    summary = (out / "summary.md").read_text()
    assert "| guidance | pure_pursuit | 6 | 0 | 1 |" in summary and "| sea_state | choppy | 6 |" in summary
    assert (out / "summary.csv").read_text().startswith("factor,level,runs,failed,completion_rate")
    assert (out / "xte_by_guidance_sea_state.png").read_bytes()[:4] == b"\x89PNG"
    assert len((out / "runs.txt").read_text().splitlines()) == 12


def test_rerun_and_the_printed_marv_sitl_command_reproduce_a_runs_report(spec_path: Path, local_rows: list,
                                                                          tmp_path: Path) -> None:
    row = next(r for r in local_rows if r["sea_state"] == "choppy" and r["guidance"] == "los")
    rerun = subprocess.Popen([MARV, "campaign", str(spec_path), "--rerun", row["run_id"],
                              "--report", str(tmp_path / "rerun.json")],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    argv = row["command"].split()
    assert argv[-2:] == ["--report", f"{row['run_id']}.json"]
    sitl = subprocess.run([MARV, *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert sitl.returncode == 0, sitl.stderr
    assert rerun.wait(timeout=120) == 0, rerun.stderr.read()
    for name in ("rerun.json", f"{row['run_id']}.json"):
        report = json.loads((tmp_path / name).read_text())
        for key in ("completed", "sim_time_s", "completion_time_s", "xte_rms_m", "xte_p95_m", "xte_max_m",
                    "speed_err_rms_mps"):
            assert encode(report[key]) == row[key], (name, key)
        assert json.loads(row["min_wp_distance_m"]) == report["min_wp_distance_m"]


def _rows_on_disk(path: Path) -> int:
    try:
        return max(0, path.read_text().count("\n") - 1)
    except FileNotFoundError:
        return 0


def _start(spec_path: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([MARV, "campaign", str(spec_path), "--out", str(out), "--workers", "2", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_rows(proc: subprocess.Popen, path: Path, n: int, timeout: float = 150.0) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        k = _rows_on_disk(path)
        if k >= n:
            return k
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    raise AssertionError(f"fewer than {n} rows in {path} after {timeout} s")


def test_a_campaign_stopped_by_ctrl_c_or_killed_resumes_with_no_run_duplicated_or_missing(
        spec_path: Path, local_rows: list) -> None:
    out = spec_path.parent / "resumed"
    results = out / "results.csv"
    # Ctrl-C (SIGINT to the whole process group, as a terminal sends it): a clean stop
    proc = _start(spec_path, out)
    _wait_rows(proc, results, 2)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr[-2000:]
    assert "interrupted; continue with" in stderr and "Traceback" not in stderr
    first = _rows_on_disk(results)
    assert 2 <= first < 12
    # a second start without --resume refuses to mix two campaigns in one folder
    refused = campaign(str(spec_path), "--out", str(out))
    assert refused.returncode == 2 and "--resume" in refused.stderr
    # SIGKILL of everything, mid-run: nothing written so far is lost
    proc = _start(spec_path, out, "--resume")
    _wait_rows(proc, results, first + 2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    second = len(read_results(out))
    assert first + 2 <= second <= 12
    done = campaign(str(spec_path), "--out", str(out), "--workers", "2", "--resume")
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"{second} already done, {12 - second} to run" in done.stderr
    rows = read_results(out)
    assert len(rows) == 12 and len({r["run_id"] for r in rows}) == 12
    assert by_id(rows) == by_id(local_rows)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory: pytest.TempPathFactory):
    """A real `dask scheduler` and two `dask worker` processes on loopback, stopped at the end."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path_factory.mktemp("dask")
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=open(logs / "scheduler.log", "w"),
                              start_new_session=True)]
    for i in range(2):
        procs.append(subprocess.Popen(
            [DASK, "worker", address, "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
             "--local-directory", str(logs / f"w{i}")],
            stdout=subprocess.DEVNULL, stderr=open(logs / f"worker{i}.log", "w"), start_new_session=True))
    try:
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for p in procs[::-1]:
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def test_a_running_dask_cluster_gives_the_same_results_table_as_the_local_cluster(
        spec_path: Path, local_rows: list, dask_cluster: str) -> None:
    out = spec_path.parent / "cluster"
    done = campaign(str(spec_path), "--out", str(out), "--scheduler", dask_cluster)
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"on {dask_cluster}" in done.stderr
    assert by_id(read_results(out)) == by_id(local_rows)


def test_failed_runs_are_recorded_with_their_error_and_the_campaign_goes_on(
        spec_path: Path, dask_cluster: str) -> None:
    d = spec_path.parent
    (d / "failing.yaml").write_text("""
missions: [course.plan]
guidance: [los]
params:
  MARV_LOS_LA: {normal: [190, 30]}
seeds: 5
time_limit_s: 90
""")
    runs = expand(load_spec(d / "failing.yaml"))
    bad = {r.run_id for r in runs if r.params["MARV_LOS_LA"] > 200}   # outside the parameter's range
    assert 0 < len(bad) < len(runs)
    done = campaign(str(d / "failing.yaml"), "--out", str(d / "failing"), "--scheduler", dask_cluster)
    assert done.returncode == 1, done.stderr[-3000:]
    rows = {r["run_id"]: r for r in read_results(d / "failing")}
    assert set(rows) == {r.run_id for r in runs}
    assert {i for i, r in rows.items() if r["status"] == "failed"} == bad
    for i in bad:
        assert "MARV_LOS_LA" in rows[i]["error"] and "outside 1..200" in rows[i]["error"]
    assert all(rows[i]["completed"] == "true" for i in set(rows) - bad)
    # a run over its wall-time limit is stopped by the limit and recorded as failed
    (d / "slow.yaml").write_text(f"missions: [{ROOT / 'missions' / 'trekant.plan'}]\ntime_limit_s: 0.5\n")
    slow = campaign(str(d / "slow.yaml"), "--out", str(d / "slow"), "--scheduler", dask_cluster)
    assert slow.returncode == 1
    (row,) = read_results(d / "slow")
    assert row["status"] == "failed" and row["error"].startswith("wall time limit of 0.5 s exceeded")
    assert float(row["wall_time_s"]) < 2.0 and float(row["sim_time_s"]) < 200


def test_the_wall_limit_stops_a_sitl_run_in_its_own_loop() -> None:
    opts = {"mission": str(ROOT / "missions" / "trekant.plan"), "auto": True, "speedup": 0.0, "until_done": True,
            "mavlink": [], "wall_limit_s": 0.3}
    t0 = time.monotonic()
    status, error, report = execute(opts)
    assert time.monotonic() - t0 < 10
    assert status == "failed" and "wall time limit of 0.3 s exceeded" in error
    assert not report["completed"] and report["failure"] == error and 0.3 <= report["wall_time_s"] < 1.5
