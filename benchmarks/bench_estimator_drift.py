"""The fallback's dead-reckoning drift on every sea-trial segment through masked 30 s GNSS outages.

The windows follow one fixed rule, so that no segment or speed is picked by hand: after
``WARMUP_S`` of tracking (the biases learn from the stand-in GNSS), a 30 s window starts every
``STEP_S`` seconds for as long as it fits in the segment; a segment too short for any such window
gets the one window ending with it (or, shorter than 30 s, starting at 2 s and cut by its end).
Every window is reported. Each run is ``marv estimate SEGMENT --gnss-outage START:30`` (the
estimator's ``run_segment``) on the segment cut at the window's end, which changes nothing
before it. The summary gives the drift at 30 s over the windows run at 6-10 m/s (the issue's
goal: under 10 m at 8 m/s) and over all of them; ``track`` is the fallback's worst tracking error
before the outage, ``sig10``/``sig30`` the 1-sigma it claims 10 s / 30 s into it (the failsafe acts
on that claim, so the drift should mostly stay within two of it).

    .venv/bin/python benchmarks/bench_estimator_drift.py [--model params/marv_fitted.yaml] [--jobs 2]
        [--param NAME=VALUE ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DURATION_S, WARMUP_S, STEP_S, FIRST_SHORT_S = 30.0, 10.0, 15.0, 2.0
FAST = (6.0, 10.0)  # m/s, the mean speeds the 8 m/s goal is judged on


def segments_dir() -> Path:
    """The repository's sea-trial segments (``data/sea-trials``)."""
    return ROOT / "data" / "sea-trials"


def windows(duration: float) -> list[float]:
    """Outage start times for a segment of ``duration`` s (the rule in the module docstring)."""
    starts, t0 = [], WARMUP_S
    while t0 + DURATION_S <= duration + 1e-9:
        starts.append(t0)
        t0 += STEP_S
    return starts or [max(FIRST_SHORT_S, duration - DURATION_S)]


def run_one(job: tuple[str, float, str | None, dict[str, str]]) -> dict:
    from marv_autopilot.core.model import THESIS_MODEL
    from marv_autopilot.core.params import ParamStore
    from marv_autopilot.files.modelfile import load_model
    from marv_autopilot.files.segments import load_segment
    from marv_autopilot.tools.estimator_replay import Outage, run_segment
    path, start, model_file, extra = job
    params = ParamStore()
    for name, value in extra.items():
        params.set(name, value, persist=False)
    model = load_model(model_file) if model_file else THESIS_MODEL
    seg = load_segment(path)
    seg = seg.window(None, start + DURATION_S)
    t0 = time.process_time()
    res = run_segment(seg, params, model, Outage(start, DURATION_S))
    res["cpu_s"] = time.process_time() - t0
    res["samples"] = len(seg.t)
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="vessel model file (default: the thesis model)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--only", help="only segments whose name contains this")
    ap.add_argument("--json", help="write all results to this file")
    args = ap.parse_args()
    extra = dict(p.split("=", 1) for p in args.param)

    from marv_autopilot.files.segments import load_segment

    jobs = []
    for path in sorted(segments_dir().glob("*.csv")):
        if args.only and args.only not in path.name:
            continue
        for start in windows(load_segment(path).duration_s):
            jobs.append((str(path), start, args.model, extra))
    wall0 = time.monotonic()
    if args.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            results = pool.map(run_one, jobs)
    else:
        results = [run_one(j) for j in jobs]
    wall = time.monotonic() - wall0

    def f(x, w=6):
        return f"{x:{w}.2f}" if x is not None else f"{'-':>{w}}"

    print(f"model: {args.model or 'thesis'}; params: {extra or 'defaults'}")
    print(f"{'segment':32s} {'start':>5s} {'speed':>6s} {'track':>6s} {'@10s':>6s} {'@30s':>6s} {'end':>6s} "
          f"{'sig10':>6s} {'sig30':>6s}")
    for r in results:
        print(f"{r['segment']:32s} {r['outage'][0]:5.0f} {f(r['outage_mean_speed_mps'])} {f(r['tracking_before_outage_max_m'])} "
              f"{f(r['drift_at_10s_m'])} {f(r['drift_at_30s_m'])} {f(r['drift_end_m'])} "
              f"{f(r['sigma_at_10s_m'])} {f(r['sigma_at_30s_m'])}")

    def summary(label, rows):
        d30 = sorted(r["drift_at_30s_m"] for r in rows if r["drift_at_30s_m"] is not None)
        if not d30:
            return
        print(f"{label}: {len(d30)} windows, drift at 30 s median {d30[len(d30) // 2]:.2f} m, "
              f"max {d30[-1]:.2f} m, under 10 m {sum(d < 10 for d in d30)}/{len(d30)}")

    fast = [r for r in results if r["outage_mean_speed_mps"] and FAST[0] <= r["outage_mean_speed_mps"] <= FAST[1]]
    summary(f"windows at {FAST[0]:g}-{FAST[1]:g} m/s", fast)
    for k in ("10", "30"):
        pairs = [(r[f"drift_at_{k}s_m"], r[f"sigma_at_{k}s_m"]) for r in results
                 if r[f"drift_at_{k}s_m"] is not None and r[f"sigma_at_{k}s_m"]]
        within = sum(d <= 2.0 * s for d, s in pairs)
        print(f"drift at {k} s within the claimed 2 sigma: {within}/{len(pairs)}")
    summary("all windows", results)
    track = max(r["tracking_before_outage_max_m"] for r in results if r["tracking_before_outage_max_m"] is not None)
    samples = sum(r["samples"] for r in results)
    cpu = sum(r["cpu_s"] for r in results)
    print(f"tracking error before the outages: max {track:.2f} m")
    print(f"replay cost: {1e6 * cpu / samples:.0f} us per 20 Hz sample ({samples} samples, wall {wall:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
