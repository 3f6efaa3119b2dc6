"""``marv plot LOG --out DIR``: the thesis-style figures of a run, as PNGs (headless).

LOG is a signal log, a sea-trial CSV or a ROS 2 bag folder (``--start``/``--end`` pick a
window). The planned course comes from ``--mission FILE`` (any format ``marv mission`` reads,
placed in local NED about the mission's reference) or else from the log itself. Exit status 0
with the figures written, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _latlon(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"LAT,LON out of range: {text!r}")
    return lat, lon


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="LOG", help="signal log, sea-trial CSV or ROS 2 bag folder")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the PNGs")
    parser.add_argument("--mission", metavar="FILE", help="planned mission (.plan, .waypoints or course .csv)")
    parser.add_argument("--ref", type=_latlon, metavar="LAT,LON",
                        help="reference position of a course CSV mission (its local frame's origin)")
    parser.add_argument("--start", type=float, metavar="S", help="plot from this time (s after the log's start)")
    parser.add_argument("--end", type=float, metavar="S", help="plot up to this time (s after the log's start)")


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from marv_autopilot.app.outputs import check_folder
    from marv_autopilot.files.logs import load_log
    from marv_autopilot.files.missions import load_mission
    from marv_autopilot.tools.plots import origin_of, plot_log, waypoints_from_mission

    try:
        check_folder(args.out, "--out")   # before the log is read, not after
        segment = load_log(args.log, args.start, args.end)
        waypoints, origin = None, None
        if args.mission:
            plan = load_mission(args.mission, args.ref)
            origin = plan.reference or (plan.home[0], plan.home[1])
            waypoints = waypoints_from_mission(plan, origin)
            if origin_of(segment) is None:   # a log without lat/lon is taken to be in the mission's frame
                origin = None
        written = plot_log(segment, args.out, waypoints, origin)
    except (OSError, ValueError) as exc:
        print(f"marv plot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        done = sorted(p.name for p in Path(args.out).glob("*.png"))
        print(f"marv plot: interrupted; in {args.out}: {', '.join(done) or 'no figure'}", file=sys.stderr)
        return 130
    for path in written:
        print(path)
    return 0
