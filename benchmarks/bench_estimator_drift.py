"""The fallback's dead-reckoning drift through masked 30 s GNSS outages, judged on runs and days it
was not tuned on.

The windows follow one fixed rule, so that no segment or speed is picked by hand: after
``WARMUP_S`` of tracking (the biases learn from the stand-in GNSS), a 30 s window starts every
``STEP_S`` seconds for as long as it fits in the segment; a segment too short for any such window
gets the one window ending with it (or, shorter than 30 s, starting at 2 s and cut by its end).
Each run is ``marv estimate SEGMENT --gnss-outage START:30`` (the estimator's ``run_segment``) on
the segment cut at the window's end, which changes nothing before it.

Validation is by run and by day, never in-sample. For leave-one-run-out (LORO) and
leave-one-day-out (LODO) every fold holds one run (one day) out; on the rest the vessel model is
fitted (``marv sysid``'s programmatic API, open loop, at most ``--max-evals`` evaluations, fits
cached in ``--cache``) and the EST_* setting of ``--grid`` is chosen that gives the lowest RMS
drift at 30 s over the rest's windows (replayed with the thesis model, which no fold fits, so
that every window is replayed once per setting and not once per fold); then, with that setting,
the model (the thesis one or the fold's fit) that drifts less over the rest. The left-out windows
are scored with the fold's choice of both. The
days are the sea-trial days (2021-06-23, 2021-07-20, 2021-09-23 and 2022-08-30). The first table
is labelled in-sample: the --model and --param given, on every window; ``track`` is the
fallback's worst tracking error before the outage, ``sig10``/``sig30`` the 1-sigma it claims
10 s / 30 s into it (the failsafe acts on that claim), ``surge``/``sway`` the drift the published
surge and sway errors carried over the first 30 s (body frame, signed), which tells a speed
error from a slip (in a window that turns through much of a circle they need not add up). The goal (issue 19): under 10 m at 30 s on every left-out
window, at any speed.

    .venv/bin/python benchmarks/bench_estimator_drift.py [--model FILE] [--param NAME=VALUE ...]
        [--grid NAME=V1,V2,... ...] [--max-evals 60] [--jobs 2] [--no-folds | --folds run,day] [--json FILE]
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DURATION_S, WARMUP_S, STEP_S, FIRST_SHORT_S = 30.0, 10.0, 15.0, 2.0
GOAL_M = 10.0
DEFAULT_GRID = ("EST_MODEL_U=1,3", "EST_Q_U=0.02,0.05")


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


def run_one(job: tuple[str, float, str | None, tuple[tuple[str, str], ...]]) -> dict:
    """One window: the segment at ``path`` cut at the window's end, replayed with the outage."""
    from marv_autopilot.core.model import THESIS_MODEL
    from marv_autopilot.core.params import ParamStore
    from marv_autopilot.files.modelfile import load_model
    from marv_autopilot.files.segments import load_segment
    from marv_autopilot.tools.estimator_replay import Outage, run_segment
    path, start, model_file, extra = job
    params = ParamStore()
    for name, value in extra:
        params.set(name, value, persist=False)
    model = load_model(model_file) if model_file else THESIS_MODEL
    seg = load_segment(path).window(None, start + DURATION_S)
    t0 = time.process_time()
    res = run_segment(seg, params, model, Outage(start, DURATION_S))
    res["cpu_s"] = time.process_time() - t0
    res["samples"] = len(seg.t)
    return res


def fit_rest(job: tuple[tuple[str, ...], int, str]) -> str:
    """Fit the vessel model on the runs ``paths`` as ``marv sysid`` does by default (open loop
    from the thesis model) and write it to ``out``; a fit already there is reused."""
    paths, max_evals, out = job
    if Path(out).exists():
        return out
    from marv_autopilot.core.model import THESIS_MODEL
    from marv_autopilot.files.modelfile import save_model
    from marv_autopilot.files.segments import load_segment
    from marv_autopilot.tools import sysid
    from sitl.trial_replay import prepare_inputs, reverse_input, simulate
    segs = [load_segment(p) for p in paths]
    prepared, fit_windows = {}, []
    for seg in segs:
        inp = prepared[seg.name] = prepare_inputs(seg, "measured")
        fit_windows.append(sysid.whole_run(seg.name, inp.state, inp.first, sysid.day_of(seg["unix_time"])))

    def sim(model, window):
        try:
            return simulate(prepared[window.source], model, window.start, window.stop)
        except (ValueError, OverflowError):   # the hull ran away: a large error, not a crash
            import numpy as np
            return np.full((window.stop - window.start, 6), np.nan)

    names = sysid.default_fit(any(any(x > 0.0 for x in reverse_input(s)) for s in segs))
    result = sysid.fit_model(THESIS_MODEL, fit_windows, sim, names, max_nfev=max_evals)
    save_model(sysid.with_design_constants(result.model, THESIS_MODEL), out)
    return out


