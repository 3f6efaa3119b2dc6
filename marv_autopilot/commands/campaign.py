"""``marv campaign``: many seeded lockstep SITL runs on a LocalCluster or the user's Dask cluster."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC.yaml", help="campaign spec (factors, seeds, time limit)")
    p.add_argument("--out", metavar="DIR", help="results folder (default: ./NAME-campaign, NAME from the spec)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: the CPU count)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="run on this running Dask scheduler instead (workers must see the spec's files)")
    p.add_argument("--resume", action="store_true", help="continue the campaign in DIR, skipping finished runs")
    p.add_argument("--rerun", metavar="ID", help="run the one run ID here and print its report")
    p.add_argument("--report", metavar="FILE.json", help="with --rerun: also write the report here")
    p.add_argument("--list", action="store_true", help="print the runs (id, factors, marv sitl command) and exit")


def _fail(message: str, code: int = 2) -> int:
    print(f"marv campaign: {message}", file=sys.stderr)
    return code


def _rerun(spec: object, runs: list, run_id: str, report_path: str | None) -> int:
    from marv_autopilot.files.storage import atomic_write_text
    from marv_autopilot.tools.campaign.design import command_line, sitl_options
    from marv_autopilot.tools.campaign.execute import execute
    from marv_autopilot.tools.campaign.results import OK

    match = [r for r in runs if r.run_id == run_id]
    if not match:
        return _fail(f"{spec.path}: no run {run_id!r} in this campaign (marv campaign {spec.path} --list)")
    run = match[0]
    print(f"marv campaign: run {run_id}: {command_line(spec, run)}", file=sys.stderr)
    status, error, report = execute(sitl_options(spec, run))
    if report is not None:
        text = json.dumps(report, indent=2)
        print(text)
        if report_path:
            try:
                atomic_write_text(Path(report_path), text + "\n")
            except OSError as exc:
                return _fail(f"--report {report_path}: {exc.strerror or exc} (the report is printed above)", 1)
    if status != OK:
        return _fail(f"run {run_id} failed: {error}", 1)
    return 0


def _start_client(args: argparse.Namespace) -> tuple[object, object | None]:
    import logging
    import os
    import signal

    from distributed import Client, LocalCluster

    if args.scheduler:
        client = Client(args.scheduler, timeout="20s")
        client.wait_for_workers(1, timeout=120)
        return client, None
    n = args.workers or os.cpu_count() or 1
    # The worker processes inherit an ignored SIGINT: Ctrl-C reaches the whole process group, and
    # it is the client that stops the campaign and closes the cluster, not each worker on its own.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    finally:
        signal.signal(signal.SIGINT, previous)
    return Client(cluster), cluster


def run(args: argparse.Namespace) -> int:
    import signal

    from marv_autopilot.app.outputs import OutputError, check_file, check_folder
    from marv_autopilot.files.storage import atomic_write_text
    from marv_autopilot.tools.campaign.design import command_line, expand
    from marv_autopilot.tools.campaign.results import (RESULTS_FILE, ResultsError, ResultsTable, columns_for,
                                                 read_results)
    from marv_autopilot.tools.campaign.spec import CampaignSpecError, load_spec
    from marv_autopilot.tools.campaign.summary import PLOT_FILE, write_summary

    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers {args.workers}: must be at least 1")
    try:
        spec = load_spec(args.spec)
        runs = expand(spec)
    except (CampaignSpecError, ValueError) as exc:
        return _fail(str(exc))
    try:
        if args.report:
            check_file(args.report, "--report")
        if not (args.rerun or args.list):
            check_folder(args.out or f"{spec.name}-campaign", "--out")
    except OutputError as exc:
        return _fail(str(exc))
    if args.rerun:
        return _rerun(spec, runs, args.rerun, args.report)
    if args.list:
        for r in runs:
            print(f"{r.run_id}  {r.guidance:12} {r.sea_state:10} seed {r.seed:<4} {command_line(spec, r)}")
        return 0

    out = Path(args.out or f"{spec.name}-campaign")
    if not args.resume and (out / RESULTS_FILE).exists() and read_results(out):
        return _fail(f"{out}: holds the results of a campaign; --resume to continue it, or choose another --out")
    try:
        table = ResultsTable(out, columns_for(runs))
    except (ResultsError, OSError) as exc:
        return _fail(str(exc))
    if table.dropped_torn_row:
        print(f"marv campaign: {out / RESULTS_FILE}: dropped a half-written last row (that run runs again)",
              file=sys.stderr)
    atomic_write_text(out / "spec.yaml", Path(args.spec).read_text())
    atomic_write_text(out / "runs.txt", "".join(f"{r.run_id} {command_line(spec, r)}\n" for r in runs))
    todo = [r for r in runs if r.run_id not in table.rows]
    where = args.scheduler or f"a local cluster of {args.workers or 'CPU-count'} workers"
    print(f"marv campaign: {spec.name}: {len(runs)} runs, {len(runs) - len(todo)} already done, "
          f"{len(todo)} to run on {where}; results in {out}", file=sys.stderr)

    def terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt   # a batch system's SIGTERM stops as cleanly as Ctrl-C

    previous = signal.signal(signal.SIGTERM, terminate)
    interrupted = False
    try:
        if todo:
            from tqdm import tqdm

            from marv_autopilot.tools.campaign.execute import run_campaign

            try:
                client, cluster = _start_client(args)
            except OSError as exc:
                return _fail(f"cannot reach the Dask cluster: {exc}")
            try:
                with tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", file=sys.stderr,
                          desc=spec.name, mininterval=1.0, dynamic_ncols=True) as bar:
                    interrupted = run_campaign(client, spec, todo, table, bar).interrupted
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, previous)

    rows = [table.rows[r.run_id] for r in runs if r.run_id in table.rows]
    failed = sum(1 for r in rows if r["status"] != "ok")
    try:
        print(write_summary(rows, out, spec.name))
    except OSError as exc:   # e.g. a full disk: the results table holds every finished run all the same
        return _fail(f"{out}: summary not written: {exc.strerror or exc}; the results are in {out / RESULTS_FILE}", 1)
    print(f"marv campaign: {len(rows)}/{len(runs)} runs in {out / RESULTS_FILE}, {failed} failed; "
          f"summary in {out / 'summary.md'}, plot {out / PLOT_FILE}", file=sys.stderr)
    if interrupted:
        print(f"marv campaign: interrupted; continue with: marv campaign {args.spec} --out {out} --resume",
              file=sys.stderr)
        return 130
    return 1 if failed else 0
