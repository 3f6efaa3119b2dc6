"""``marv run``: the autopilot on the boat — SocketCAN to the DbW units, the INS on its serial port."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from marv_autopilot.commands.sitl import SIGNING_KEY_HELP

DEFAULT_REF = "57.725028,11.649762"   # the reference the boat's ACU used (Öckerö)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--can-interface", default="socketcan", help="python-can interface (default socketcan)")
    p.add_argument("--can-channel", default="can0", help="CAN channel (default can0)")
    p.add_argument("--can-bitrate", type=int, default=None,
                   help="bit rate for interfaces that set it (the DbW bus runs at 1000000)")
    p.add_argument("--ins", default="/dev/ttyUSB2", metavar="PORT",
                   help="serial port of the SBG Ellipse (default /dev/ttyUSB2); 'none' to run without")
    p.add_argument("--ins-baud", type=int, default=460800, help="INS baud rate (default 460800)")
    p.add_argument("--ref", default=DEFAULT_REF, metavar="LAT,LON", help="reference position of the local frame")
    p.add_argument("--mavlink", action="append", metavar="URL",
                   help="MAVLink endpoint (repeatable; default udpout:127.0.0.1:14550 and udpin:0.0.0.0:14540)")
    p.add_argument("--state-dir", default=str(Path.home() / ".marv"), metavar="DIR",
                   help="where parameters and missions persist (default ~/.marv)")
    p.add_argument("--model", metavar="FILE", help="vessel model file for the controllers and the estimator")
    p.add_argument("--log", metavar="DIR",
                   help="write logs (MAVLink .tlog, CAN candump, signals CSV) into a new folder inside DIR "
                        "named after the start time, never over an earlier run's")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--signing-key", metavar="FILE", help=SIGNING_KEY_HELP)


def run(args: argparse.Namespace) -> int:
    from canbridge.bus import CanBusError, open_bus
    from marv_autopilot.app.boat import BoatApp, BoatError
    from marv_autopilot.app.outputs import OutputError, check_folder, run_folder
    from marv_autopilot.app.stack import rebooted, restart_process
    from mavlink.signing import SigningError, read_key_file

    try:
        lat, lon = (float(x) for x in args.ref.split(","))
    except ValueError:
        print(f"marv run: --ref {args.ref!r}: expected LAT,LON", file=sys.stderr)
        return 2
    try:
        # after a MAVLink reboot the stored key wins: a ground station may have changed it
        signing_key = read_key_file(args.signing_key) if args.signing_key and not rebooted() else None
    except SigningError as exc:
        print(f"marv run: --signing-key: {exc}", file=sys.stderr)
        return 2
    try:
        check_folder(args.state_dir, "--state-dir")
        log_dir = run_folder(args.log) if args.log else None
    except OutputError as exc:
        print(f"marv run: {exc}", file=sys.stderr)
        return 2
    try:
        bus = open_bus(args.can_interface, args.can_channel, args.can_bitrate,
                       log_path=str(log_dir / "can.log") if log_dir else None)
    except CanBusError as exc:
        _discard(log_dir)
        print(f"marv run: cannot open the CAN bus ({args.can_interface} {args.can_channel}): {exc}",
              file=sys.stderr)
        return 2
    try:
        app = BoatApp(bus, (lat, lon), ins_port=None if args.ins == "none" else args.ins,
                      ins_baud=args.ins_baud, mavlink=args.mavlink, state_dir=Path(args.state_dir),
                      model_file=args.model, log_dir=log_dir, signing_key=signing_key)
    except BaseException as exc:
        bus.shutdown()
        _discard(log_dir)
        if not isinstance(exc, BoatError):
            raise
        print(f"marv run: {exc}", file=sys.stderr)
        return 2
    print(f"marv run: {app.describe()}", file=sys.stderr)
    if log_dir:
        print(f"marv run: logging to {log_dir}", file=sys.stderr)
    try:
        app.run(duration=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
        for error in app.stack.log_errors:
            print(f"marv run: {error}", file=sys.stderr)
        if log_dir:
            print(f"marv run: logs in {log_dir}", file=sys.stderr)
    if app.stack.reboot_requested:
        print("marv run: rebooting (a ground station's PREFLIGHT_REBOOT_SHUTDOWN)", file=sys.stderr)
        restart_process()
    return 0


def _discard(log_dir: Path | None) -> None:
    """Remove the run's log folder when the run never started (it holds nothing)."""
    if log_dir is not None:
        shutil.rmtree(log_dir, ignore_errors=True)
