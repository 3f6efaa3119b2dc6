"""Headless real-time factor of the full stack flying the thesis course (simulated s per wall s).

Full stack = simulated vessel, DbW units on a python-can virtual bus, INS as sbgECom bytes, and
the autopilot (estimator, vehicle, CAN bridge, MAVLink endpoint sending telemetry over UDP),
in lockstep on one core. Prints the factor and where the time goes. The factor on CPU time is
the one to compare between changes: on a shared machine the wall clock also counts the others.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the whole course)")
    ap.add_argument("--profile", action="store_true", help="also print the top functions by own time")
    args = ap.parse_args()
    opts = SitlOptions(auto=True, speedup=0, until_done=args.duration is None, duration=args.duration,
                       mavlink=["udpout:127.0.0.1:14599"])
    sitl = Sitl(opts)
    prof = cProfile.Profile() if args.profile else None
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
    print(f"sim_time_s {report['sim_time_s']:.1f}  wall_s {wall:.2f}  cpu_s {cpu:.2f}  "
          f"completed {report['completed']}  waypoints {report['waypoints_reached']}/{report['waypoints_total']}")
    print(f"real_time_factor {report['sim_time_s'] / wall:.1f}x  (on CPU time {report['sim_time_s'] / cpu:.1f}x)")
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(25)
        print(s.getvalue())


if __name__ == "__main__":
    main()
