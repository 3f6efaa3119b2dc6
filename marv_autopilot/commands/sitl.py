"""``marv sitl``: the simulated MARV with the autopilot and its MAVLink endpoint in one process."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from marv_autopilot.commands.lead import add_lead_options

DEFAULT_MAVLINK = ["udpout:127.0.0.1:14550", "udpin:0.0.0.0:14540"]
SIGNING_KEY_HELP = ("MAVLink 2 signing key (64 hex digits, 32 bytes, or a passphrase as for MAVProxy's "
                    "'signing setup'); replaces the key stored in --state-dir")


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != n:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return values


def write_report(report: dict, path: str, who: str) -> bool:
    """Write the report atomically; if that fails (a full disk) say so in one line and print it
    on stdout instead, so the result of the run is not lost."""
    from marv_autopilot.files.storage import atomic_write_text

    text = json.dumps(report, indent=2) + "\n"
    try:
        atomic_write_text(Path(path), text)
        return True
    except OSError as exc:
        print(f"{who}: --report {path}: {exc.strerror or exc}; the report follows on stdout", file=sys.stderr)
        sys.stdout.write(text)
        return False


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mission", metavar="FILE",
                   help="QGC .plan, QGC WPL 110 or MARV course CSV (default: missions/thesis_course.plan)")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--auto", dest="auto", action="store_true", default=True,
                       help="arm and start the mission at once, as the operator pressing WP_NAV on the OCU "
                            "(the default; kept for scripts)")
    start.add_argument("--wait", dest="auto", action="store_false",
                       help="start disarmed in MANUAL and wait for a ground station to arm and start the mission")
    p.add_argument("--quiet", action="store_true",
                   help="print only errors and the final summary line (no banner, no event lines)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="simulated seconds per wall second; 0 = lockstep as fast as possible (default 1)")
    p.add_argument("--until-done", action="store_true", help="exit when the mission completes or fails")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    p.add_argument("--seed", type=int, default=0, help="seed for disturbances and sensor noise (default 0)")
    p.add_argument("--wind", type=lambda s: _floats(s, 2, "--wind"), metavar="SPEED,FROM_DEG",
                   help="mean wind (m/s) and the direction it blows from (deg)")
    p.add_argument("--current", type=lambda s: _floats(s, 2, "--current"), metavar="SPEED,TOWARD_DEG",
                   help="water current (m/s) and the direction it sets toward (deg)")
    p.add_argument("--waves", type=lambda s: _floats(s, 3, "--waves"), metavar="HS,PERIOD,FROM_DEG",
                   help="significant wave height (m), peak period (s), direction they come from (deg)")
    p.add_argument("--home", type=lambda s: _floats(s, 3, "--home"), metavar="LAT,LON,HEADING",
                   help="start position and heading (default: the mission's reference position)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="set a parameter (repeatable)")
    p.add_argument("--params", metavar="FILE", help="parameter file (NAME VALUE per line)")
    p.add_argument("--model", metavar="FILE", help="vessel model file (YAML/JSON), e.g. from marv sysid")
    p.add_argument("--plant-model", metavar="FILE",
                   help="the simulated hull's model file, when it is not the autopilot's --model (default: --model)")
    p.add_argument("--plant-thrust", type=float, default=1.0, metavar="K",
                   help="the simulated hull's jet thrust times K (default 1): a thrust model error, e.g. 0.7")
    p.add_argument("--report", metavar="FILE.json", help="write the run report here")
    p.add_argument("--log", metavar="DIR",
                   help="write logs (tlog, CAN, signals) into a new folder inside DIR named after the start time")
    p.add_argument("--mavlink", action="append", metavar="URL",
                   help=f"MAVLink endpoint (repeatable; default {' '.join(DEFAULT_MAVLINK)}); 'none' for no MAVLink")
    p.add_argument("--operator", action="append", default=[], metavar="ACTION@TIME",
                   help="scripted operator/unit events, e.g. takeover@120s, redbutton@60s, ncu:silent@30s")
    p.add_argument("--ins-fault", action="append", default=[], metavar="FAULT@T+D",
                   help="simulated INS faults, e.g. degrade@60s+30s, gnss_outage@100s+60s")
    p.add_argument("--state-dir", metavar="DIR",
                   help="where parameters and missions persist (default: none, every run starts from defaults)")
    p.add_argument("--signing-key", metavar="FILE", help=SIGNING_KEY_HELP)
    p.add_argument("--lead", metavar="FILE",
                   help="simulate a lead rescue boat sailing FILE, heard as its own MAVLink system over a "
                        "simulated radio; with --auto the boat starts astern of it in FOLLOW (default mission: FILE)")
    add_lead_options(p)
    p.add_argument("--follow-warmup", type=float, default=0.0, metavar="S",
                   help="score FOLLOW's offset error from S s of the run on (leave out the catching up after "
                        "a start from rest; separation counts throughout)")


def say(line: str) -> None:
    """A line for the person at the terminal, out at once even when stderr is a pipe."""
    print(line, file=sys.stderr, flush=True)


def connect_hints(mavlink: list[str], auto: bool, lead: bool = False) -> list[str]:
    """How to reach the boat, and whether it flies (follows the lead) or waits."""
    if auto and lead:
        from marv_autopilot.app.sitl_runner import FOLLOW_START_S

        return [f"MAVLink on {url}" for url in mavlink] + [
            f"following the lead: FOLLOW and armed at {FOLLOW_START_S:g} s; take over (MANUAL/HOLD) at any time"]
    lines = []
    for url in mavlink:
        kind, _, where = url.partition("?")[0].partition(":")
        host, _, port = where.rpartition(":")
        if kind == "udpout":
            lines.append(f"sending MAVLink to {host}:{port}: QGroundControl there listens on UDP {port}")
        elif kind == "udpin":
            lines.append(f"listening for MAVLink on UDP {port}: MAVSDK udpout://127.0.0.1:{port}, pymavlink udpout:127.0.0.1:{port}")
        else:
            lines.append(f"MAVLink on {url}")
    if mavlink:
        lines.append("a ground station on another machine: --mavlink udpout:HOST:14550")
        lines.append("flying the mission: armed, AUTO; take over from the ground station (MANUAL/HOLD) at any time"
                     if auto else "waiting disarmed in MANUAL: arm and start the mission from the ground station")
    else:
        lines.append("flying the mission: armed, AUTO (no MAVLink: --operator takeover@TIME scripts a takeover)"
                     if auto else "waiting disarmed in MANUAL, and no MAVLink to arm it: --operator start@TIME")
    return lines


def _terminated(_signum: int, _frame: object) -> None:
    """SIGTERM before the run has started: leave as Ctrl-C would."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        return _run(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    from marv_autopilot.app.outputs import check_file, check_folder
    from marv_autopilot.app.sitl_runner import Sitl, SitlError, SitlOptions

    try:
        if args.report:
            check_file(args.report, "--report")
        if args.state_dir:
            check_folder(args.state_dir, "--state-dir")
        overrides = {}
        for item in args.param:
            name, sep, value = item.partition("=")
            if not sep:
                raise SitlError(f"--param expects NAME=VALUE, got {item!r}")
            try:
                overrides[name.strip()] = float(value)
            except ValueError:
                raise SitlError(f"--param {name}: {value!r} is not a number") from None
        mavlink = args.mavlink if args.mavlink is not None else list(DEFAULT_MAVLINK)
        if mavlink == ["none"]:
            mavlink = []
        opts = SitlOptions(
            mission=args.mission, auto=args.auto, speedup=args.speedup, until_done=args.until_done,
            duration=args.duration, seed=args.seed, wind=args.wind, current=args.current, waves=args.waves,
            home=args.home, params=overrides, params_file=args.params, model_file=args.model,
            plant_model_file=args.plant_model, plant_thrust=args.plant_thrust,
            log_dir=args.log, mavlink=mavlink, operator=args.operator, ins_faults=args.ins_fault,
            state_dir=args.state_dir, signing_key=args.signing_key,
            lead=args.lead, lead_speed=args.lead_speed, lead_rate=args.lead_rate, lead_latency=args.lead_latency,
            lead_loss=args.lead_loss, lead_noise=args.lead_noise, lead_sysid=args.lead_sysid,
            lead_follow_target=args.lead_follow_target, follow_warmup=args.follow_warmup,
        )
        sitl = Sitl(opts)
    except (SitlError, ValueError, FileNotFoundError) as exc:
        print(f"marv sitl: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        for line in [sitl.describe(), *(f"warning: {w}" for w in sitl.warnings), *connect_hints(mavlink, args.auto, bool(args.lead))]:
            say(f"marv sitl: {line}")
        if sitl.log_dir:
            say(f"marv sitl: logging to {sitl.log_dir}")
        sitl.watch(say)
    # from here on SIGTERM ends the run at the next tick: summary, report and logs as after Ctrl-C
    signal.signal(signal.SIGTERM, lambda _signum, _frame: sitl.interrupt("terminated (SIGTERM)"))
    try:
        report = sitl.run()
    except KeyboardInterrupt:
        report = sitl.report(interrupted=True)
    finally:
        sitl.close()
    for error in report["log_errors"]:
        print(f"marv sitl: {error}", file=sys.stderr)
    if args.report and not write_report(report, args.report, "marv sitl"):
        print(sitl.summary_line(report), file=sys.stderr)
        return 1
    if report["failure"] in ("interrupted", "terminated (SIGTERM)"):
        kept = ([f"the report {args.report}"] if args.report else []) + \
            ([f"the logs in {sitl.log_dir}"] if sitl.log_dir else [])
        print(f"marv sitl: {report['failure']}; kept {' and '.join(kept) or 'nothing (no --report, no --log)'}",
              file=sys.stderr)
    print(sitl.summary_line(report), file=sys.stderr)   # the last line: what the run did
    if sitl.stack.reboot_requested:
        from marv_autopilot.app.stack import restart_process

        say("marv sitl: rebooting (a ground station's PREFLIGHT_REBOOT_SHUTDOWN): the same command line, "
            "the state from --state-dir")
        restart_process()
    if args.until_done and not report["completed"]:
        print(f"marv sitl: mission not completed: {report.get('failure') or 'stopped before the end'}",
              file=sys.stderr)
        return 1
    return 0
