"""The SITL wiring: simulated boat, DbW units, INS and the autopilot, meeting where the boat meets it.

The simulator side (``sitl``) and the autopilot side (estimation, vehicle, CAN bridge, MAVLink)
share nothing but a python-can bus (``sitl.canbus``), the INS's sbgECom byte stream and the MAVLink
sockets — exactly the boat's seams. One clock drives both: lockstep (``speedup=0``) advances
as fast as the work allows, deterministically; otherwise the clock follows the wall clock.
"""

from __future__ import annotations

import gc
import itertools
import math
import shutil
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from marv_autopilot import PRODUCT_NAME, __version__
from marv_autopilot.app.clock import LockstepClock, RealTimeClock
from marv_autopilot.app.outputs import run_folder
from marv_autopilot.app.run_events import RunWatcher
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.mission.items import NAV_WAYPOINT, MissionType
from marv_autopilot.core.mission.sequencer import MissionState, nav_order
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from marv_autopilot.files.mission_plan import MissionPlan
from marv_autopilot.files.modelfile import describe_identity, load_model, model_identity
from marv_autopilot.files.paramfile import load_param_file
from marv_autopilot.files.resources import shipped_file
from marv_autopilot.files.storage import CheckedFile

if TYPE_CHECKING:
    from marv_autopilot.app.lead_runner import LeadOptions
    from marv_autopilot.app.sitl_lead import SitlLead

DEFAULT_MISSION = shipped_file("missions/thesis_course.plan")
SIM_DT = 0.01          # dynamics and DbW units at 100 Hz
WALL_LIMIT_FAILURE = "wall time limit"   # how a report says SitlOptions.wall_limit_s stopped the run
FOLLOW_START_S = 2.0   # --lead with --auto: FOLLOW and arm from this time on, as a ground station would ...
FOLLOW_TRIES_S = 10.0  # ... asking again each tick while FOLLOW is refused (no report heard yet), this long
_channels = itertools.count()


class SitlError(ValueError):
    """A SITL option or input file is unusable; the message says which and why."""


@dataclass
class SitlOptions:
    mission: str | None = None
    auto: bool = False               # the library waits for a ground station; `marv sitl` flies unless --wait
    speedup: float = 1.0
    until_done: bool = False
    duration: float | None = None
    seed: int = 0
    wind: tuple[float, float] | None = None
    current: tuple[float, float] | None = None
    waves: tuple[float, float, float] | None = None
    home: tuple[float, float, float] | None = None
    params: dict[str, float] = field(default_factory=dict)
    params_file: str | None = None
    model_file: str | None = None
    plant_model_file: str | None = None   # the simulated hull when it is not the autopilot's --model
    plant_thrust: float = 1.0        # the simulated hull's jet thrust x this: a model error to adapt to
    log_dir: str | None = None
    mavlink: list[str] = field(default_factory=list)
    operator: list[str] = field(default_factory=list)
    ins_faults: list[str] = field(default_factory=list)
    state_dir: str | None = None
    signing_key: str | None = None   # a key file (--signing-key)
    max_duration: float = 3600.0     # --until-done gives up after this much simulated time
    wall_limit_s: float | None = None  # a campaign's per-run limit: stop a runaway run after this much wall time
    lead: str | None = None          # --lead FILE: a simulated lead boat sails this mission (marv_autopilot.app.lead_runner)
    lead_speed: float | None = None
    lead_rate: float = 5.0
    lead_latency: float = 0.2
    lead_loss: float = 0.0
    lead_noise: float = 0.0
    lead_sysid: int = 2
    lead_follow_target: bool = False
    follow_warmup: float = 0.0       # --follow-warmup S: FOLLOW's offset error scored from S s of the run on

    def lead_options(self) -> "LeadOptions | None":
        from marv_autopilot.app.lead_runner import LeadOptions

        if not self.lead:
            return None
        return LeadOptions(self.lead, self.lead_speed, self.lead_rate, self.lead_latency, self.lead_loss,
                           self.lead_noise, self.lead_sysid, self.lead_follow_target)


