"""``marv sysid``: fit the shared vessel model to logged runs and write it as a model file.

    marv sysid LOG... --out params/FILE.yaml [--fit d1,d2,...] [--objective open-loop|windows|both]
                      [--per-day P1,...] [--thesis-compare] [--check LOG...]

Each LOG is a sea-trial CSV, a ROS 2 bag folder or a MARV signal log (``load_log``). By default
the fit replays each whole log open loop from its first logged state, the very figure ``marv
replay`` reports, through the simulator (``sitl.trial_replay.simulate``); ``--objective windows`` fits
restarted windows of ``--window`` s instead, ``both`` the two at once (see
``marv_autopilot.tools.sysid``). The result is written with ``files.modelfile.save_model``, which ``marv sitl
--model FILE`` and the controller synthesis read; with ``--per-day`` each day's model is written
too (FILE.<date>.yaml) and FILE holds the shared hull with the per-day parameters refitted as one
value for all days. The table gives, per log, the open-loop scores of ``marv replay``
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
    from sitl.trial_replay import prepare_inputs, replay_segment, reverse_input, simulate

    def uses_reverse(seg) -> bool:
        return any(x > 0.0 for x in reverse_input(seg))

    def fail(message: str) -> int:
        print(f"marv sysid: error: {message}", file=sys.stderr)
        return 2

    if args.max_evals < 1:
        return fail("--max-evals must be >= 1")
    try:
        check_file(args.out, "--out")   # before the fit, not after it
        base = load_model(args.model) if args.model else THESIS_MODEL
        train = [load_log(p, args.start, args.end) for p in args.logs]
        names = sysid.check_names(args.fit or sysid.default_fit(any(uses_reverse(seg) for seg in train)))
        check = [load_log(p, args.start, args.end) for p in args.check]
        prepared = {}
        days: dict[str, str] = {}
        windows = []
        for seg in train:
            key = f"{seg.name}#{len(prepared)}"
            inp = prepare_inputs(seg, args.steering)
            prepared[key] = inp
            day = sysid.day_of(seg["unix_time"]) if "unix_time" in seg else ""
            days[key] = day
            if args.objective != "windows":
                windows.append(sysid.whole_run(key, inp.state, inp.first, day))
            if args.objective == "open-loop":
                continue
            state = inp.state.copy()
            raw = seg["throttle_cmd"] if "throttle_cmd" in seg else np.full(len(state), np.nan)
            state[~np.isfinite(raw)] = np.nan          # no throttle logged: the input is unknown there
            found = sysid.make_windows(key, state, inp.ts, args.window, group=day)
            if not found:
                print(f"marv sysid: warning: {seg.name}: no complete {args.window:g} s window, not used",
                      file=sys.stderr)
            windows += found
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
    with tqdm(total=args.max_evals, desc="sysid", disable=args.no_progress, file=sys.stderr,
              bar_format="{desc}: eval {n}/{total} {bar} [{elapsed}<{remaining}]") as bar:
        try:
            result = sysid.fit_model(base, windows, sim, names, max_nfev=args.max_evals,
                                     progress=lambda n: bar.update(1), per_group=args.per_day)
        except (ValueError, FloatingPointError) as exc:
            print(f"marv sysid: fit failed: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            bar.close()
            print(f"marv sysid: interrupted after {bar.n} of at most {args.max_evals} evaluations; "
                  f"nothing written ({args.out} untouched)", file=sys.stderr)
            return 130
    models = {"": result.model, **result.groups}
    problems = [f"{day or 'mean'}: {p}" for day, m in models.items() for p in sysid.physical_problems(m)]
    print(f"cost (mean squared error in units of 0.5 m/s, 3 deg/s): {result.cost_start:.3f} -> "
          f"{result.cost:.3f} after {result.nfev} evaluations ({result.status})")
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
    print("controller design constants: " + ", ".join(
        f"{n} {getattr(THESIS_MODEL, n):.5g} -> {getattr(model, n):.5g}" for n in ("X_u_lin", "N_r_lin", "F_k", "F_ss")))

    def model_for(seg) -> VesselModel:       # a log of a fitted day is scored with that day's model
        day = sysid.day_of(seg["unix_time"]) if "unix_time" in seg else ""
        return models.get(day, model) if result.groups else model

    out = Path(args.out)
    targets = [out] + [out.with_name(f"{out.stem}.{day}{out.suffix}") for day in models if day]
    written: list[Path] = []
    try:   # the files first, so that the fit is kept whatever happens to the table
        for path, m in zip(targets, [model] + [m for day, m in models.items() if day]):
            save_model(m, path)
            written.append(path)
    except (OSError, KeyboardInterrupt) as exc:
        why = exc.strerror or exc if isinstance(exc, OSError) else "interrupted"
        done = f"; wrote {', '.join(map(str, written))}" if written else "; nothing written"
        print(f"marv sysid: error: {targets[len(written)]}: {why}{done}", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 1
    print(f"wrote {', '.join(map(str, written))}")
    try:
        _table(train, check, model_for, THESIS_MODEL if args.thesis_compare else None, args.steering, replay_segment)
    except KeyboardInterrupt:
        print("marv sysid: interrupted while scoring; the model files are written", file=sys.stderr)
        return 130
    return 0


def _table(train: list, check: list, fitted_for, thesis, steering: str, replay) -> None:
    """Per-log open-loop scores as ``marv replay`` reports them, fitted (and thesis) parameters."""
    head = f"{'log':<36} {'use':<5} {'rms_u fit':>9} {'rms_r fit':>9}"
    if thesis is not None:
        head += f" {'rms_u thesis':>12} {'rms_r thesis':>12} {'du %':>6} {'dr %':>6}"
    print(head)
    for use, segs in (("fit", train), ("check", check)):
        for seg in segs:
            f = _scores(replay, seg, fitted_for(seg), steering)
            line = f"{seg.name:<36} {use:<5} {f['rms_u']:>9.3f} {f['rms_r']:>9.2f}"
            if thesis is not None:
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
