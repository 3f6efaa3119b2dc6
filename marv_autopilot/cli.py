"""``marv``: the one command-line entry point.

Each subcommand lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``;
those modules keep heavy imports inside ``run`` so that ``marv --help`` stays quick.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "sitl": ("marv_autopilot.commands.sitl", "fly the simulated MARV (vessel, DbW units, INS) with the autopilot"),
    "lead": ("marv_autopilot.commands.lead", "a simulated lead rescue boat publishing its position on MAVLink (FOLLOW)"),
    "run": ("marv_autopilot.commands.run", "run the autopilot on the boat (CAN bus, INS serial, MAVLink)"),
    "replay": ("sitl.trial_replay", "replay a sea-trial segment open loop through the simulator and score it"),
    "estimate": ("marv_autopilot.commands.estimate", "run the navigation estimator on a logged segment"),
    "mission": ("marv_autopilot.commands.mission", "convert and check mission files"),
    "params": ("marv_autopilot.commands.params", "list, document and write the parameter table"),
    "sysid": ("marv_autopilot.commands.sysid", "fit the vessel model to logged runs (CSV, ROS 2 bags, signal logs)"),
    "plot": ("marv_autopilot.commands.plot", "thesis-style figures of a run: path, speed, heading, throttle, steering"),
    "campaign": ("marv_autopilot.commands.campaign", "many seeded SITL runs on a LocalCluster or a Dask cluster"),
}


def version() -> str:
    """The installed distribution's version; the source tree's when it is not installed."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    from marv_autopilot import __version__

    try:
        return installed("marv-autopilot")
    except PackageNotFoundError:
        return __version__


class _Version(argparse.Action):
    """``--version``, with the package metadata read only when it is asked for."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(f"{parser.prog} {version()}")
        parser.exit()


def build_parser(load: list[str] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="marv", description="MARV Autopilot: MAVLink autopilot and SITL for MARV")
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if load is None or name in load:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    chosen = [a for a in argv if a in SUBCOMMANDS][:1]
    parser = build_parser(load=chosen if chosen else [])
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0 if not argv else 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:   # commands that write say themselves what they wrote
        print(f"marv {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:   # `marv ... | head` closed the pipe: nothing more to say, and no traceback
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())   # so the interpreter's final flush does not fail again
        return 141


if __name__ == "__main__":
    sys.exit(main())
