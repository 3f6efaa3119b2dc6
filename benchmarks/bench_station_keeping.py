"""The station-keeping benchmark: how well the boat holds home after RTL, and what SMART_RTL costs.

Station keeping: in lockstep SITL the boat sails the shipped thesis course for ``--out`` seconds,
is sent home (RTL), and from "Reached destination" on its true distance from home is sampled
every control tick for ``--hold`` seconds: RMS and maximum, the share of time beyond LOIT_RADIUS,
the throttle duty and the seconds with the reverse bucket down. Home is the first trusted fix,
taken before the boat moved: distances are the hull's true position from its start. Calm water, then 0.5 and 1.0 m/s
current with 8 m/s wind and Hs 0.5 m waves (directions drawn from ``--seed``).

Obstacle course: an island (a disc) lies between the last waypoint and home; the mission sails
round it. At the mission's end the boat is sent home by RTL (the straight line, through the
island) and, in a second run, by SMART_RTL (back along the path sailed). Printed: time and
distance from the command to "Reached destination", the closest approach to the island's
centre, and what SMART_RTL lost against RTL.

The hull is the fitted model (``params/marv_fitted.yaml``, which has the bucket) unless ``--model``.

    .venv/bin/python benchmarks/bench_station_keeping.py [--hold 600] [--seed 1] [--model FILE]
"""

from __future__ import annotations

import argparse
import math
import random
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FITTED = ROOT / "params" / "marv_fitted.yaml"
WIND, HS, TP = 8.0, 0.5, 4.0            # m/s, m, s
HOME = (57.6667, 11.8333)
ISLAND, ISLAND_R = (300.0, 0.0), 80.0   # centre (north, east) and radius, m
COURSE = [(0.0, 150.0), (300.0, 150.0), (600.0, 150.0), (600.0, 0.0)]   # round the island's east side


def sea(current: float, seed: int) -> dict:
    if current == 0.0:
        return {}
    rng = random.Random(seed)
    return {"current": (current, rng.uniform(0.0, 360.0)), "wind": (WIND, rng.uniform(0.0, 360.0)),
            "waves": (HS, TP, rng.uniform(0.0, 360.0))}


def _sitl(model: str, **options):
    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    return Sitl(SitlOptions(auto=True, speedup=0, mavlink=[], model_file=model, **options))


class Watch:
    """Steps a SITL; ``each`` and ``until`` are asked at every control tick."""

    def __init__(self, sitl) -> None:
        self.sitl = sitl

    @property
    def pos(self) -> tuple[float, float]:
        north, east, _ = self.sitl.vessel.eta
        return north, east

    def run(self, seconds: float, until=None, each=None) -> bool:
        sitl = self.sitl
        for _ in range(int(round(seconds / 0.01))):
            sitl.step()
            if sitl._k % sitl._control_every:
                continue
            if each is not None:
                each()
            if until is not None and until():
                return True
        return False


def keep_station(current: float, seed: int, out_s: float, hold_s: float, model: str) -> dict:
    from marv_autopilot.core.modes import ModeNumber

    sitl = _sitl(model, seed=seed, **sea(current, seed))
    w, vehicle = Watch(sitl), sitl.vehicle
    try:
        w.run(out_s)
        assert vehicle.request_mode(ModeNumber.RTL).ok
        rtl = vehicle.modes[ModeNumber.RTL]
        if not w.run(600.0, until=lambda: rtl.arrived):
            raise RuntimeError("RTL never arrived")
        radius = sitl.params["LOIT_RADIUS"]
        d2, worst, outside, throttled, bucket, n = 0.0, 0.0, 0, 0, 0, 0

        def sample() -> None:
            nonlocal d2, worst, outside, throttled, bucket, n
            d = math.hypot(*w.pos)
            cmd = sitl.output.command
            d2, worst, n = d2 + d * d, max(worst, d), n + 1
            outside += d > radius
            throttled += cmd.throttle_pct > 0.0
            bucket += cmd.reverse_pct > 0.0

        w.run(hold_s, each=sample)
        dt = 1.0 / sitl.params["MARV_LOOP_HZ"]
        return {"rms": math.sqrt(d2 / n), "max": worst, "outside": outside / n, "duty": throttled / n,
                "bucket_s": bucket * dt, "mode": ModeNumber(vehicle.mode).name, "radius": radius}
    finally:
        sitl.close()


