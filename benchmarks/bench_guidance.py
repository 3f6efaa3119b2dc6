"""The guidance benchmark: the thesis course in lockstep SITL with each law, calm and disturbed.

Each law (MARV_GUIDANCE 0 thesis, 1 LOS, 2 ILOS) flies ``missions/thesis_course.plan`` once in
calm water and once per seed with 0.5 m/s current, 8 m/s wind and Hs 0.5 m waves whose directions
are drawn from the seed, so every law meets the same seas. Runs go through the SITL's own
``step`` so that two figures the report lacks can be taken from the true state each control
tick: the speed error against the reference the surge loop actually tracks (after its rate limit
and prefilter; the report's figure is against the guidance's demand), and the closest approach to
each waypoint while it was the active one ("passed within radius"). Runs are independent and
deterministic; ``--jobs 2`` runs them in two spawned processes.

    .venv/bin/python benchmarks/bench_guidance.py [--seeds 5] [--jobs 2] [--param NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import random
import time

import numpy as np

LAWS = {0: "thesis", 1: "LOS", 2: "ILOS"}
CURRENT, WIND, HS, TP = 0.5, 8.0, 0.5, 4.0   # m/s, m/s, m, s
REAL_BOAT = ("real boat 2021-07-20 (thesis, 6-8 m/s wind)", 4.8, 10.0, 24.0, 1.5, 417.0)


def sea(seed: int) -> dict:
    """Current, wind and wave directions drawn from the seed (the same for every law)."""
    rng = random.Random(seed)
    return {"current": (CURRENT, rng.uniform(0.0, 360.0)), "wind": (WIND, rng.uniform(0.0, 360.0)),
            "waves": (HS, TP, rng.uniform(0.0, 360.0))}


def fly(job: tuple[int, int | None, dict[str, float]]) -> dict:
    """One course: law, seed (None = calm water) and extra parameters -> the figures of one row."""
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    law, seed, extra = job
    env = sea(seed) if seed is not None else {}
    sitl = Sitl(SitlOptions(auto=True, speedup=0, until_done=True, seed=seed or 0, mavlink=[],
                            params={"MARV_GUIDANCE": law, **extra}, **env))
    wps, radius = sitl.scorer.waypoints, sitl.params["WP_RADIUS"]
    closest = {s: math.inf for s in wps}
    wall0 = time.monotonic()
    try:
        while not sitl.done():
            sitl.step()
            out = sitl.output
            if sitl._k % sitl._control_every or out is None or not out.armed or out.mission_state != 3:
                continue
            north, east, _ = sitl.vessel.eta
            if out.mission_seq in wps:
                w = wps[out.mission_seq]
                closest[out.mission_seq] = min(closest[out.mission_seq], math.hypot(north - w[0], east - w[1]))
        report = sitl.report()
    finally:
        sitl.close()
    return {"law": law, "seed": seed, "completed": report["completed"],
            "reached": report["waypoints_reached"], "total": report["waypoints_total"],
            "passed": sum(1 for d in closest.values() if d <= radius),
            "outside": {s: round(d, 1) for s, d in closest.items() if d > radius},
            "xte_rms": report["xte_rms_m"], "xte_p95": report["xte_p95_m"], "xte_max": report["xte_max_m"],
            "speed_rms": report["speed_demand_err_rms_mps"], "track_rms": report["speed_err_rms_mps"],
            "time": report["completion_time_s"], "wall": time.monotonic() - wall0}


def table(rows: list[dict]) -> str:
    head = (f"{'law':7} {'sea':9} {'XTE rms':>8} {'p95':>6} {'max':>6} {'u err':>6} {'u trk':>6} "
            f"{'time s':>7} {'reached':>8} {'in R':>6}")
    lines = [head, "-" * len(head)]
    for r in rows:
        t = f"{r['time']:7.1f}" if r["time"] is not None else "   DNF "
        sea_name = "calm" if r["seed"] is None else f"seed {r['seed']}"
        lines.append(f"{LAWS[r['law']]:7} {sea_name:9} {r['xte_rms']:8.2f} {r['xte_p95']:6.1f} {r['xte_max']:6.1f} "
                     f"{r['speed_rms']:6.2f} {r['track_rms']:6.2f} {t} {r['reached']:>4}/{r['total']:<3} "
                     f"{r['passed']:>3}/{r['total']:<2}")
    wide = [f"{LAWS[r['law']]} {'calm' if r['seed'] is None else 'seed %d' % r['seed']}: {r['outside']}"
            for r in rows if r["outside"]]
    if wide:
        lines.append("closest approach outside the radius (mission seq: m): " + "; ".join(wide))
    return "\n".join(lines)


def summary(rows: list[dict]) -> str:
    """Mean figures per law over the disturbed seeds, and the default law against the thesis law."""
    lines = [f"{'law':7} {'sea':9} {'XTE rms':>8} {'p95':>6} {'max':>6} {'u err':>6} {'u trk':>6} {'time s':>7}"]
    means: dict[tuple[int, bool], dict] = {}
    for law in LAWS:
        for calm in (True, False):
            sel = [r for r in rows if r["law"] == law and (r["seed"] is None) == calm]
            if not sel:
                continue
            times = [r["time"] for r in sel if r["time"] is not None]
            m = {k: float(np.mean([r[k] for r in sel])) for k in ("xte_rms", "xte_p95", "xte_max", "speed_rms",
                                                                      "track_rms")}
            m["time"] = float(np.mean(times)) if len(times) == len(sel) else float("nan")
            means[(law, calm)] = m
            lines.append(f"{LAWS[law]:7} {'calm' if calm else 'mean dist':9} {m['xte_rms']:8.2f} {m['xte_p95']:6.1f} "
                         f"{m['xte_max']:6.1f} {m['speed_rms']:6.2f} {m['track_rms']:6.2f} {m['time']:7.1f}")
    name, rms, p95, mx, se, t = REAL_BOAT
    lines.append(f"{name}: XTE rms {rms} m, p95 {p95} m, max {mx} m, speed error rms {se} m/s, {t:.0f} s")
    for law in (1, 2):
        for calm in (True, False):
            if (law, calm) in means and (0, calm) in means:
                cut = 1.0 - means[(law, calm)]["xte_rms"] / means[(0, calm)]["xte_rms"]
                lines.append(f"{LAWS[law]} vs thesis ({'calm' if calm else 'disturbed'}): XTE rms {100 * cut:.0f} % lower, "
                             f"time {means[(law, calm)]['time'] - means[(0, calm)]['time']:+.1f} s")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="disturbed runs per law (seeds 1..N)")
    ap.add_argument("--laws", default="0,1,2", help="comma-separated MARV_GUIDANCE values")
    ap.add_argument("--jobs", type=int, default=2, help="processes (spawned); 1 runs in this one")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="extra parameter for every run (repeatable)")
    args = ap.parse_args()
    extra = {}
    for item in args.param:
        name, _, value = item.partition("=")
        extra[name.strip().upper()] = float(value)
    laws = [int(x) for x in args.laws.split(",")]
    jobs = [(law, seed, extra) for law in laws for seed in [None, *range(1, args.seeds + 1)]]
    t0 = time.monotonic()
    if args.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            rows = pool.map(fly, jobs, chunksize=1)
    else:
        rows = [fly(j) for j in jobs]
    print(table(rows))
    print()
    print(summary(rows))
    print(f"\n{len(rows)} runs in {time.monotonic() - t0:.0f} s wall; 'u err' is against the guidance's demand, "
          "'u trk' against the reference the surge loop tracks; 'in R' = waypoints passed within their "
          "acceptance radius while active" + (f"; params {extra}" if extra else ""))


if __name__ == "__main__":
    main()