class Sitl:
    """One simulated MARV with its autopilot. ``run()`` to the end, or ``start()`` in a thread."""

    def __init__(self, opts: SitlOptions) -> None:
        self._buses: list = []
        self.log_dir: Path | None = None   # this run's own folder inside opts.log_dir
        try:
            self._build(opts)
        except BaseException:   # nothing ran: no socket or bus left open, no empty log folder left behind
            if getattr(self, "stack", None) is not None:
                self.stack.close()
            for bus in self._buses:
                bus.shutdown()
            if self.log_dir is not None:
                shutil.rmtree(self.log_dir, ignore_errors=True)
            raise

    def _build(self, opts: SitlOptions) -> None:
        from canbridge.bus import logged
        from marv_autopilot.app.stack import AutopilotStack, rebooted
        from marv_autopilot.files.mission_plan import MissionFileError
        from marv_autopilot.files.missions import load_mission
        from sitl.actuators import ThrottleActuator
        from sitl.canbus import SimBus
        from sitl.dbw import DbwSimulation
        from sitl.dynamics import VesselSim
        from sitl.environment import Environment
        from sitl.ins import InsSimulator
        from sitl.operator import OperatorScriptError
        from sitl.scoring import CourseScorer

        self.opts = opts
        if opts.speedup < 0 or not math.isfinite(opts.speedup):
            raise SitlError(f"--speedup {opts.speedup}: must be 0 (lockstep) or positive")
        state = Path(opts.state_dir) if opts.state_dir else None
        self.params = ParamStore(CheckedFile(state / "params.json") if state else None)
        # after a MAVLink reboot the state folder holds what the ground station left: the command
        # line's parameters, key, mission and auto start are not applied over it again
        after_reboot = state is not None and rebooted()
        stored = bool(state and (not opts.mission or after_reboot))
        try:
            given = load_param_file(opts.params_file) if opts.params_file and not after_reboot else {}
            self.params.set_many(given)
            for name, value in ({} if after_reboot else opts.params).items():
                self.params.set(name, value)
            if opts.lead and not after_reboot and "FOLL_ENABLE" not in {**given, **opts.params}:
                self.params.set("FOLL_ENABLE", 1)   # a run with a lead is a FOLLOW run unless told otherwise
        except KeyError as exc:
            raise SitlError(str(exc.args[0])) from None
        self.model = load_model(opts.model_file) if opts.model_file else THESIS_MODEL
        plant = load_model(opts.plant_model_file) if opts.plant_model_file else self.model
        try:
            self.plant = plant if opts.plant_thrust == 1.0 else plant.thrust_scaled(opts.plant_thrust)
        except ValueError as exc:
            raise SitlError(f"--plant-thrust: {exc}") from None
        key = None if after_reboot else self._signing_key()
        lead_opts = opts.lead_options()
        lead_plan = self._lead_plan(lead_opts)
        # with a lead and no mission of its own the boat carries the lead's (AUTO would sail its course)
        mission_path = opts.mission or opts.lead or str(DEFAULT_MISSION)
        try:
            self.plan = load_mission(mission_path)
        except MissionFileError as exc:
            raise SitlError(str(exc)) from None
        self.warnings = self._check_plan(mission_path, skip=stored)
        ref = self.plan.reference or self.plan.home[:2]
        if opts.home:
            lat, lon, heading = opts.home
        elif lead_plan is not None:
            from marv_autopilot.app.sitl_lead import astern_of_lead

            lat, lon, heading = astern_of_lead(lead_plan)
        else:
            lat, lon, heading = ref[0], ref[1], self._initial_heading()
        self.start_geo = (lat, lon)
        frame = LocalFrame(lat, lon)

        channel = f"marv-sitl-{next(_channels)}-{id(self)}"
        self.channel = channel     # the SITL's CAN channel: a SimBus on it listens like a CAN sniffer
        if opts.log_dir:
            self.log_dir = run_folder(opts.log_dir)
        self._units_bus = SimBus(channel)
        self._buses.append(self._units_bus)
        self._acu_bus = logged(SimBus(channel), str(self.log_dir / "can.log") if self.log_dir else None)
        self._buses.append(self._acu_bus)

        # --- the simulated world -------------------------------------------------------------
        try:
            self.environment = Environment(opts.seed, current=opts.current, wind=opts.wind, waves=opts.waves,
                                           model=self.plant)
            self.vessel = VesselSim(self.plant, dt=SIM_DT, eta=(0.0, 0.0, math.radians(heading)),
                                    nu=(0.0, 0.0, 0.0), environment=self.environment)
            script = list(opts.operator)
            if opts.auto and not after_reboot and lead_plan is None:
                script.append("start@2s")
            self.dbw = DbwSimulation(self._units_bus, seed=opts.seed, operator=script)
            self.ins = InsSimulator(opts.seed, lat, lon, faults=list(opts.ins_faults))
        except OperatorScriptError as exc:
            raise SitlError(f"--operator: {exc}") from None
        self.engine = ThrottleActuator()

        # --- the autopilot: meets the world only at the bus, the INS bytes and MAVLink --------
        try:
            # transfer timers follow the wall clock unless simulated time is wall time
            protocol_clock = None if opts.speedup == 1.0 else time.monotonic
            epoch = time.time()
            self.lead = self._lead(lead_opts, frame) if lead_opts else None
            self.stack = AutopilotStack(self.params, self.model, (lat, lon), self._acu_bus, opts.mavlink, state,
                                        protocol_clock=protocol_clock, signing_key=key,
                                        log_dir=self.log_dir,
                                        unix_time=lambda: epoch + self.t,
                                        extra_links=(self.lead.link,) if self.lead else ())
        except (OSError, ValueError) as exc:
            raise SitlError(f"--mavlink: {getattr(exc, 'strerror', None) or exc}") from None
        given = {} if stored else {
            int(MissionType.MISSION): self.plan.items, int(MissionType.FENCE): self.plan.fence,
            int(MissionType.RALLY): self.plan.rally}
        errors = self.stack.load_missions(given)
        if errors:
            raise SitlError(f"{mission_path}: {'; '.join(errors)}")
        self.vehicle = self.stack.vehicle

        # --- scoring ------------------------------------------------------------------------
        wps = {}
        for item in self.plan.items[1:]:
            if item.command == NAV_WAYPOINT:
                wps[item.seq] = frame.to_ned(item.lat, item.lon)
        self.waypoint_seqs = list(wps)
        self.scorer = CourseScorer(wps, (0.0, 0.0))
        self.clock = LockstepClock() if opts.speedup == 0 else RealTimeClock(opts.speedup)
        self._control_every = max(1, round(1.0 / (self.params["MARV_LOOP_HZ"] * SIM_DT)))
        self._k = 0
        self._follow_pending = bool(lead_plan is not None and opts.auto and not after_reboot)
        self._completed_at: float | None = None
        self._failure: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wall0 = time.monotonic()
        self.output = None
        self._say: Callable[[str], None] | None = None
        self.watcher: RunWatcher | None = None

    # ------------------------------------------------------------------------------------
    def _lead_plan(self, opts: "LeadOptions | None") -> MissionPlan | None:
        from marv_autopilot.app.lead_runner import LeadError, load_lead_plan

        if opts is None:
            return None
        try:
            return load_lead_plan(opts)[0]
        except LeadError as exc:
            raise SitlError(str(exc)) from None

    def _lead(self, opts: "LeadOptions", frame: LocalFrame) -> "SitlLead":
        """The lead in the same sea as the boat (its own draw of gusts and waves), heard on a radio link."""
        from marv_autopilot.app.lead_runner import LeadError
        from marv_autopilot.app.sitl_lead import SitlLead
        from sitl.environment import Environment
        from sitl.lead import RESCUE_BOAT

        o = self.opts
        sea = Environment(o.seed + 1, current=o.current, wind=o.wind, waves=o.waves, model=RESCUE_BOAT)
        try:
            return SitlLead(opts, frame, o.seed, SIM_DT, self.params.get_int("SYSID_THISMAV"), sea,
                            o.follow_warmup)
        except LeadError as exc:
            raise SitlError(str(exc)) from None

    def _check_plan(self, path: str, skip: bool) -> list[str]:
        """Refuse what the vehicle would (nothing to sail in AUTO, legs past MARV_LEG_MAX); the warnings."""
        from marv_autopilot.core.mission.checks import NOTHING_TO_SAIL
        from marv_autopilot.files.mission_plan import check_plan

        if skip:   # the stored mission flies, checked by the vehicle as it loads
            return []
        findings = check_plan(self.plan, self.params["MARV_LEG_WARN"], self.params["MARV_LEG_MAX"])
        for finding in findings:
            if finding.refuse and (self.opts.auto or finding.text != NOTHING_TO_SAIL):
                raise SitlError(f"{path}: {finding.text}")
        return [f.text for f in findings if not f.refuse]

    def _signing_key(self) -> bytes | None:
        from mavlink.signing import SigningError, read_key_file

        try:
            return read_key_file(self.opts.signing_key) if self.opts.signing_key else None
        except SigningError as exc:
            raise SitlError(f"--signing-key: {exc}") from None

    def _initial_heading(self) -> float:
        """Face the first waypoint, as the boat did when the operator handed over."""
        from marv_autopilot.core.geo import LocalFrame

        ref = self.plan.reference or self.plan.home[:2]
        for item in self.plan.items[1:]:
            if item.command == NAV_WAYPOINT:
                n, e = LocalFrame(*ref).to_ned(item.lat, item.lon)
                return math.degrees(math.atan2(e, n)) % 360.0
        return 0.0

    def watch(self, say: Callable[[str], None]) -> None:
        """Report arming, modes, waypoints, failsafes, takeovers and completion through ``say``, one line each."""
        legs = sum(1 for seq in nav_order(self.plan.items) if seq in set(self.waypoint_seqs))
        self.watcher = RunWatcher({n: m.name for n, m in self.vehicle.modes.items()}, self.waypoint_seqs,
                                  legs, lambda: self.scorer.xte_rms)
        self._say = say
        self.stack.event_sink = lambda events: self._tell(self.watcher.events(self.t, events))

    def interrupt(self, why: str) -> None:
        """End the run at the next tick as Ctrl-C would (a signal handler calls this)."""
        if self._failure is None:
            self._failure = why
        self._stop.set()

    def _tell(self, lines: list[str]) -> None:
        for line in lines:
            self._say(line)

    def describe(self) -> str:
        mode = "lockstep" if self.opts.speedup == 0 else f"real time x{self.opts.speedup:g}"
        links = ", ".join(self.opts.mavlink) or "no MAVLink"
        lead = f", lead boat sailing {self.opts.lead} as system {self.opts.lead_sysid}" if self.opts.lead else ""
        mission = self.opts.mission or self.opts.lead or DEFAULT_MISSION.name
        return (f"{PRODUCT_NAME} {__version__} SITL, {len(self.waypoint_seqs)} waypoints from "
                f"{mission}, {mode}, seed {self.opts.seed}, {links}{lead}; "
                f"{describe_identity(model_identity(self.opts.model_file))}")

    @property
    def t(self) -> float:
        return self._k * SIM_DT

    def step(self) -> None:
        """One 10 ms tick of the world; the autopilot runs every ``MARV_LOOP_HZ`` tick."""
        self._k += 1
        t = self._k * SIM_DT
        # the world
        self.dbw.step(t)
        throttle = self.engine.step(self.dbw.throttle_pct, SIM_DT)
        # the TCU's RPS drives the hull's bucket if its model has one (no engine lag modelled
        # astern: the autopilot's modes never back up)
        self.vessel.step(throttle, self.dbw.steering_deg, self.dbw.reverse_pct)
        lead = self.lead
        if lead is not None:
            lead.step()
        # the autopilot: the true state is read out only on the ticks the INS or the loop run
        ins_due, control = self.ins.due(t), self._k % self._control_every == 0
        if not (ins_due or control):
            return
        north, east, psi = self.vessel.eta
        u, v, r = self.vessel.nu
        stack = self.stack
        if ins_due:   # the accelerations (one more model evaluation) only when the INS sends
            data = self.ins.step(t, north, east, psi, u, v, r, *self.vessel.nu_dot)
            if data:
                stack.feed_ins(data, t)
        if control:
            out = stack.control(t)
            self.output = out
            active = out.mission_seq if (out.armed and out.mission_state == MissionState.ACTIVE) else None
            self.scorer.sample(north, east, u, active, out.speed_tracked, out.speed_ref)
            following = None
            if lead is not None:
                following = lead.score(t, self._control_every * SIM_DT, (north, east), self.vehicle)
                lead.deliver(t)
                if self._follow_pending and t >= FOLLOW_START_S:
                    self._start_follow(t)
            if stack.signals is not None:
                stack.log_signals(t, {"true_north": north, "true_east": east, "true_psi": psi, "true_u": u,
                                      "true_v": v, "true_r": r, "throttle_actual_pct": throttle,
                                      "steering_actual_deg": self.dbw.steering_deg, **(following or {})})
            if self._completed_at is None and out.mission_state == MissionState.COMPLETE:
                self._completed_at = t
            stack.communicate(t)
            if self.watcher is not None:
                self._tell(self.watcher.state(t, self.vehicle.failsafe.active, out.mission_state))

    def _start_follow(self, t: float) -> None:
        """--lead with --auto: FOLLOW, then arm (the operator engages 12 V Auto), as a ground station
        would ask; still refused after FOLLOW_TRIES_S (no report heard), the run ends with the reason."""
        result = self.vehicle.request_mode(int(ModeNumber.FOLLOW), t)
        if result.ok:
            result = self.vehicle.request_arm(True, t=t)
        if result.ok:
            self._follow_pending = False
        elif t >= FOLLOW_START_S + FOLLOW_TRIES_S:
            self._follow_pending = False
            self._failure = f"FOLLOW not started: {result.reason}"
            self._stop.set()

    # ------------------------------------------------------------------------------------
    def done(self) -> bool:
        if self._stop.is_set() or self.stack.reboot_requested:
            return True
        t = self.t
        if self.opts.duration is not None and t >= self.opts.duration:
            return True
        limit = self.opts.wall_limit_s
        if limit is not None and time.monotonic() - self._wall0 > limit:
            self._failure = f"{WALL_LIMIT_FAILURE} of {limit:g} s exceeded at {t:.1f} s simulated"
            return True
        if self.opts.until_done:
            if self._completed_at is not None:
                return True
            if t >= self.opts.max_duration:
                self._failure = f"not completed within {self.opts.max_duration:g} s"
                return True
        return False

    def run(self) -> dict:
        """Run to the end (or Ctrl-C / ``stop()``) and return the report."""
        self._wall0 = time.monotonic()
        clock = self.clock
        # Everything built so far (modules, the stack, the world) lives as long as the run; frozen,
        # the collector stops re-scanning it in every full collection. The loop itself makes few
        # reference cycles, so what is left to collect is small.
        gc.freeze()
        try:
            while not self.done():
                clock.wait_until((self._k + 1) * SIM_DT)
                self.step()
        finally:
            gc.unfreeze()
        return self.report()

    def start(self) -> None:
        """Run in a background thread (for tests and tools that drive the vehicle over MAVLink)."""
        self._thread = threading.Thread(target=self.run, name="marv-sitl", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def close(self) -> None:
        self.stop()
        self.stack.close()
        for bus in (self._acu_bus, self._units_bus):
            bus.shutdown()
        if self.lead is not None:
            self.lead.close()

    # ------------------------------------------------------------------------------------
    def report(self, interrupted: bool = False) -> dict:
        out = self.output
        seq = out.mission_seq if out else 0
        completed = self._completed_at is not None
        reached = len(self.waypoint_seqs) if completed else sum(1 for s in self.waypoint_seqs if s < seq)
        report = {
            "completed": completed,
            "waypoints_reached": reached,
            "waypoints_total": len(self.waypoint_seqs),
            "sim_time_s": round(self.t, 3),
            "completion_time_s": round(self._completed_at, 3) if completed else None,
            "wall_time_s": round(time.monotonic() - self._wall0, 3),
            **self.scorer.result(),
            **(self.lead.report() if self.lead is not None else {}),
            "failure": None if completed else (self._failure or ("interrupted" if interrupted else None)),
            "seed": self.opts.seed,
            "log_dir": str(self.log_dir) if self.log_dir else None,
            "log_errors": self.stack.log_errors,
            "model": model_identity(self.opts.model_file),
            "plant_model": model_identity(self.opts.plant_model_file or self.opts.model_file),
            "options": {k: v for k, v in asdict(self.opts).items()},
            "version": __version__,
        }
        return report

    def summary_line(self, report: dict) -> str:
        state = "completed" if report["completed"] else "not completed"
        return (f"marv sitl: {state}: {report['waypoints_reached']}/{report['waypoints_total']} waypoints in "
                f"{report['sim_time_s']:.1f} s simulated ({report['wall_time_s']:.1f} s wall), "
                f"XTE RMS {report['xte_rms_m']:.2f} m, speed error RMS {report['speed_err_rms_mps']:.2f} m/s")
