"""Soak: one long-lived SITL flies a course in a loop for hours of simulated time, in lockstep.

The course (``missions/trekant.plan`` by default) gets a final DO_JUMP back to its first
waypoint, repeated ``--laps`` times, so one vehicle process, one endpoint, one CAN bridge and
one INS parser live through the whole run — what a long day on the water does to them. Every
``--sample`` simulated seconds it records the resident memory (``/proc/self/statm``) and the
anomaly counters: MAVLink handler errors, CAN frames the bridge could not use, sbgECom CRC and
format errors, failsafes, the mode leaving AUTO. At the end it prints the memory growth after
warm-up and whether the laps all completed.

    .venv/bin/python benchmarks/bench_soak.py [--hours 4] [--mission missions/trekant.plan]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.core.mission.items import DO_JUMP, NAV_WAYPOINT, MissionItem
from marv_autopilot.core.mission.sequencer import MissionState
from marv_autopilot.core.modes import ModeNumber

ROOT = Path(__file__).resolve().parents[1]
PAGE = os.sysconf("SC_PAGE_SIZE")
CAN_ANOMALIES = ("unknown_id", "wrong_dlc", "undecodable", "bad_value", "recv_error", "error_frame",
                 "unexpected_format")


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


def looping(items: list[MissionItem], laps: int) -> list[MissionItem]:
    """The course with a DO_JUMP back to its first waypoint ``laps - 1`` more times."""
    first = next(i.seq for i in items[1:] if i.command == NAV_WAYPOINT)
    jump = MissionItem(len(items), DO_JUMP, 0, param1=float(first), param2=float(laps - 1))
    return list(items) + [jump]


def anomalies(sitl: Sitl) -> dict[str, int]:
    stack = sitl.stack
    out = {"mavlink_errors": stack.endpoint.errors if stack.endpoint else 0,
           "sbg_crc_errors": stack.parser.crc_errors, "sbg_format_errors": stack.parser.format_errors}
    out.update({f"can_{k}": stack.bridge.counters[k] for k in CAN_ANOMALIES})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=4.0, help="simulated hours")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "trekant.plan"))
    ap.add_argument("--sample", type=float, default=600.0, help="simulated seconds between samples")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    duration = args.hours * 3600.0
    sitl = Sitl(SitlOptions(mission=args.mission, auto=True, speedup=0, seed=args.seed,
                            mavlink=["udpin:127.0.0.1:0"]))
    laps_planned = 10_000   # more than the soak can fly: the loop never ends on its own
    result = sitl.vehicle.set_mission(0, looping(sitl.plan.items, laps_planned))
    if not result.ok:
        print(f"looping mission refused: {result.reason}")
        return 1
    last_wp = max(i.seq for i in sitl.plan.items if i.command == NAV_WAYPOINT)
    wall0, rss0 = time.perf_counter(), rss_mib()
    samples: list[tuple[float, float]] = []
    laps, prev_seq, left_auto, failsafe_s, completed = 0, 0, 0, 0.0, False
    next_sample = 0.0
    step_s = 0.01
    was_auto = False
    while sitl.t < duration:
        sitl.step()
        out = sitl.output
        if out is None:
            continue
        seq = out.mission_seq
        if prev_seq == last_wp and seq < prev_seq:
            laps += 1
        prev_seq = seq
        auto = sitl.vehicle.mode == ModeNumber.AUTO and sitl.vehicle.armed
        if was_auto and not auto:
            left_auto += 1
        was_auto = auto
        if sitl.vehicle.failsafes_active:
            failsafe_s += step_s
        completed = completed or out.mission_state == MissionState.COMPLETE
        if sitl.t >= next_sample:
            next_sample += args.sample
            samples.append((sitl.t, rss_mib()))
            wall = time.perf_counter() - wall0
            print(f"t {sitl.t / 3600:5.2f} h  wall {wall:7.1f} s  RTF {sitl.t / max(wall, 1e-9):6.1f}x  "
                  f"RSS {samples[-1][1]:7.1f} MiB  laps {laps}  {anomalies(sitl)}", flush=True)
    wall = time.perf_counter() - wall0
    samples.append((sitl.t, rss_mib()))
    found = anomalies(sitl)
    sitl.close()
    warm = samples[min(1, len(samples) - 1)]
    growth = samples[-1][1] - warm[1]
    hours = (samples[-1][0] - warm[0]) / 3600.0
    print(f"simulated {sitl.t / 3600:.2f} h in {wall:.1f} s wall (RTF {sitl.t / wall:.1f}x), {laps} laps")
    print(f"RSS start {rss0:.1f} MiB, after warm-up {warm[1]:.1f} MiB, end {samples[-1][1]:.1f} MiB: "
          f"growth {growth:+.1f} MiB over {hours:.2f} h ({growth / max(hours, 1e-9):+.2f} MiB/h)")
    bad = {k: v for k, v in found.items() if v}
    print(f"anomalies: {bad or 'none'}; left AUTO {left_auto} times; failsafe active {failsafe_s:.1f} s; "
          f"mission ended early: {completed}")
    return 1 if bad or left_auto or completed or laps == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
