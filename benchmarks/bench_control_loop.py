"""Control-loop timing at 50 Hz in real time: tick period p50/p99, jitter and CPU share.

Runs the full SITL (simulated boat, DbW bus, INS bytes, autopilot, MAVLink telemetry) on the
real-time clock and timestamps every control tick with the wall clock.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=30.0, help="seconds of real time (default 30)")
    args = ap.parse_args()
    sitl = Sitl(SitlOptions(auto=True, speedup=1.0, duration=args.duration, mavlink=["udpout:127.0.0.1:14595"]))
    stamps: list[float] = []
    control = sitl.stack.control

    def timed_control(t: float):
        stamps.append(time.perf_counter())
        return control(t)

    sitl.stack.control = timed_control
    cpu0, wall0 = time.process_time(), time.perf_counter()
    sitl.run()
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    sitl.close()
    periods = np.diff(stamps) * 1000.0
    target = 1000.0 / sitl.params["MARV_LOOP_HZ"]
    print(f"control ticks {len(stamps)} over {wall:.1f} s (target period {target:.1f} ms)")
    print(f"period_p50_ms {np.percentile(periods, 50):.2f}  period_p99_ms {np.percentile(periods, 99):.2f}  "
          f"period_max_ms {periods.max():.2f}  jitter_p99_ms {np.percentile(np.abs(periods - target), 99):.2f}")
    print(f"cpu_share {100.0 * cpu / wall:.1f} %")


if __name__ == "__main__":
    main()
