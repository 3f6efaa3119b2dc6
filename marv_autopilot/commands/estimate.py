"""``marv estimate SEGMENT.csv``: run the navigation estimator on a logged sea-trial segment."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("segment", help="sea-trial segment CSV, ROS 2 bag folder or signal log")
    parser.add_argument("--start", type=float, default=None, metavar="S", help="window start (s after the log's start)")
    parser.add_argument("--end", type=float, default=None, metavar="S", help="window end (s after the log's start)")
    parser.add_argument("--gnss-outage", metavar="START:DURATION",
                        help="mask GNSS (INS position/velocity) from START for DURATION seconds")
    parser.add_argument("--gnss-hz", type=float, default=5.0, help="rate of the stand-in GNSS fixes (default 5)")
    parser.add_argument("--model", metavar="FILE",
                        help="vessel model file (YAML/JSON), e.g. a day's calibration from marv sysid --calibrate; "
                             "default: the thesis model")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override an estimation parameter (repeatable)")
    parser.add_argument("--json", action="store_true", help="print the full result as JSON")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from marv_autopilot.core.model import THESIS_MODEL
    from marv_autopilot.core.params import ParamStore
    from marv_autopilot.files.logs import load_log
    from marv_autopilot.files.modelfile import describe_identity, load_model, model_identity
    from marv_autopilot.tools.estimator_replay import Outage, run_segment
    try:
        outage = Outage.parse(args.gnss_outage) if args.gnss_outage else None
        if not 0.1 <= args.gnss_hz <= 100:
            raise ValueError(f"--gnss-hz {args.gnss_hz:g}: expected 0.1..100")
        model = load_model(args.model) if args.model else THESIS_MODEL
        params = ParamStore()
        for item in args.param:
            name, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"--param {item!r}: expected NAME=VALUE")
            params.set(name.strip(), value, persist=False)
        segment = load_log(args.segment, args.start, args.end)
        result = {"model": model_identity(args.model)} | run_segment(segment, params, model, outage, args.gnss_hz)
    except (ValueError, KeyError, FileNotFoundError, OSError) as exc:
        print(f"marv estimate: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(describe_identity(result["model"]))
    print(f"{result['segment']}: fallback tracking rms {_f(result['position_rms_m'])} m "
          f"(max {_f(result['position_max_m'])} m), heading rms {_f(result['heading_rms_deg'])} deg")
    if outage:
        print(f"  GNSS outage {outage.start:g}+{outage.duration:g} s: drift {_f(result['drift_at_10s_m'])} m at 10 s, "
              f"{_f(result['drift_at_30s_m'])} m at 30 s, {_f(result['drift_end_m'])} m at the end "
              f"(claimed 1-sigma {_f(result['sigma_at_10s_m'])} / {_f(result['sigma_at_30s_m'])} m)")
    else:
        print("  GNSS outage: none requested, so no drift figures (--gnss-outage START:DURATION)")
    print(f"  source switches: {result['source_switches']} {result['switches']}; max published speed "
          f"{_f(result['max_speed_mps'])} m/s ({_f(result['speed_over_bound_max_mps'])} m/s over the model's bound)")
    shown = {"position_rms_m": "fallback tracking", "heading_rms_deg": "heading rms",
             "max_speed_mps": "max published speed", "drift_at_10s_m": "drift at 10 s",
             "drift_at_30s_m": "drift at 30 s", "drift_end_m": "drift at the end", "sigma_at_10s_m": "1-sigma at 10 s",
             "sigma_at_30s_m": "1-sigma at 30 s"}
    by_reason: dict[str, list[str]] = {}
    for key, label in shown.items():
        if key in result["why_na"]:
            by_reason.setdefault(result["why_na"][key], []).append(label)
    for why, figures in by_reason.items():
        print(f"  n/a ({', '.join(figures)}): {why}")
    return 0


def _f(x) -> str:
    return "n/a" if x is None else f"{x:.2f}"