def course_plan(directory: Path) -> Path:
    from marv_autopilot.core.geo import LocalFrame
    from marv_autopilot.core.mission.items import change_speed, home_item, waypoint
    from marv_autopilot.files.mission_plan import MissionPlan
    from marv_autopilot.files.qgc_plan import format_plan

    frame = LocalFrame(*HOME)
    items = [home_item(*HOME), change_speed(1, 6.0)]
    for point in COURSE:
        items.append(waypoint(len(items), *frame.to_geodetic(*point)))
    path = directory / "island.plan"
    path.write_text(format_plan(MissionPlan(home=(*HOME, 0.0), items=items, note="round an island")))
    return path


def go_home(mode_name: str, plan: Path, model: str) -> dict:
    from marv_autopilot.core.mission.sequencer import MissionState
    from marv_autopilot.core.modes import ModeNumber

    sitl = _sitl(model, mission=str(plan), params={"MIS_DONE_BEHAVE": 0})
    w, vehicle = Watch(sitl), sitl.vehicle
    mode = ModeNumber[mode_name]
    try:
        if not w.run(900.0, until=lambda: sitl.output.mission_state == MissionState.COMPLETE):
            raise RuntimeError("the island course was not completed")
        result = vehicle.request_mode(mode)
        if not result.ok:
            raise RuntimeError(f"{mode_name}: {result.reason}")
        t0, last, sailed, closest = sitl.t, w.pos, 0.0, math.inf

        def sample() -> None:
            nonlocal last, sailed, closest
            here = w.pos
            sailed += math.dist(last, here)
            closest = min(closest, math.dist(here, ISLAND))
            last = here

        if not w.run(900.0, until=lambda: vehicle.modes[mode].arrived, each=sample):
            raise RuntimeError(f"{mode_name} never arrived")
        return {"time": sitl.t - t0, "distance": sailed, "closest": closest}
    finally:
        sitl.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=float, default=60.0, help="seconds sailed out on the thesis course before RTL")
    ap.add_argument("--hold", type=float, default=600.0, help="seconds of station keeping measured after arrival")
    ap.add_argument("--seed", type=int, default=1, help="seed of the disturbance directions and noise")
    ap.add_argument("--model", default=str(FITTED), help="vessel model file (default the fitted hull)")
    args = ap.parse_args()
    wall0 = time.monotonic()
    print(f"station keeping at home after RTL, {args.hold:g} s, model {Path(args.model).name}, seed {args.seed}")
    print(f"{'sea':<44} {'RMS m':>6} {'max m':>6} {'>R %':>5} {'thr %':>6} {'bucket s':>8}  mode")
    for current in (0.0, 0.5, 1.0):
        label = "calm" if current == 0.0 else f"{current:.1f} m/s current, {WIND:g} m/s wind, Hs {HS:g} m waves"
        f = keep_station(current, args.seed, args.out, args.hold, args.model)
        print(f"{label:<44} {f['rms']:6.1f} {f['max']:6.1f} {100 * f['outside']:5.1f} {100 * f['duty']:6.1f} "
              f"{f['bucket_s']:8.1f}  {f['mode']} (LOIT_RADIUS {f['radius']:g} m)")
    with tempfile.TemporaryDirectory() as tmp:
        plan = course_plan(Path(tmp))
        rtl, smart = go_home("RTL", plan, args.model), go_home("SMART_RTL", plan, args.model)
    print(f"island course (island r {ISLAND_R:g} m between the last waypoint and home), calm water:")
    for name, f in (("RTL", rtl), ("SMART_RTL", smart)):
        crossed = "through the island" if f["closest"] < ISLAND_R else "clear of the island"
        print(f"  {name:<10} {f['time']:6.1f} s {f['distance']:7.1f} m  closest to the centre "
              f"{f['closest']:5.1f} m ({crossed})")
    print(f"SMART_RTL lost {smart['time'] - rtl['time']:.1f} s and {smart['distance'] - rtl['distance']:.1f} m "
          f"against straight RTL")
    print(f"wall {time.monotonic() - wall0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