def parse_grid(items: list[str]) -> list[tuple[tuple[str, str], ...]]:
    """The settings to choose from: the product of every NAME=V1,V2,... given."""
    axes = []
    for item in items:
        name, _, values = item.partition("=")
        if not name or not values:
            raise SystemExit(f"--grid {item!r}: expected NAME=V1,V2,...")
        axes.append([(name, v) for v in values.split(",")])
    return [tuple(c) for c in itertools.product(*axes)] or [()]


def d30(r: dict) -> float:
    """Drift at 30 s, or at the window's end for a segment too short for 30 s."""
    d = r["drift_at_30s_m"] if r["drift_at_30s_m"] is not None else r["drift_end_m"]
    return math.inf if d is None else d


def rms_drift(rows: list[dict]) -> float:
    return math.sqrt(sum(d30(r) ** 2 for r in rows) / len(rows)) if rows else math.inf


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="vessel model file of the in-sample table (default: the thesis model)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="EST_* setting of the in-sample table and of every fold")
    ap.add_argument("--grid", action="append", metavar="NAME=V1,V2,...",
                    help=f"settings each fold chooses from on its rest (default: {' '.join(DEFAULT_GRID)})")
    ap.add_argument("--max-evals", type=int, default=60, help="sysid evaluations per fold's fit (default 60)")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "marv-drift-fits"),
                    help="directory of the folds' fitted models (reused across runs)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--only", help="only segments whose name contains this")
    ap.add_argument("--no-folds", action="store_true", help="the in-sample table only")
    ap.add_argument("--folds", default="run,day", help="which validations: run (LORO), day (LODO) or both (default)")
    ap.add_argument("--json", help="write all results to this file")
    args = ap.parse_args()
    extra = tuple(tuple(p.split("=", 1)) for p in args.param)
    grid = [extra + g for g in parse_grid(args.grid or list(DEFAULT_GRID))]

    from marv_autopilot.files.segments import load_segment
    from marv_autopilot.tools.sysid import day_of

    runs: dict[str, dict] = {}
    for path in sorted(segments_dir().glob("*.csv")):
        if args.only and args.only not in path.name:
            continue
        seg = load_segment(path)
        runs[seg.name] = {"path": str(path), "day": day_of(seg["unix_time"]), "starts": windows(seg.duration_s)}
    wall0 = time.monotonic()
    pool = multiprocessing.get_context("spawn").Pool(args.jobs) if args.jobs > 1 else None
    pmap = pool.map if pool else lambda f, xs: list(map(f, xs))
    cache: dict[tuple, dict] = {}

    def score(names: list[str], model: str | None, setting: tuple) -> list[dict]:
        """The windows of the runs ``names`` with ``model`` and ``setting`` (each window run once)."""
        jobs = [(runs[n]["path"], s, model, setting) for n in names for s in runs[n]["starts"]]
        todo = [j for j in jobs if j not in cache]
        for j, r in zip(todo, pmap(run_one, todo)):
            cache[j] = r
        return [cache[j] for j in jobs]

    results = score(list(runs), args.model, extra)
    print_windows(results, f"IN-SAMPLE (not a validation figure): model {args.model or 'thesis'}, "
                           f"settings {dict(extra) or 'defaults'}")
    report: dict = {"in_sample": results}
    if not args.no_folds:
        Path(args.cache).mkdir(parents=True, exist_ok=True)
        score(list(runs), None, ())   # the settings' replays at once (the folds then only look them up)
        for g in grid:
            score(list(runs), None, g)
        validations = {"run": ("leave-one-run-out", lambda n: n), "day": ("leave-one-day-out", lambda n: runs[n]["day"])}
        for label, key in (validations[v] for v in args.folds.split(",")):
            folds = sorted({key(n) for n in runs})
            if len(folds) < 2:
                print(f"\n{label}: one fold only, nothing to fit on the rest")
                continue
            fits = []
            for fold in folds:
                rest = tuple(runs[n]["path"] for n in runs if key(n) != fold)
                digest = hashlib.sha1(repr((sorted(Path(p).name for p in rest), args.max_evals)).encode()).hexdigest()
                fits.append((rest, args.max_evals, str(Path(args.cache) / f"fit-{digest[:12]}.yaml")))
            models = pmap(fit_rest, fits)
            rows = []
            for fold, model in zip(folds, models):
                rest = [n for n in runs if key(n) != fold]
                out = [n for n in runs if key(n) == fold]
                # the setting the rest's windows favour, then the model (the thesis one or the fit)
                chosen = min(grid, key=lambda g: rms_drift(score(rest, None, g)))
                prior = min((model, None), key=lambda m: rms_drift(score(rest, m, chosen)))
                rows.append((fold, chosen, prior is None, score(out, prior, chosen), score(out, None, extra)))
            print_folds(label, rows, extra)
            report[label] = [{"fold": f, "setting": dict(g), "thesis_chosen": m, "tuned": t, "thesis": b}
                             for f, g, m, t, b in rows]
    if pool:
        pool.close()
    wall = time.monotonic() - wall0
    samples = sum(r["samples"] for r in results)
    cpu = sum(r["cpu_s"] for r in results)
    print(f"replay cost: {1e6 * cpu / samples:.0f} us per 20 Hz sample ({samples} samples); "
          f"bench wall {wall:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


def fmt(x, w=6) -> str:
    return f"{x:{w}.2f}" if x is not None and math.isfinite(x) else f"{'-':>{w}}"


def print_windows(results: list[dict], title: str) -> None:
    print(title)
    print(f"{'segment':32s} {'start':>5s} {'speed':>6s} {'track':>6s} {'@10s':>6s} {'@30s':>6s} {'end':>6s} "
          f"{'sig10':>6s} {'sig30':>6s} {'surge':>6s} {'sway':>6s}")
    for r in results:
        print(f"{r['segment']:32s} {r['outage'][0]:5.0f} {fmt(r['outage_mean_speed_mps'])} "
              f"{fmt(r['tracking_before_outage_max_m'])} {fmt(r['drift_at_10s_m'])} {fmt(r['drift_at_30s_m'])} "
              f"{fmt(r['drift_end_m'])} {fmt(r['sigma_at_10s_m'])} {fmt(r['sigma_at_30s_m'])} "
              f"{fmt(r['drift_surge_m'])} {fmt(r['drift_sway_m'])}")
    summary("in-sample, all windows", results)
    for k in ("10", "30"):
        pairs = [(r[f"drift_at_{k}s_m"], r[f"sigma_at_{k}s_m"]) for r in results
                 if r[f"drift_at_{k}s_m"] is not None and r[f"sigma_at_{k}s_m"]]
        print(f"drift at {k} s within the claimed 2 sigma: {sum(d <= 2.0 * s for d, s in pairs)}/{len(pairs)}")
    track = [r["tracking_before_outage_max_m"] for r in results if r["tracking_before_outage_max_m"] is not None]
    print(f"tracking error before the outages: max {max(track):.2f} m")


def summary(label: str, rows: list[dict]) -> None:
    d = sorted(d30(r) for r in rows)
    if d:
        print(f"{label}: {len(d)} windows, drift at 30 s (or the end) median {d[len(d) // 2]:.2f} m, "
              f"max {d[-1]:.2f} m, under {GOAL_M:g} m {sum(x < GOAL_M for x in d)}/{len(d)}")


def print_folds(label: str, rows: list, extra: tuple) -> None:
    """One line per left-out run or day: its windows scored with the fold's fit and chosen setting,
    beside the thesis model with the given settings (nothing tuned, for reference)."""
    print(f"\n{label.upper()}: settings and model (thesis or fitted) chosen on the rest, scored on the one left out")
    print(f"{'left out':32s} {'win':>3s} {'speed':>6s} {'@10 med':>7s} {'@10 max':>7s} {'@30 med':>7s} "
          f"{'@30 max':>7s} {'<10m':>5s} {'thesis@30 max':>13s}  chosen")
    everything, reference = [], []
    for fold, chosen, thesis_chosen, tuned, thesis in rows:
        everything += tuned
        reference += thesis
        d10 = sorted(r["drift_at_10s_m"] for r in tuned if r["drift_at_10s_m"] is not None)
        d = sorted(d30(r) for r in tuned)
        speed = [r["outage_mean_speed_mps"] for r in tuned if r["outage_mean_speed_mps"] is not None]
        setting = ", ".join([f"{n}={v}" for n, v in chosen if (n, v) not in extra]
                            + ["thesis model" if thesis_chosen else "fitted model"])
        print(f"{fold:32s} {len(d):3d} {fmt(sum(speed) / len(speed) if speed else None)} "
              f"{fmt(d10[len(d10) // 2] if d10 else None, 7)} {fmt(d10[-1] if d10 else None, 7)} "
              f"{fmt(d[len(d) // 2], 7)} {fmt(d[-1], 7)} {sum(x < GOAL_M for x in d):>2d}/{len(d):<2d} "
              f"{fmt(max(d30(r) for r in thesis), 13)}  {setting}")
    summary(f"{label}, all left-out windows", everything)
    summary(f"{label}, the same windows with the thesis model (untuned reference)", reference)
    worst = max(d30(r) for r in everything)
    print(f"{label}: goal (< {GOAL_M:g} m at 30 s on every left-out window) "
          f"{'met' if worst < GOAL_M else 'NOT met'}: worst {worst:.2f} m")


if __name__ == "__main__":
    sys.exit(main())
