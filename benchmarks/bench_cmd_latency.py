"""MAVLink command to CAN frame latency: a mode change by a pymavlink GCS until cmdSteeringACU shows it.

The SITL runs in real time; a GCS flips the armed boat between AUTO and HOLD with
MAV_CMD_DO_SET_MODE; a second listener on the SITL's CAN channel times the first 33 frame whose
throttle reflects the new mode (zero in HOLD, non-zero in AUTO).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pymavlink import mavutil

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.wire import dbc
from sitl.canbus import SimBus

AUTO, HOLD = 10, 4


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=20)
    args = ap.parse_args()
    port = 14593
    sitl = Sitl(SitlOptions(auto=True, speedup=1.0, mavlink=[f"udpin:127.0.0.1:{port}"]))
    listener = SimBus(sitl.channel)
    sitl.start()
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    latencies: list[float] = []
    try:
        deadline = time.monotonic() + 60
        while not sitl.vehicle.armed and time.monotonic() < deadline:
            gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
            time.sleep(0.2)
        time.sleep(5.0)                                   # under way in AUTO
        mode = HOLD
        for _ in range(args.trials):
            while listener.recv(timeout=0) is not None:   # forget old frames
                pass
            t0 = time.perf_counter()
            gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0)
            while time.perf_counter() - t0 < 3.0:
                msg = listener.recv(timeout=0.5)
                if msg is None or msg.arbitration_id != dbc.CMD_STEERING_ACU:
                    continue
                aps = dbc.decode_steering(bytes(msg.data))[0]
                if (mode == HOLD and aps == 0.0) or (mode == AUTO and aps > 0.0):
                    latencies.append((time.perf_counter() - t0) * 1000.0)
                    break
            mode = AUTO if mode == HOLD else HOLD
            time.sleep(1.0)
    finally:
        sitl.close()
        listener.shutdown()
    lat = np.array(latencies)
    print(f"trials {args.trials}, answered {len(lat)}")
    if len(lat):
        print(f"latency_p50_ms {np.percentile(lat, 50):.1f}  latency_p99_ms {np.percentile(lat, 99):.1f}  "
              f"max_ms {lat.max():.1f}")


if __name__ == "__main__":
    main()
