"""``marv lead FILE``: a simulated lead rescue boat on MAVLink, in real time, as a system of its own.

It sails FILE (any mission format ``marv mission`` reads) with its own hull and speed profile and
publishes what its GNSS base-station unit would over a radio: HEARTBEAT (a surface boat) and
GLOBAL_POSITION_INT (optionally FOLLOW_TARGET) from ``--lead-sysid`` at ``--lead-rate``, with
the latency, loss and position noise asked for. A ground station on the same link sees two
vehicles; MARV in FOLLOW follows it. ``marv sitl --lead FILE`` runs the same lead inside the SITL.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from marv_autopilot.app.lead_runner import LeadOptions

DEFAULT_MAVLINK = ["udpout:127.0.0.1:14550"]


def add_lead_options(p: argparse.ArgumentParser) -> None:
    """The lead's options, the same in ``marv lead`` and ``marv sitl --lead``."""
    p.add_argument("--lead-speed", type=float, metavar="M/S",
                   help="the lead's speed on legs its mission gives none (default: the mission's cruise speed, "
                        "else 5 m/s, what the boat keeps up with at its default MARV_THR_MAX)")
    p.add_argument("--lead-rate", type=float, default=5.0, metavar="HZ",
                   help="position reports per second (default 5)")
    p.add_argument("--lead-latency", type=float, default=0.2, metavar="S",
                   help="radio latency of each report (default 0.2 s)")
    p.add_argument("--lead-loss", type=float, default=0.0, metavar="FRAC",
                   help="share of the radio's packets lost, 0-1 (default 0)")
    p.add_argument("--lead-noise", type=float, default=0.0, metavar="M",
                   help="GNSS position noise, standard deviation per axis (default 0 m: RTK)")
    p.add_argument("--lead-sysid", type=int, default=2, metavar="N", help="the lead's MAVLink system id (default 2)")
    p.add_argument("--lead-follow-target", action="store_true",
                   help="also send FOLLOW_TARGET (with the yaw rate) beside GLOBAL_POSITION_INT")


def lead_options(args: argparse.Namespace, mission: str) -> "LeadOptions":
    from marv_autopilot.app.lead_runner import LeadOptions

    return LeadOptions(mission=mission, speed=args.lead_speed, rate_hz=args.lead_rate, latency_s=args.lead_latency,
                       loss=args.lead_loss, noise_m=args.lead_noise, sysid=args.lead_sysid,
                       follow_target=args.lead_follow_target)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", metavar="FILE", help="the lead's mission (QGC .plan, QGC WPL 110 or MARV course CSV)")
    p.add_argument("--mavlink", action="append", metavar="URL",
                   help=f"MAVLink endpoint (repeatable; default {' '.join(DEFAULT_MAVLINK)})")
    add_lead_options(p)
    p.add_argument("--speedup", type=float, default=1.0, metavar="X", help="simulated seconds per wall second")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    p.add_argument("--until-done", action="store_true", help="exit when the lead's mission is done")
    p.add_argument("--seed", type=int, default=0, help="seed for the radio's losses and the GNSS noise")


def run(args: argparse.Namespace) -> int:
    from marv_autopilot.app.lead_runner import LeadError, LeadRunOptions, run_lead

    stopping = []
    previous = signal.signal(signal.SIGTERM, lambda _signum, _frame: stopping.append(True))
    try:
        if not args.speedup > 0:
            raise LeadError(f"--speedup {args.speedup}: must be positive (the lead runs in real time)")
        opts = LeadRunOptions(lead=lead_options(args, args.mission), mavlink=args.mavlink or list(DEFAULT_MAVLINK),
                              speedup=args.speedup, duration=args.duration, until_done=args.until_done,
                              seed=args.seed)
        print(f"marv lead: {args.mission} as MAVLink system {args.lead_sysid} on {', '.join(opts.mavlink)}, "
              f"{args.lead_rate:g} Hz reports, {args.lead_latency:g} s latency", file=sys.stderr, flush=True)
        summary = run_lead(opts, stop=lambda: bool(stopping))
    except LeadError as exc:
        print(f"marv lead: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("marv lead: interrupted", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(json.dumps(summary))
    return 0
