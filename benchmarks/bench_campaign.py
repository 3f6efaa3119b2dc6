"""Campaign throughput: runs per minute on a LocalCluster of 1 and 2 workers, against bare SITL runs.

    .venv/bin/python benchmarks/bench_campaign.py [--runs 8] [--mission FILE]

The same N seeded lockstep runs three ways: one after the other in this process (``Sitl`` built,
``run()``, closed: what ``marv sitl --speedup 0 --until-done`` does, minus the interpreter start),
then as a campaign on 1 and on 2 workers through the whole campaign path (Dask submit, the
worker's run, the row appended and fsynced). Cluster start and the workers' first imports are
timed apart (a fixed cost per campaign, not per run). Overhead per run is the 1-worker campaign
against the bare runs; the speedup is 2 workers against 1. Targets: >= 1.8x and < 5 %.
"""

from __future__ import annotations

import argparse
import logging
import math
import tempfile
import time
from pathlib import Path

from marv_autopilot.tools.campaign.design import expand, sitl_options
from marv_autopilot.tools.campaign.execute import execute, run_campaign
from marv_autopilot.tools.campaign.results import ResultsTable, columns_for
from marv_autopilot.tools.campaign.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]


def _warm() -> None:
    """Import what a run imports, so that the timed runs are steady-state runs."""
    execute({"mission": str(ROOT / "missions" / "examples" / "campaign_short.plan"), "auto": True,
             "speedup": 0.0, "until_done": True, "duration": 0.5, "mavlink": []})


def on_cluster(spec: object, runs: list, workers: int) -> tuple[float, float, float]:
    """(cluster start + warm-up s, s for all runs, s the workers spent inside the runs) on ``workers``."""
    from distributed import Client, LocalCluster, get_task_stream

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        client.run(_warm)
        t1 = time.perf_counter()
        with tempfile.TemporaryDirectory() as d, get_task_stream(client) as stream:
            outcome = run_campaign(client, spec, runs, ResultsTable(Path(d), columns_for(runs)))
        t2 = time.perf_counter()
    if outcome.failed or outcome.done != len(runs):
        raise SystemExit(f"{outcome.failed} of {outcome.done} runs failed")
    inside = sum(ss["stop"] - ss["start"] for task in stream.data for ss in task["startstops"]
                 if ss["action"] == "compute")
    return t1 - t0, t2 - t1, inside


def bare_runs(spec: object, runs: list) -> float:
    t0 = time.perf_counter()
    for run in runs:
        status, error, _ = execute(sitl_options(spec, run))
        if status != "ok":
            raise SystemExit(f"bare run failed: {error}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many (the machine may be shared)")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "examples" / "campaign_short.plan"))
    args = ap.parse_args()
    spec = parse_spec(f"missions: [{args.mission}]\nguidance: [los]\nseeds: {args.runs}\ntime_limit_s: 600\n",
                      ROOT / "bench.yaml")
    runs = expand(spec)
    _warm()
    best: dict[str, float] = {}
    starts: dict[int, float] = {}
    share = []
    for _ in range(args.repeat):   # interleaved, so that a burst of outside load hits every variant alike
        best["bare"] = min(best.get("bare", math.inf), bare_runs(spec, runs))
        for workers in (1, 2):
            start, took, inside = on_cluster(spec, runs, workers)
            best[workers] = min(best.get(workers, math.inf), took)
            starts[workers] = start
            if workers == 1:
                share.append((took - inside) / inside)
    n = args.runs
    print(f"scenario: {Path(args.mission).name}, {n} seeded lockstep runs, best of {args.repeat}")
    print(f"bare Sitl runs, one process: {best['bare'] / n:6.2f} s/run  {60 * n / best['bare']:6.1f} runs/min")
    for workers in (1, 2):
        print(f"campaign, {workers} worker{'s' if workers > 1 else ' '}:       {best[workers] / n:6.2f} s/run  "
              f"{60 * n / best[workers]:6.1f} runs/min   (cluster start + warm-up {starts[workers]:.1f} s)")
    print(f"per-run overhead, 1 worker vs bare runs:        {100 * (best[1] - best['bare']) / best['bare']:+5.1f} %"
          "  (target < 5 %)")
    print(f"campaign machinery, wall beyond the runs' own:  {100 * min(share):+5.1f} % (best), "
          f"{100 * max(share):+5.1f} % (worst)")
    print(f"speedup, 2 workers vs 1:                        {best[1] / best[2]:5.2f}x  (target >= 1.8x)")


if __name__ == "__main__":
    main()
