"""``marv mission``: convert between QGC .plan, QGC WPL 110 and MARV course CSV; check and describe files.

Exit status 0 on success, 1 when a file is bad (the message names the file, line and reason), 2 when
the output cannot be written.
"""

from __future__ import annotations

import argparse
import json
import sys


def _latlon(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}")
    return values


def _radius(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= 1000:
        raise argparse.ArgumentTypeError(f"expected an acceptance radius in (0, 1000] m, got {text!r}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    ref_help = ("reference position of a course CSV's local frame (read: the origin of its north/east; "
                "write: default the plan's reference, else its home)")
    c = sub.add_parser("convert", help="convert IN to OUT, the formats chosen by content and extension",
                       description="Convert a mission between QGC .plan, QGC WPL 110 (.waypoints) and "
                                   "MARV course CSV (.csv); speeds and acceptance radii are kept.")
    c.add_argument("input", metavar="IN", help="mission file to read: .plan, .waypoints (or .txt) or course .csv")
    c.add_argument("output", metavar="OUT", help="output file: .plan, .waypoints (or .txt) or .csv")
    c.add_argument("--ref", type=_latlon, metavar="LAT,LON", help=ref_help)
    c.add_argument("--radius", type=_radius, metavar="R",
                   help="acceptance radius (m) for waypoints that have none (param2 = 0)")
    c.add_argument("--note", help="a note stored in the .plan (e.g. where the reference came from)")
    for name, text in (("check", "validate a mission file as the vehicle would accept it and fly it in AUTO: "
                                 "unsupported items, nothing to sail, legs or distances from home beyond "
                                 "MARV_LEG_WARN (warning) or MARV_LEG_MAX (refused), swapped lat/lon"),
                       ("info", "describe a mission file: home, waypoints, speeds, radii, length")):
        s = sub.add_parser(name, help=text, description=text)
        s.add_argument("file", metavar="FILE", help="mission file: .plan, .waypoints (or .txt) or course .csv")
        s.add_argument("--ref", type=_latlon, metavar="LAT,LON", help=ref_help)
        if name == "info":
            s.add_argument("--json", action="store_true", help="print the description as JSON")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from marv_autopilot.app.outputs import OutputError, check_file
    from marv_autopilot.core.mission.items import NAV_WAYPOINT
    from marv_autopilot.core.params import definition
    from marv_autopilot.files.mission_plan import MissionFileError, check_plan, check_reference, describe
    from marv_autopilot.files.missions import load_mission, save_mission

    try:
        if args.ref is not None:
            check_reference(args.ref, "--ref")
        if args.action == "convert":
            check_file(args.output, "OUT")
            plan = load_mission(args.input, reference=args.ref)
            if args.radius:
                plan.items = [replace(it, param2=args.radius) if it.command == NAV_WAYPOINT and it.seq > 0
                              and it.param2 == 0 else it for it in plan.items]
            if args.note is not None:
                plan.note = args.note
            if args.ref is not None and plan.reference is None:
                plan.reference = args.ref
            save_mission(plan, args.output, reference=args.ref)
            info = describe(plan)
            print(f"{args.output}: {info['waypoints']} waypoints, {info['speed_changes']} speed changes, "
                  f"{info['fence_items']} fence items, {info['rally_points']} rally points")
            return 0
        plan = load_mission(args.file, reference=args.ref)
        info = describe(plan)
        if args.action == "check":
            findings = check_plan(plan, definition("MARV_LEG_WARN").default, definition("MARV_LEG_MAX").default)
            for finding in findings:
                print(f"marv mission: {args.file}: {'' if finding.refuse else 'warning: '}{finding.text}",
                      file=sys.stderr)
            if any(f.refuse for f in findings):
                return 1
            print(f"{args.file}: OK ({info['items']} items, {info['waypoints']} waypoints"
                  f"{f', {len(findings)} warnings' if findings else ''})")
        elif args.json:
            print(json.dumps(info, indent=2))
        else:
            for key, value in info.items():
                print(f"{key:>20}: {value}")
        return 0
    except MissionFileError as exc:
        print(f"marv mission: {exc}", file=sys.stderr)
        return 1
    except OutputError as exc:
        print(f"marv mission: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:   # the checked target failed all the same (a full disk)
        print(f"marv mission: {getattr(args, 'output', None) or exc.filename}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
