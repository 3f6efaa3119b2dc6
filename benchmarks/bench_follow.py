"""The FOLLOW benchmark: how well the WaveRunner keeps its station behind the simulated lead boat.

In lockstep SITL (``marv sitl --lead``) the lead rescue boat sails ``missions/lead/straight.waypoints``
or ``turns90.waypoints`` (600 m legs joined by 90 deg turns, starboard and port) at 5, 8 and 12 m/s;
its base-station unit reports at 5 Hz over a radio with 200 ms latency. The boat starts 30 m astern
of it and follows in FOLLOW with the default offsets (it keeps the 30 m it had on entering).
Printed per run: the offset error (boat to its station beside the lead's TRUE position, FOLLOW's
own rule) RMS and 95th percentile from ``--warmup`` s on (the catching up after both boats start
from rest is left out), its along- and across-track RMS, and the smallest true separation over the
whole run (against MARV_FOLL_SEP). Calm water, then a moderate sea: 0.5 m/s current, 8 m/s wind,
Hs 0.5 m waves (directions from ``--seed``). Goals (issue #20): RMS < 2 m straight at 8 m/s in calm,
< 5 m through the turns, separation never below MARV_FOLL_SEP.

The hull is the fitted model (``params/marv_fitted.yaml``, which has the bucket) unless ``--model``;
to follow a 12 m/s lead the boat may use more throttle and speed than the conservative defaults,
and it is told the radio's latency (``PARAMS``, printed).

    .venv/bin/python benchmarks/bench_follow.py [--speeds 5 8 12] [--warmup 60] [--seed 1] [--param FOLL_POS_P=0.3]
"""

from __future__ import annotations

import argparse
import random
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FITTED = ROOT / "params" / "marv_fitted.yaml"
LEAD = ROOT / "missions" / "lead"
CURRENT, WIND, HS, TP = 0.5, 8.0, 0.5, 4.0     # m/s, m/s, m, s
RATE_HZ, LATENCY_S = 5.0, 0.2
PARAMS = {"MARV_THR_MAX": 80.0, "MARV_SPEED_MAX": 15.0, "MARV_FOLL_LAT": LATENCY_S}
"""More throttle and speed than the conservative defaults (a 12 m/s lead), and the radio's known latency
(a one-way link's timestamps cannot show it); ``--param`` changes or adds to these."""
TURNS_PASSED = 3   # the turning runs last until the lead is past this many corners (600 m apart)


def sea(moderate: bool, seed: int) -> dict:
    if not moderate:
        return {}
    rng = random.Random(seed)
    return {"current": (CURRENT, rng.uniform(0.0, 360.0)), "wind": (WIND, rng.uniform(0.0, 360.0)),
            "waves": (HS, TP, rng.uniform(0.0, 360.0))}


def duration(manoeuvre: str, speed: float, warmup: float) -> float:
    """Long enough to score a minute of straight running, or to pass TURNS_PASSED corners."""
    if manoeuvre == "straight":
        return warmup + 60.0
    return (600.0 * TURNS_PASSED + 150.0) / speed + 20.0


def run(manoeuvre: str, speed: float, moderate: bool, args: argparse.Namespace) -> dict:
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    sitl = Sitl(SitlOptions(lead=str(LEAD / f"{manoeuvre}.waypoints"), lead_speed=speed, lead_rate=RATE_HZ,
                            lead_latency=LATENCY_S, follow_warmup=args.warmup, auto=True, speedup=0,
                            mavlink=[], seed=args.seed, model_file=args.model, params=args.params,
                            duration=duration(manoeuvre, speed, args.warmup), **sea(moderate, args.seed)))
    try:
        report = sitl.run()
        report["sep_limit_m"] = sitl.params["MARV_FOLL_SEP"]
    finally:
        sitl.close()
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[5.0, 8.0, 12.0])
    ap.add_argument("--manoeuvres", nargs="+", default=["straight", "turns90"])
    ap.add_argument("--warmup", type=float, default=60.0, help="s of the run before the offset error counts")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--model", default=str(FITTED))
    ap.add_argument("--calm-only", action="store_true")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="besides PARAMS")
    args = ap.parse_args()
    args.params = dict(PARAMS)
    for item in args.param:
        name, _, value = item.partition("=")
        args.params[name] = float(value)
    print(f"FOLLOW: lead reports {RATE_HZ:g} Hz, {LATENCY_S * 1000:.0f} ms latency; boat "
          f"{Path(args.model).name}, {', '.join(f'{k} {v:g}' for k, v in args.params.items())}; error from {args.warmup:g} s")
    print(f"{'sea':9s} {'manoeuvre':9s} {'lead m/s':>8s} {'RMS m':>7s} {'p95 m':>7s} {'along':>7s} {'across':>7s} "
          f"{'min sep m':>9s} {'limit':>5s} {'wall s':>6s}  notes")
    failures = []
    for moderate in ([False] if args.calm_only else [False, True]):
        for manoeuvre in args.manoeuvres:
            for speed in args.speeds:
                wall = time.monotonic()
                r = run(manoeuvre, speed, moderate, args)
                wall = time.monotonic() - wall
                name = "moderate" if moderate else "calm"
                notes = [r["failure"]] if r["failure"] else []
                goal = 2.0 if manoeuvre == "straight" else 5.0
                if (manoeuvre != "straight" or (speed == 8.0 and not moderate)) and r["follow_err_rms_m"] >= goal:
                    notes.append(f"RMS goal < {goal:g} m missed")
                if r["follow_sep_min_m"] < r["sep_limit_m"]:
                    notes.append("closer than MARV_FOLL_SEP")
                failures += [f"{name} {manoeuvre} {speed:g}: {n}" for n in notes]
                print(f"{name:9s} {manoeuvre:9s} {speed:8.0f} {r['follow_err_rms_m']:7.2f} {r['follow_err_p95_m']:7.2f} "
                      f"{r['follow_along_rms_m']:7.2f} {r['follow_across_rms_m']:7.2f} {r['follow_sep_min_m']:9.1f} "
                      f"{r['sep_limit_m']:5.0f} {wall:6.1f}  {'; '.join(notes)}", flush=True)
    print("goals met" if not failures else f"goals missed: {len(failures)} ({'; '.join(failures)})")


if __name__ == "__main__":
    main()
