"""What online thrust adaptation buys: the default mission with the simulated jet 30 % off the model.

In lockstep SITL the shipped thesis course is flown with the autopilot's model as declared and
the simulated hull's jet thrust scaled by 0.7, 1.0 and 1.3 (``--plant-thrust``): a thrust model
error of -30 %, none and +30 %. Each plant is flown with the surge feed-forward off and the
adaptation off (the LQR integrator alone), the feed-forward on without adaptation, and both on
(the defaults). Printed per run: speed-tracking RMS (true surge speed against the shaped
reference the surge loop tracks), cross-track error RMS, mission time, the thrust scale control
ended with and the EKF's last estimate of it, and how often the LQR was re-synthesised.

    .venv/bin/python benchmarks/bench_adaptation.py [--seed 0] [--plants 0.7,1.0,1.3]
"""

from __future__ import annotations

import argparse
import time

CONFIGS = (("integrator only", {"MARV_U_FF": 0, "MARV_ADAPT": 0}),
           ("feed-forward", {"MARV_U_FF": 1, "MARV_ADAPT": 0}),
           ("feed-forward + adaptation", {"MARV_U_FF": 1, "MARV_ADAPT": 1}))


def fly(plant: float, params: dict, seed: int) -> dict:
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    sitl = Sitl(SitlOptions(auto=True, speedup=0, until_done=True, max_duration=1200.0, seed=seed, mavlink=[],
                            params=params, plant_thrust=plant))
    try:
        report = sitl.run()
        stack = sitl.stack
        report["scale"] = stack.adaptation.scale
        report["estimate"] = stack.navigator.ekf.thrust_scale()[0]
        report["resyntheses"] = stack.vehicle.helm.autopilot.resyntheses
        return report
    finally:
        sitl.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plants", default="0.7,1.0,1.3", help="plant thrust scales, comma-separated")
    args = ap.parse_args()
    plants = [float(p) for p in args.plants.split(",")]
    t0 = time.monotonic()
    print(f"{'plant thrust':>12} {'control':<26} {'speed RMS m/s':>13} {'XTE RMS m':>9} {'time s':>7} "
          f"{'scale':>5} {'EKF est':>7} {'resynth':>7}")
    for plant in plants:
        for name, params in CONFIGS:
            r = fly(plant, params, args.seed)
            done = f"{r['completion_time_s']:7.1f}" if r["completed"] else "    DNF"
            print(f"{plant:12.2f} {name:<26} {r['speed_err_rms_mps']:13.3f} {r['xte_rms_m']:9.2f} {done} "
                  f"{r['scale']:5.2f} {r['estimate']:7.2f} {r['resyntheses']:7d}", flush=True)
    print(f"({time.monotonic() - t0:.0f} s wall, seed {args.seed}, lockstep SITL, the shipped thesis course)")


if __name__ == "__main__":
    main()
