"""``marv sysid`` judged on runs and days it never saw: leave-one-run-out and leave-one-day-out.

Every fit is ``marv sysid``'s default output (``--max-evals`` bounded) on the sea-trial segments
of ``data/sea-trials`` less the one left out, started from the thesis model; every score is
``marv replay``'s (open loop from the logged start: rms_u m/s, rms_r deg/s over the run, and
restart p95: the 95th percentile of the position error 10 s after each restart from the logged
state, m). Columns:

- ``thesis``: the thesis model;
- ``fit``: the default fit on the others (``--acceptance shrink``: each group of laws moved from the
  thesis toward the fit as far as the fold's training days, each held out in turn, allow);
- ``raw`` (with ``--raw``): ``--acceptance none``, the raw fit (every logged sample weighted the same),
  leave-one-day-out only;
- ``by day`` (with ``--by-day``): ``--acceptance by-day``, each group of laws moved only if every one
  of the fold's training days, held out in turn, accepts it (the left-out day plays no part in that
  decision), leave-one-day-out only;
- ``runs`` (with ``--runs-weighting``): ``--weighting runs`` (every run the same, a penalty on a run
  made worse), leave-one-day-out only;
- ``calibrated``: the leave-one-day-out fit calibrated with ``marv sysid --calibrate --span`` on
  the first ``--span`` s of the left-out day's forward driving (its runs in time order, from the
  first that drives ahead: 2022-08-30 began with a reverse-lever run), scored on the rest of that
  day beside the other models on the same rest.

The last table is in-sample, labelled as such: the fit on all nine runs scored on each of them.
A ``!`` marks a score worse than the thesis model's on the same run. Days: 2021-06-23,
2021-07-20, 2021-09-23 and 2022-08-30 (the ``dev_0623``, ``dev_0720``, ``dev_0923`` and
``dev_2022`` files).

    .venv/bin/python benchmarks/bench_sysid.py [--max-evals 200] [--span 60] [--jobs 2]
        [--only-days | --only-runs] [--raw] [--runs-weighting] [--by-day] [--day DATE] [--run STEM]
        [--reuse DIR]

``--day DATE`` (with ``--only-days``) runs the one leave-one-day-out fold of that day, ``--run STEM``
(with ``--only-runs``, repeatable) the leave-one-run-out fold of that run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SEA = ROOT / "data" / "sea-trials"
SCORES = ("rms_u", "rms_r", "restart10_p95_m")


def marv_sysid(argv: list[str]) -> tuple[int, list[str]]:
    """Run ``marv sysid`` in this process; its exit code, its cost line and its warning lines."""
    from marv_autopilot import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["sysid", *argv, "--no-progress"])
    cost = [line for line in out.getvalue().splitlines() if line.startswith(("cost", "accepted", "moved"))]
    return code, cost + [line for line in err.getvalue().splitlines() if "warning:" in line]


def fit_job(job: tuple[str, list[str], list[str], str]) -> tuple[str, str, list[str], float]:
    """One fit: (key, model file, warnings, seconds)."""
    key, logs, extra, out = job
    t0 = time.perf_counter()
    kept = Path(out).with_suffix(".log")
    if Path(out).exists() and kept.exists():       # --reuse: a fit of an earlier run
        return key, out, kept.read_text().splitlines(), 0.0
    code, warnings = marv_sysid([*logs, *extra, "--out", out])
    if code != 0:
        raise RuntimeError(f"marv sysid failed for {key} (exit {code})")
    kept.write_text("\n".join(warnings))
    return key, out, warnings, time.perf_counter() - t0


def runs_by_day() -> dict[str, list[Path]]:
    """The dev runs of each day, in the order they were driven."""
    import numpy as np

    from marv_autopilot.files.segments import load_segment
    from marv_autopilot.tools.sysid import day_of

    days: dict[str, list[tuple[float, Path]]] = {}
    for path in sorted(SEA.glob("dev_*.csv")):
        seg = load_segment(path)
        days.setdefault(day_of(seg["unix_time"]), []).append((float(np.nanmin(seg["unix_time"])), path))
    return {day: [p for _, p in sorted(runs)] for day, runs in sorted(days.items())}


def forward_first(paths: list[Path]) -> list[Path]:
    """The day's runs from the first with forward driving on (a calibration needs some; the
    runs before it go last, scored with the rest of the day)."""
    from marv_autopilot.commands.sysid import FORWARD_PCT
    from marv_autopilot.files.segments import load_segment
    from sitl.trial_replay import held, reverse_input

    def forward(path: Path) -> bool:
        seg = load_segment(path)
        return any(r == 0.0 and t > FORWARD_PCT for r, t in zip(reverse_input(seg), held(seg["throttle_cmd"])))

    k = next((i for i, p in enumerate(paths) if forward(p)), 0)
    return paths[k:] + paths[:k]


def score(seg, model) -> dict:
    from sitl.trial_replay import replay_segment

    try:
        return replay_segment(seg, model)
    except (ValueError, OverflowError):
        return {k: float("nan") for k in SCORES}


def cells(result: dict, thesis: dict | None) -> str:
    out = []
    for k, fmt in zip(SCORES, ("{:6.2f}", "{:6.1f}", "{:7.1f}")):
        mark = "!" if thesis is not None and k != SCORES[2] and result[k] > thesis[k] * 1.01 else " "
        out.append(fmt.format(result[k]) + mark)
    return " ".join(out)


def header(title: str, columns: list[str]) -> None:
    print(f"\n{title}")
    print(f"{'run':<34}" + "".join(f" | {c:^24}" for c in columns))
    print(f"{'':<34}" + " | rms_u   rms_r   p95    " * len(columns))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-evals", type=int, default=200, help="--max-evals of each fit (default 200)")
    ap.add_argument("--span", type=float, default=60.0, help="calibration span of a left-out day (s, default 60)")
    ap.add_argument("--jobs", type=int, default=2, help="fits run at once (default 2)")
    ap.add_argument("--raw", action="store_true",
                    help="also the leave-one-day-out raw fits, --acceptance none (four more fits)")
    ap.add_argument("--runs-weighting", action="store_true",
                    help="also the leave-one-day-out fits with --weighting runs (four more fits)")
    ap.add_argument("--by-day", action="store_true",
                    help="also the leave-one-day-out fits with --acceptance by-day (four more fits, each about "
                         "three times as long)")
    ap.add_argument("--day", metavar="DATE", help="with --only-days: only the fold that leaves DATE out "
                                                  "(e.g. 2021-06-23)")
    ap.add_argument("--run", action="append", default=[], metavar="STEM",
                    help="with --only-runs: only the fold that leaves run STEM out (repeatable; no in-sample fit)")
    ap.add_argument("--reuse", metavar="DIR", help="keep the fits of an earlier run in DIR (it prints its folder)")
    part = ap.add_mutually_exclusive_group()
    part.add_argument("--only-days", action="store_true", help="leave-one-day-out and calibration only")
    part.add_argument("--only-runs", action="store_true", help="leave-one-run-out and in-sample only")
    args = ap.parse_args()

    from marv_autopilot.commands.sysid import split_span
    from marv_autopilot.core.model import THESIS_MODEL
    from marv_autopilot.files.modelfile import load_model
    from marv_autopilot.files.segments import load_segment

    days = runs_by_day()
    runs = [p for day in days.values() for p in day]
    day_of_run = {p: day for day, ps in days.items() for p in ps}
    if args.day is not None and not (args.only_days and args.day in days):
        ap.error(f"--day needs --only-days and one of {', '.join(days)}")
    if args.run and not (args.only_runs and set(args.run) <= {p.stem for p in runs}):
        ap.error("--run needs --only-runs and the stem of a dev run (e.g. dev_0720_zcourse_auto)")
    folds = [args.day] if args.day else list(days)
    evals = ["--max-evals", str(args.max_evals)]
    tmp = Path(args.reuse) if args.reuse else Path(tempfile.mkdtemp(prefix="bench_sysid_"))
    print(f"fits in {tmp} (--reuse {tmp} keeps them)", flush=True)
    jobs = [(f"day {d}", [str(p) for p in runs if day_of_run[p] != d], evals, str(tmp / f"day_{d}.yaml"))
            for d in folds]
    if args.raw:
        jobs += [(f"raw {d}", [str(p) for p in runs if day_of_run[p] != d], evals + ["--acceptance", "none"],
                  str(tmp / f"raw_{d}.yaml")) for d in folds]
    if args.runs_weighting:
        jobs += [(f"runs {d}", [str(p) for p in runs if day_of_run[p] != d], evals + ["--weighting", "runs"],
                  str(tmp / f"runs_{d}.yaml")) for d in folds]
    if args.by_day:
        jobs += [(f"by day {d}", [str(p) for p in runs if day_of_run[p] != d], evals + ["--acceptance", "by-day"],
                  str(tmp / f"byday_{d}.yaml")) for d in folds]
    loro = [(f"run {p.stem}", [str(q) for q in runs if q != p], evals, str(tmp / f"run_{p.stem}.yaml"))
            for p in runs if (args.only_runs or len(days[day_of_run[p]]) > 1)   # else a one-run day's is its day's
            and (not args.run or p.stem in args.run)]
    if args.only_runs:
        jobs = []
    if not args.run:
        loro.append(("all", [str(p) for p in runs], evals, str(tmp / "all.yaml")))
    done: dict[str, tuple[str, list[str], float]] = {}
    models = {}
    fit_s = 0.0

    def run_fits(batch: list) -> None:
        nonlocal fit_s
        t0 = time.perf_counter()
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for key, out, lines, seconds in pool.map(fit_job, batch):
                done[key] = out, lines, seconds
                models[key] = load_model(out)
        fit_s += time.perf_counter() - t0

    if jobs:
        run_fits(jobs)
    segs = {p: load_segment(p) for p in runs}
    thesis = {p: score(segs[p], THESIS_MODEL) for p in runs}
    tally: dict[str, list[int]] = {}

    def row(name: str, results: list[dict], ref: dict | None, labels: list[str]) -> None:
        print(f"{name:<34}" + "".join(f" | {cells(r, ref if i else None)}" for i, r in enumerate(results)), flush=True)
        if ref is not None:
            for r, col in zip(results[1:], labels):
                worse = [r[k] > ref[k] * 1.01 for k in SCORES[:2]]
                t = tally.setdefault(col, [0, 0, 0])
                t[0] += 1
                t[1] += worse[0]
                t[2] += worse[1]

    if not args.only_runs:
        extra = ((["raw"] if args.raw else []) + (["runs"] if args.runs_weighting else [])
                 + (["by day"] if args.by_day else []))
        header("leave-one-day-out (fitted on the other days, scored on each run of the day left out)",
               ["thesis", "fit", *extra])
        for p in (p for p in runs if day_of_run[p] in folds):
            d = day_of_run[p]
            fitted = models[f"day {d}"]
            row(p.stem, [thesis[p], score(segs[p], fitted), *(score(segs[p], models[f"{k} {d}"]) for k in extra)],
                thesis[p], [f"day: {k}" for k in ["fit", *extra]])

        header(f"rest of each left-out day after a calibration on its first {args.span:g} s "
               "(the day's other models scored on the same rest)", ["thesis", "fit", "calibrated"])
        order = {d: forward_first(days[d]) for d in folds}
        cal_jobs = [(f"cal {d}", [str(p) for p in order[d]], ["--calibrate", "--model", done[f"day {d}"][0],
                                                        "--span", str(args.span), "--max-evals", "60"],
                     str(tmp / f"cal_{d}.yaml")) for d in folds]
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            cal = {key: (out, warnings) for key, out, warnings, _ in pool.map(fit_job, cal_jobs)}
        for d, ps in order.items():
            used, rest = split_span([segs[p] for p in ps], args.span)
            calibrated = load_model(cal[f"cal {d}"][0])
            print(f"{d}: calibrated on {', '.join(f'{s.name} {s.t[-1]:.0f} s' for s in used)}; "
                  f"k_ft {models[f'day {d}'].k_ft:.3f} -> {calibrated.k_ft:.3f}")
            for seg in rest:
                ref = score(seg, THESIS_MODEL)
                row(f"  {seg.name} ({seg.t[-1]:.0f} s)", [ref, score(seg, models[f"day {d}"]), score(seg, calibrated)],
                    ref, ["rest: fit", "rest: calibrated"])

    if not args.only_days:
        run_fits(loro)
        jobs += loro
        header("leave-one-run-out (fitted on the other eight runs, scored on the one left out)", ["thesis", "fit"])
        for p in [p for p in runs if not args.run or p.stem in args.run]:
            key = f"run {p.stem}" if f"run {p.stem}" in models else f"day {day_of_run[p]}"
            row(p.stem, [thesis[p], score(segs[p], models[key])], thesis[p], ["run: fit"])
    if not args.only_days and not args.run:
        header("IN-SAMPLE (fitted on all nine runs, scored on each of them)", ["thesis", "fit"])
        for p in runs:
            row(p.stem, [thesis[p], score(segs[p], models["all"])], thesis[p], ["in-sample: fit"])

    print("\nworse than the thesis model (runs of the table: surge, yaw rate):")
    for col, (n, wu, wr) in tally.items():
        print(f"  {col:<24} {wu}/{n} in rms_u, {wr}/{n} in rms_r")
    print("\nthe fits, and their warnings (runs the structure could not fit with the others):")
    for key, (_, lines, seconds) in done.items():
        print(f"  [{key}] {seconds:.0f} s, {lines[0] if lines else 'no cost line (reused)'}")
        for w in lines[1:]:
            print(f"      {w.split('warning: ', 1)[1] if 'warning: ' in w else w}")
    print(f"\n{len(jobs)} fits of at most {args.max_evals} evaluations in {fit_s:.0f} s with {args.jobs} jobs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
