"""``marv sysid``: fit the shared vessel model to logged runs and write it as a model file.

    marv sysid LOG... --out params/FILE.yaml [--fit d1,d2,...] [--objective open-loop|windows|both]
                      [--per-day P1,...] [--thesis-compare] [--check LOG...] [--weighting runs|samples]
                      [--acceptance shrink|by-day|none]
    marv sysid --calibrate --model HULL.yaml LOG... --span 120 --out DAY.yaml

Each LOG is a sea-trial CSV, a ROS 2 bag folder or a MARV signal log (``load_log``). By default
the fit replays each whole log open loop from its first logged state, the very figure ``marv
replay`` reports, through the simulator (``sitl.trial_replay.simulate``); ``--objective windows`` fits
restarted windows of ``--window`` s instead, ``both`` the two at once (see
``marv_autopilot.tools.sysid``). The result is written with ``files.modelfile.save_model``, which ``marv sitl
--model FILE`` and the controller synthesis read; with ``--per-day`` each day's model is written
too (FILE.<date>.yaml) and FILE holds the shared hull with the per-day parameters refitted as one
value for all days. ``--weighting runs`` makes every run count the same instead of every sample,
with a penalty on a run made worse (``tools.sysid``).

By default (``--acceptance shrink``) each group of laws (surge; yaw and sway; the bucket) moves
from the starting model only part of the way to the fit (0, 25, 50, 75 or 100 %,
``tools.sysid_accept.fit_shrunk``): as far as, fitted without each training day in turn, it makes
no run of that day worse in surge or yaw rate, and, fitted on every day, it leaves no run worse
(none traded for the others) nor straight running unstable; of those steps, the one whose held-out
days replay best. A warning names each group held back, the run, the day and the two errors, and
the file records the steps and why (``about: fit: steps, limited``): where the structure cannot
fit a day, the fit says so. ``--acceptance none`` writes the raw fit; a warning then names each run
(and its day) that the fit leaves worse than the starting model in surge or yaw rate (the file:
``about: fit: worse_than_base``).

``--acceptance by-day`` (logs of more than one day): each group of laws moves from the starting
model all the way or not at all, only if every training day accepts it (``tools.sysid_accept``):
fitted without that day, it makes no run of the day worse in its axis, and fitted on every day it
trades no run away. A refused group stays at the starting model; a warning names the group, the
day, the run and the two errors, and the file records them (``about: fit: refused``). The yaw and
sway laws are refused as well where, fitted, they make straight running unstable at a speed the
boat can reach (``tools.sysid_checks``), which no held-out day may have driven; with
``--acceptance none`` such a fit is written with a warning. Not the default: it keeps at the
starting model whatever a held-out day refuses (on the dev days, everything).

``--calibrate`` is a day's calibration: only the day-to-day parameters (``tools.sysid.CALIBRATION``:
the jet's thrust scale, or ``--fit``) are fitted, on the hull of ``--model``, from the
first ``--span`` seconds of the LOGs in the order given (the first minutes of a new day); the rest
of those logs is scored as held out, against the base model. The written file records its base
and span (``about: calibration:``), which ``marv replay`` and ``marv estimate`` report.

The table gives, per log, the open-loop scores of ``marv replay``
(rms_u m/s, rms_r deg/s over the whole run), each log scored with its day's model when there
is one. Exit status: 0 written, 1 a fit that failed or is unphysical (nothing written), 2 bad
input.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list of model parameters")
    return names


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 2.0 <= value <= 120.0:
        raise argparse.ArgumentTypeError(f"expected a window length in [2, 120] s, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logs", nargs="+", metavar="LOG", help="sea-trial CSV, ROS 2 bag folder or signal log to fit on")
    parser.add_argument("--out", required=True, metavar="FILE", help="model file to write (YAML)")
    parser.add_argument("--fit", type=_names, metavar="P1,P2,...",
                        help="parameters to fit (default: drag d1-d3, k_ft, throttle_idle_pct, x_rr, n0, n1, "
                             "n_u, k_yaw, k_mr, steering_bias_deg, y0, y1, k_sway, the sway-yaw coupling y_ur, "
                             "n_uv and the planing hump x_hump, u_hump, w_hump; and the reverse bucket k_rev, "
                             "k_rev_thr, k_yaw_rev, steering_bias_rev_deg when a log uses the reverse lever)")
    parser.add_argument("--model", metavar="FILE", help="starting model file (default: the thesis model)")
    parser.add_argument("--thesis-compare", action="store_true",
                        help="also score the thesis parameters in the table, with the change in %%")
    parser.add_argument("--check", nargs="+", default=[], metavar="LOG",
                        help="held-out logs: scored in the table, not used for the fit")
    parser.add_argument("--start", type=float, metavar="S", help="use each log from this time (s)")
    parser.add_argument("--end", type=float, metavar="S", help="use each log up to this time (s)")
    parser.add_argument("--objective", choices=("open-loop", "windows", "both"), default="open-loop",
                        help="what is fitted: the open-loop replay of each whole log from its logged start, "
                             "scored as marv replay scores it (default), restarted windows of --window s, "
                             "or both at once")
    parser.add_argument("--per-day", type=_names, default=[], metavar="P1,P2,...",
                        help="fitted parameters that get one value per day of logging (e.g. k_ft,steering_bias_deg): "
                             "each day's model is also written, as FILE with the date before the suffix, and FILE "
                             "gets the one value of each that fits all days best")
    parser.add_argument("--weighting", choices=("samples", "runs"),
                        help="samples (default): every logged sample counts the same; runs: every run the same, as "
                             "its error relative to the starting model's, with a penalty on a run made worse (no "
                             "run traded for the others, but slower to converge: half of --max-evals goes to a "
                             "sample-weighted start)")
    parser.add_argument("--calibrate", action="store_true",
                        help="a day's calibration: fit only the jet's thrust scale k_ft (or --fit) on the hull "
                             "of --model, from the first --span s of the LOGs")
    parser.add_argument("--span", type=float, metavar="S",
                        help="with --calibrate: calibrate on the first S seconds of driving across the LOGs in the "
                             "order given; the rest is scored as held out (default: all of them)")
    parser.add_argument("--acceptance", choices=("shrink", "by-day", "none"), default="shrink",
                        help="shrink (default): each group of laws (surge; yaw and sway; bucket) moves from the "
                             "starting model toward the fit only as far (0, 25, 50, 75 or 100 %%) as, fitted without "
                             "each training day in turn, it makes no run of that day worse in surge or yaw rate, and "
                             "fitted on every day leaves no run worse; by-day: a group moves all the way or not at "
                             "all, only if every held-out day accepts it; none: the raw fit, every parameter at "
                             "once (by-day and shrink: a third of --max-evals per held-out day)")
    parser.add_argument("--window", type=_seconds, default=15.0, metavar="S",
                        help="length of the restarted replay windows with --objective windows (s, default 15)")
    parser.add_argument("--max-evals", type=int, default=400, metavar="N",
                        help="limit on simulated evaluations of all windows (default 400)")
    parser.add_argument("--steering", choices=("measured", "cmd"), default="measured",
                        help="steering input: the measured angle, or steering_cmd through the NCU model")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from marv_autopilot.app.outputs import check_file
    from marv_autopilot.core.model import THESIS_MODEL, VesselModel
    from marv_autopilot.files.logs import load_log
    from marv_autopilot.files.modelfile import load_model, save_model
    from marv_autopilot.tools import sysid
    from marv_autopilot.tools.sysid_accept import AcceptedFit, ShrunkFit, fit_by_day, fit_shrunk
    from marv_autopilot.tools.sysid_checks import directional_warning
    from sitl.trial_replay import prepare_inputs, replay_segment, reverse_input, simulate

    def uses_reverse(seg) -> bool:
        return any(x > 0.0 for x in reverse_input(seg))

    def fail(message: str) -> int:
        print(f"marv sysid: error: {message}", file=sys.stderr)
        return 2

    if args.max_evals < 1:
        return fail("--max-evals must be >= 1")
    args.weighting = args.weighting or "samples"
    if args.calibrate and not args.model:
        return fail("--calibrate needs --model HULL (the shipped hull to calibrate, e.g. params/marv_fitted.yaml)")
    if args.calibrate and args.per_day:
        return fail("--calibrate fits one day; --per-day is for fits over several days")
    if args.span is not None and not (args.calibrate and args.span > 0):
        return fail("--span S needs --calibrate and S > 0 s")
    try:
        check_file(args.out, "--out")   # before the fit, not after it
        base = load_model(args.model) if args.model else THESIS_MODEL
        train = [load_log(p, args.start, args.end) for p in args.logs]
        check = [load_log(p, args.start, args.end) for p in args.check]
        if args.span is not None:
            train, rest = split_span(train, args.span)
            check = rest + check
        default = sysid.CALIBRATION if args.calibrate else sysid.default_fit(any(uses_reverse(seg) for seg in train))
        names = sysid.check_names(args.fit or default)
        if set(args.per_day) - set(names):
            raise ValueError(f"--per-day {', '.join(sorted(set(args.per_day) - set(names)))}: not among the "
                             "fitted parameters")
        prepared = {}
        days: dict[str, str] = {}
        windows = []
        forward_s = 0.0
        reversing: set[str] = set()
        for seg in train:
            key = f"{seg.name}#{len(prepared)}"
            inp = prepare_inputs(seg, args.steering)
            prepared[key] = inp
            if uses_reverse(seg):
                reversing.add(key)
            day = sysid.day_of(seg["unix_time"]) if "unix_time" in seg else ""
            days[key] = day
            state = inp.state.copy()
            if args.calibrate:   # the bucket's thrust says nothing of the day's forward thrust scale
                reversing = np.array(inp.reverse) > 0.0
                state[reversing] = np.nan
                driving = ~reversing & (np.array(inp.throttle) > FORWARD_PCT) & np.isfinite(state).all(axis=1)
                forward_s += inp.ts * np.count_nonzero(driving)
            complete = np.isfinite(state).all(axis=1)
            if args.objective != "windows" and complete[:-1].any():
                windows.append(sysid.whole_run(key, state, int(np.argmax(complete)), day))
            if args.objective == "open-loop":
                continue
            raw = seg["throttle_cmd"] if "throttle_cmd" in seg else np.full(len(state), np.nan)
            state[~np.isfinite(raw)] = np.nan          # no throttle logged: the input is unknown there
            found = sysid.make_windows(key, state, inp.ts, args.window, group=day)
            if not found:
                print(f"marv sysid: warning: {seg.name}: no complete {args.window:g} s window, not used",
                      file=sys.stderr)
            windows += found
        if args.calibrate and forward_s < MIN_FORWARD_S:
            raise ValueError(f"only {forward_s:.0f} s of forward driving (throttle above {FORWARD_PCT:g} %, bucket up) "
                             f"to calibrate on, {MIN_FORWARD_S:g} s needed: the forward thrust scale cannot be "
                             "calibrated from reversing or idling; give a stretch of forward driving")
    except (OSError, ValueError, TypeError) as exc:
        return fail(str(exc))
    if not windows:
        return fail("no usable window in the given logs")

    def sim(model: VesselModel, window: sysid.Window) -> np.ndarray:
        try:
            return simulate(prepared[window.source], model, window.start, window.stop)
        except (ValueError, OverflowError):        # the hull ran away: a large error, not a crash
            return np.full((window.stop - window.start, 6), np.nan)

    total_s = sum((w.stop - w.start - 1) * prepared[w.source].ts for w in windows)
    what = {"open-loop": "open-loop runs", "windows": "windows", "both": "open-loop runs and windows"}[args.objective]
    print(f"fitting {', '.join(names)} on {len(windows)} {what} ({total_s:.0f} s of data)", file=sys.stderr)
    n_days = len({w.group for w in windows})
    acceptance = "none" if args.calibrate else args.acceptance
    by_day = acceptance == "by-day" and n_days > 1
    held_out = acceptance in ("by-day", "shrink") and n_days > 1
    if held_out:
        print(f"each group of laws first fitted without each of the {n_days} days and scored on it "
              f"(at most {args.max_evals // 3} evaluations each)", file=sys.stderr)

    def fit(start, data, simulate, fitted, max_nfev, progress):
        return sysid.fit_model(start, data, simulate, fitted, max_nfev=max_nfev, progress=progress,
                               per_group=[n for n in args.per_day if n in fitted],
                               balance=start if args.weighting == "runs" else None)

    total = args.max_evals + (n_days * (args.max_evals // 3) if held_out else 0)
    with tqdm(total=total, desc="sysid", disable=args.no_progress, file=sys.stderr,
              bar_format="{desc}: eval {n}/{total} {bar} [{elapsed}<{remaining}]") as bar:
        try:
            if by_day:
                accepted = fit_by_day(base, windows, sim, names, args.max_evals, reversing,
                                      lambda n: bar.update(1), fit)
            elif acceptance == "shrink":
                accepted = fit_shrunk(base, windows, sim, names, args.max_evals, reversing,
                                      lambda n: bar.update(1), fit)
            else:
                accepted = AcceptedFit(result=fit(base, windows, sim, names, args.max_evals, lambda n: bar.update(1)),
                                       accepted=(), refusals=(), untested=(), nfev=0)
            result = accepted.result
        except (ValueError, FloatingPointError) as exc:
            print(f"marv sysid: fit failed: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            bar.close()
            print(f"marv sysid: interrupted after {bar.n} of at most {bar.total} evaluations; "
                  f"nothing written ({args.out} untouched)", file=sys.stderr)
            return 130
    models = {"": result.model, **result.groups}
    problems = [f"{day or 'mean'}: {p}" for day, m in models.items() for p in sysid.physical_problems(m)]
    for day, m in models.items() if acceptance == "none" else ():     # refused or held back otherwise
        warning = directional_warning(day or "the fitted model", m, base)
        if warning is not None:
            print(f"marv sysid: warning: {warning}", file=sys.stderr)
    units = ("squared error relative to the starting model, per run" if args.weighting == "runs"
             else "mean squared error in units of 0.5 m/s, 3 deg/s")
    if result.names:
        print(f"cost ({units}): {result.cost_start:.3f} -> {result.cost:.3f} after {result.nfev} evaluations "
              f"({result.status})")
    else:
        print(f"cost: unchanged ({result.status})")
    shrunk = isinstance(accepted, ShrunkFit)
    for r in accepted.limits if shrunk else accepted.refusals:   # what held a group back
        print(f"marv sysid: warning: {r.warning()}", file=sys.stderr)
    if shrunk:
        print("moved from the starting model toward that fit: "
              + ", ".join(f"{g} {step:.0%}" for g, step in accepted.steps.items())
              + (f"; untested (no other day to judge it): {', '.join(accepted.untested)}" if accepted.untested else "")
              + f" ({accepted.nfev} evaluations in all)")
    if by_day:
        refused = sorted({r.group for r in accepted.refusals})
        print(f"accepted by every held-out day: {', '.join(accepted.accepted) or 'nothing'}"
              + (f"; kept at the starting model: {', '.join(refused)}" if refused else "")
              + (f"; untested (no other day to judge it): {', '.join(accepted.untested)}" if accepted.untested else "")
              + f" ({accepted.nfev} evaluations in all)")
    width = max(map(len, names))
    for n in names:
        print(f"  {n:<{width}}  {getattr(base, n):>10.4g} -> {getattr(result.model, n):>10.4g}")
    for day, m in result.groups.items():
        print(f"  {day or 'no date'}: " + ", ".join(f"{n} {getattr(m, n):.4g}" for n in result.per_group))
    if problems:
        print(f"marv sysid: fitted model is unphysical, not written: {'; '.join(problems)}", file=sys.stderr)
        return 1
    models = {day: sysid.with_design_constants(m, THESIS_MODEL) for day, m in models.items()}
    model = models[""]
    worse = sysid.worse_runs(base, lambda w: models.get(w.group, model) if result.groups else model, windows, sim)
    for source, day, axis, before, after in worse:
        what = "surge rms %.2f m/s" % after if axis == "u" else "yaw-rate rms %.1f deg/s" % after
        was = "%.2f" % before if axis == "u" else "%.1f" % before
        print(f"marv sysid: warning: {day or 'undated'} {source.rpartition('#')[0]}: {what}, worse than the "
              f"starting model's {was}: the model's structure cannot fit this run together with the others"
              + ("" if args.calibrate or args.per_day else " (a day's calibration, --calibrate or --per-day, may)"),
              file=sys.stderr)
    print("controller design constants: " + ", ".join(
        f"{n} {getattr(THESIS_MODEL, n):.5g} -> {getattr(model, n):.5g}" for n in ("X_u_lin", "N_r_lin", "F_k", "F_ss")))

    def model_for(seg) -> VesselModel:       # a log of a fitted day is scored with that day's model
        day = sysid.day_of(seg["unix_time"]) if "unix_time" in seg else ""
        return models.get(day, model) if result.groups else model

    out = Path(args.out)
    targets = [out] + [out.with_name(f"{out.stem}.{day}{out.suffix}") for day in models if day]
    written: list[Path] = []
    try:   # the files first, so that the fit is kept whatever happens to the table
        about = _about(args, result.names, worse, accepted, shrunk)
        for path, m in zip(targets, [model] + [m for day, m in models.items() if day]):
            save_model(m, path, about)
            written.append(path)
    except (OSError, KeyboardInterrupt) as exc:
        why = exc.strerror or exc if isinstance(exc, OSError) else "interrupted"
        done = f"; wrote {', '.join(map(str, written))}" if written else "; nothing written"
        print(f"marv sysid: error: {targets[len(written)]}: {why}{done}", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 1
    print(f"wrote {', '.join(map(str, written))}")
    try:
        reference = ("base", base) if args.calibrate else ("thesis", THESIS_MODEL) if args.thesis_compare else None
        _table(train, check, model_for, reference, args.steering, replay_segment)
    except KeyboardInterrupt:
        print("marv sysid: interrupted while scoring; the model files are written", file=sys.stderr)
        return 130
    return 0


def split_span(segments: list, span_s: float) -> tuple[list, list]:
    """The first ``span_s`` seconds of driving across ``segments`` in order, and the rest.

    A log the span ends in is cut there; a remainder under ``MIN_REST_S`` is dropped (too short
    to score) and so is a calibration piece that short (too short to fit).
    """
    used, rest, left = [], [], span_s
    for seg in segments:
        length = float(seg.t[-1] - seg.t[0])
        if left >= length:
            used.append(seg)
        elif left >= MIN_REST_S:
            used.append(seg.window(None, float(seg.t[0]) + left))
            if length - left >= MIN_REST_S:
                rest.append(seg.window(float(seg.t[0]) + left, None))
        else:
            rest.append(seg)
        left = max(0.0, left - length)
    if not used:
        raise ValueError(f"--span {span_s:g} s: shorter than {MIN_REST_S:g} s of the first log; "
                         "nothing to calibrate on")
    return used, rest


FORWARD_PCT = 5.0
"""Throttle (%) above which a sample counts as forward driving for a calibration."""
MIN_FORWARD_S = 10.0
"""Least forward driving (s) a calibration needs."""
MIN_REST_S = 10.0
"""Shortest piece of a log ``--span`` keeps for calibrating or for scoring (s)."""


def _about(args: argparse.Namespace, names, worse: list, accepted, shrunk: bool) -> dict:
    """Where the written model came from: the ``about:`` mapping of its file."""
    logs = [Path(p).name for p in args.logs]
    if args.calibrate:
        return {"calibration": {"base": args.model, "fitted": list(names), "logs": logs, "span_s": args.span}}
    return {"fit": {"base": args.model or "thesis", "fitted": list(names), "logs": logs, "weighting": args.weighting,
                    "worse_than_base": [f"{day} {src.rpartition('#')[0]} {axis}" for src, day, axis, _, _ in worse],
                    "acceptance": args.acceptance,
                    **({"steps": dict(accepted.steps), "limited": [r.record() for r in accepted.limits]}
                       if shrunk else {"refused": [r.record() for r in accepted.refusals]}),
                    "untested": list(accepted.untested)}}


def _table(train: list, check: list, fitted_for, reference, steering: str, replay) -> None:
    """Per-log open-loop scores as ``marv replay`` reports them, fitted (and reference) parameters.

    ``reference`` is None or (label, model): the thesis with --thesis-compare, the base model of a
    calibration."""
    head = f"{'log':<36} {'use':<5} {'rms_u fit':>9} {'rms_r fit':>9}"
    if reference is not None:
        label, thesis = reference
        head += f" {'rms_u ' + label:>12} {'rms_r ' + label:>12} {'du %':>6} {'dr %':>6}"
    print(head)
    for use, segs in (("fit", train), ("check", check)):
        for seg in segs:
            f = _scores(replay, seg, fitted_for(seg), steering)
            line = f"{seg.name:<36} {use:<5} {f['rms_u']:>9.3f} {f['rms_r']:>9.2f}"
            if reference is not None:
                t = _scores(replay, seg, thesis, steering)

                def change(a: float, b: float) -> float:
                    return 100.0 * (a - b) / b if b > 0 and math.isfinite(a) else float("nan")

                line += (f" {t['rms_u']:>12.3f} {t['rms_r']:>12.2f} {change(f['rms_u'], t['rms_u']):>6.0f}"
                         f" {change(f['rms_r'], t['rms_r']):>6.0f}")
            print(line)


def _scores(replay, seg, model, steering: str) -> dict:
    """``marv replay``'s scores, NaN where the model runs away on this log (a fit can be unstable
    on a log it never saw; the table says so rather than failing)."""
    try:
        return replay(seg, model, steering=steering)
    except (ValueError, OverflowError):
        return {"rms_u": float("nan"), "rms_r": float("nan")}
