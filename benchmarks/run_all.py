"""Run every benchmark and print one table of their figures (``make bench``).

Each benchmark is its own script that prints its figures; this runs them one after another
(they measure time, so never in parallel) and tabulates the lines that carry numbers.
``--quick`` shortens the long ones for a smoke run.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (script, full arguments, quick arguments)
BENCHMARKS: list[tuple[str, list[str], list[str]]] = [
    ("bench_sitl_rtf.py", [], ["--duration", "120"]),
    ("bench_control_loop.py", ["--duration", "30"], ["--duration", "10"]),
    ("bench_cmd_latency.py", ["--trials", "20"], ["--trials", "6"]),
    ("bench_can_gaps.py", ["--seconds", "20"], ["--seconds", "8"]),
    ("bench_mavlink.py", [], ["--sizes", "10", "100"]),
    ("bench_log_download.py", [], ["--minutes", "1"]),
    ("bench_guidance.py", [], ["--seeds", "1"]),
    ("bench_campaign.py", [], ["--runs", "4", "--repeat", "1"]),
    ("bench_estimator_drift.py", [], ["--only", "turning_fast"]),
    ("bench_drift_floor.py", [], ["--only", "zcourse"]),
    ("bench_sysid.py", [], ["--only-days", "--max-evals", "20"]),
    ("bench_radio_link.py", [], ["--telemetry-s", "30"]),
    ("bench_station_keeping.py", [], ["--hold", "120"]),
    ("bench_adaptation.py", [], ["--plants", "0.7"]),
    ("bench_follow.py", [], ["--speeds", "8", "--calm-only"]),
]
NUMBER = re.compile(r"\d")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--only", nargs="*", help="run only these scripts")
    args = ap.parse_args()
    rows = []
    for script, full, quick in BENCHMARKS:
        if args.only and script not in args.only:
            continue
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, str(HERE / script), *(quick if args.quick else full)],
                              capture_output=True, text=True)
        elapsed = time.monotonic() - t0
        lines = [l.strip() for l in proc.stdout.splitlines() if NUMBER.search(l) and l.strip()]
        status = "ok" if proc.returncode == 0 else f"exit {proc.returncode}: {proc.stderr.strip()[-200:]}"
        rows.append((script, elapsed, status, lines))
        print(f"--- {script} ({elapsed:.0f} s, {status})\n{proc.stdout}", flush=True)
    print("\n| benchmark | wall s | status | figures |\n|---|---|---|---|")
    for script, elapsed, status, lines in rows:
        figures = "<br>".join(lines[-6:])
        print(f"| {script} | {elapsed:.0f} | {status} | {figures} |")
    return 0 if all(r[2] == "ok" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
