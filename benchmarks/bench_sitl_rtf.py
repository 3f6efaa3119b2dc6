"""Headless real-time factor of the full stack flying the thesis course (simulated s per wall s).

Full stack = simulated vessel, DbW units on the SITL's python-can bus, INS as sbgECom bytes, and
the autopilot (estimator, vehicle, CAN bridge, MAVLink endpoint sending telemetry over UDP),
in lockstep on one core. Prints the factor and where the time goes. The factor on CPU time is
the one to compare between changes: on a shared machine the wall clock also counts the others.
The run is repeated (a lockstep run is deterministic, so every repeat does the same work) and
the best and the median are printed: on a shared machine the others' load only ever adds time,
so the best is the closest to what the stack itself costs, and the median says how it usually goes.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import time

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions


def run_once(duration: float | None, prof: cProfile.Profile | None = None) -> tuple[dict, float, float]:
    """One run: its report and its wall and CPU seconds (building the stack is not timed)."""
    opts = SitlOptions(auto=True, speedup=0, until_done=duration is None, duration=duration,
                       mavlink=["udpout:127.0.0.1:14599"])
    sitl = Sitl(opts)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    if prof:
        prof.enable()
    report = sitl.run()
    if prof:
        prof.disable()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    sitl.close()
    return report, wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the whole course)")
    ap.add_argument("--repeat", type=int, default=3, help="runs (default 3)")
    ap.add_argument("--profile", action="store_true", help="one run, and the top functions by own time")
    args = ap.parse_args()
    prof = cProfile.Profile() if args.profile else None
    cpus, walls = [], []
    for _ in range(1 if prof else max(1, args.repeat)):
        report, wall, cpu = run_once(args.duration, prof)
        sim = report["sim_time_s"]
        walls.append(wall)
        cpus.append(cpu)
        print(f"sim_time_s {sim:.1f}  wall_s {wall:.2f}  cpu_s {cpu:.2f}  completed {report['completed']}  "
              f"waypoints {report['waypoints_reached']}/{report['waypoints_total']}", flush=True)
    print(f"real_time_factor {sim / statistics.median(walls):.1f}x median, {sim / min(walls):.1f}x best  "
          f"(on CPU time {sim / statistics.median(cpus):.1f}x median, {sim / min(cpus):.1f}x best; "
          f"{len(cpus)} runs)")
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(25)
        print(s.getvalue())


if __name__ == "__main__":
    main()
