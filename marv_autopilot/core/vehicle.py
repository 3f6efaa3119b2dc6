"""The vehicle: the mode machine, arming through the DbW interlock, and the control loop around them.

Pure and clock-driven: ``step(t, nav, dbw)`` once per control tick (MARV_LOOP_HZ) returns the
command for the CAN bridge; requests from MAVLink or the OCU return a ``Result``; what the
edges must report comes out of ``drain_events``. One subject: what each request and each tick
mean for the mode, the arming and the mission in force, so it stays one class. What it owns
keeps its own rules: the uploaded lists, home and local frame in ``plan.Plan``; demand to
command in ``helm.Helm``; the pre-arm checks in ``arming``, the geofence in ``fence``, every
failsafe in the one ``failsafe.FailsafeManager``, whose decision ``step`` applies each tick.

Arming follows the real PDU interlock (``interlock.DbwInterlock``): ``request_arm(True)`` runs the
pre-arm checks and asks for control; the vehicle is armed once the operator has engaged 12 V Auto and
NCU and TCU report the ACU (until then the request is IN_PROGRESS: ``arm_waiting``, and a wait
that ends unarmed says why in ``arm_failure``); 12 V Auto off is a takeover (disarmed, MANUAL, the
mission paused where it was). Disarming pauses the mission; arming again resumes the same item.
Shore-side sticks (``pilot_input``) drive the piloted modes only while armed.
"""

from __future__ import annotations

import math

from marv_autopilot.core import arming
from marv_autopilot.core.events import (ACCEPTED, ARM_WAITING, ArmedChanged, Event, HomeChanged, ItemReached,
                                        MissionChanged, ModeChanged, NavStatus, Result, StatusText, Takeover,
                                        VehicleOutput)
from marv_autopilot.core.failsafe import QUIET, Action, Decision, FailsafeManager, Inputs
from marv_autopilot.core.fence import FenceMonitor
from marv_autopilot.core.follow import FollowState, LeadReport, LeadTracker
from marv_autopilot.core.geo import distance
from marv_autopilot.core.geo import bearing as geo_bearing
from marv_autopilot.core.guidance import Guidance
from marv_autopilot.core.guidance.base import GuidanceOutput, Point
from marv_autopilot.core.guidance.breadcrumbs import Breadcrumbs
from marv_autopilot.core.helm import Helm
from marv_autopilot.core.interlock import DbwInterlock
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.manual_input import PilotInput, PilotInputs
from marv_autopilot.core.mission.checks import check_for_auto
from marv_autopilot.core.mission.items import MissionItem, MissionType, position_problem
from marv_autopilot.core.mission.sequencer import Completed, MissionState, Reached, Sequencer, SetHome, Text
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.modes import Idle, ModeNumber, Steer, make_modes
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.plan import Plan
from marv_autopilot.core.types import WP_NAV_SCENARIO, DbwStatus, NavState, Severity, finite


class Vehicle:
    """Modes, mission sequencing, arming and the control loop of the MARV."""

    def __init__(self, params: ParamStore, model: VesselModel,
                 home: tuple[float, float, float] | None = None) -> None:
        self.params = params
        # a live view for what reads them every tick (the failsafe manager, position_ok, fence_breach)
        self._p = params.view()
        self.model = model
        self.modes = make_modes()
        self.mode = ModeNumber.INITIALISING
        self.plan = Plan(self._p)      # the uploaded lists, home, the local frame and the fence in it
        self.sequencer = Sequencer(params)
        self.guidance = Guidance(params)
        self.helm = Helm(params, model)   # the regulators and the Limiter: demand to command
        self.nav: NavState | None = None
        self.dbw = DbwStatus()
        self.position: Point = (0.0, 0.0)
        self.last_output: VehicleOutput | None = None
        self._steered: GuidanceOutput | None = None   # the last guidance output, for nav_status
        self.failsafe = FailsafeManager(self._p)
        self._decision: Decision = QUIET   # the failsafe manager's of the last tick
        self.fence_status = FenceMonitor()
        self.guided_target_fresh = False
        self.pilot = PilotInputs()     # shore-side sticks (MANUAL_CONTROL / RC_CHANNELS_OVERRIDE)
        self.breadcrumbs = Breadcrumbs(params["SRTL_ACCURACY"], params.get_int("SRTL_POINTS"))
        self.lead = LeadTracker(params)   # FOLLOW's lead boat, from its position reports
        self._events: list[Event] = []
        self.interlock = DbwInterlock()
        self._armed = False
        self._t: float | None = None
        if home is not None:
            self.plan.apply_home(*home)
            self._home_moved()

    # --- state -------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def arm_waiting(self) -> bool:
        """An arm request is waiting for the operator's 12 V Auto (and the units to latch the ACU)."""
        return self.interlock.waiting and not self._armed

    @property
    def arm_failure(self) -> str:
        """Why the last wait for 12 V Auto ended unarmed."""
        return self.interlock.arm_failure

    def pilot_input(self, pilot: PilotInput) -> None:
        """Shore-side sticks; they act only in a piloted mode, while armed (12 V Auto given)."""
        self.pilot.update(pilot)

    @property
    def pilot_sticks(self) -> PilotInput | None:
        """The sticks, if younger than RC_OVERRIDE_TIME (else None: the mode stops)."""
        return self.pilot.fresh(self._now(None), self._p["RC_OVERRIDE_TIME"])

    @property
    def failsafes_active(self) -> frozenset[str]:
        """Names of the active failsafes (HEARTBEAT system_status CRITICAL while any)."""
        return self._decision.active

    def gcs_heartbeat(self, t: float, sysid: int) -> None:
        """Feed the GCS-loss watchdog; only the configured GCS (SYSID_MYGCS) counts, not companions."""
        if isinstance(sysid, int) and sysid == self.params.get_int("SYSID_MYGCS") \
                and finite(t):
            self.failsafe.gcs_heartbeat(t)

    @property
    def nav_status(self) -> NavStatus:
        """NAV_CONTROLLER_OUTPUT's numbers (built when asked: 1 Hz): the heading and cross-track of the
        last tick that steered, the distance and bearing to the guidance's target from where the boat
        is now (a loitering boat drifts with no guidance running, and the last output's would be stale)."""
        g = self._steered
        if g is None:
            return NavStatus()
        target = self.guidance.target
        wp_dist, target_bearing = g.wp_dist, g.target_bearing
        if target is not None and self.position_ok:
            wp_dist, target_bearing = distance(self.position, target), geo_bearing(self.position, target)
        return NavStatus(nav_bearing=math.degrees(g.heading_ref), target_bearing=math.degrees(target_bearing),
                         wp_dist=wp_dist, xtrack=g.xtrack)

    @property
    def mission_seq(self) -> int:
        return self.sequencer.current

    @property
    def mission_state(self) -> int:
        return int(self.sequencer.state)

    def drain_events(self) -> list[Event]:
        out, self._events = self._events, []
        return out

    def report(self, text: str, severity: int = Severity.INFO) -> None:
        """A message from another room (e.g. the estimator switching source) for the GCS and OCU."""
        self._text(severity, text)

    def _text(self, severity: int, text: str) -> None:
        self._events.append(StatusText(severity, text))

    @property
    def position_ok(self) -> bool:
        """A trusted, fresh, finite navigation state exists."""
        nav = self.nav
        if nav is None or not nav.trusted or self.plan.frame is None:
            return False
        if not finite(nav.lat, nav.lon, nav.psi, nav.u, nav.r):
            return False
        return self._t is None or self._t - nav.t <= self._p["FS_TIMEOUT"]

    # --- checks ------------------------------------------------------------------------
    def arming_state(self) -> arming.ArmingState:
        return arming.ArmingState(
            position_ok=self.position_ok, dbw=self.dbw, auto_selected=self.mode == ModeNumber.AUTO,
            mission_loaded=self.sequencer.state != MissionState.NO_MISSION, params=self.params,
            model=self.model, fence=self.plan.fence, position=self.position if self.position_ok else None)

    def prearm_failures(self) -> list[str]:
        """Each failing pre-arm check as its "PreArm: ..." text (empty: ready, or ARMING_CHECK 0)."""
        if not self.params.get_int("ARMING_CHECK"):
            return []
        return arming.prearm_failures(self.arming_state())

    def fence_breach(self) -> str | None:
        """Why the boat is outside the fence now (None: inside, fence off, or no position)."""
        if not int(self._p["FENCE_ENABLE"]) or self.plan.fence.empty or not self.position_ok:
            return None
        return self.plan.fence.breach(self.position, self.params["FENCE_MARGIN"])

    # --- requests ------------------------------------------------------------------------
    def request_mode(self, custom_mode: int, t: float | None = None) -> Result:
        number = custom_mode if isinstance(custom_mode, int) else None
        if isinstance(custom_mode, float) and custom_mode.is_integer():
            number = int(custom_mode)
        mode = self.modes.get(number) if number is not None else None
        if mode is None or not mode.user_selectable:
            return Result("FAILED", f"mode {custom_mode} not available")
        return self._set_mode(mode.number, self._now(t), requested=True)

    def _now(self, t: float | None) -> float:
        return t if t is not None else (self._t if self._t is not None else 0.0)

    def _set_mode(self, number: int, t: float, requested: bool = False, reason: str = "") -> Result:
        new = self.modes[number]
        if new.requires_position and not self.position_ok:
            return Result("FAILED", f"{new.name} requires a position estimate")
        if number == ModeNumber.AUTO:
            empty = check_for_auto(self.plan.missions[MissionType.MISSION])
            if empty:
                return Result("DENIED", f"AUTO: {empty}")
        denied = new.denied(self, t) if number != self.mode else None
        if denied:
            return Result("DENIED", f"{new.name}: {denied}")
        if number == self.mode:
            return ACCEPTED
        if requested and not new.piloted:
            self.pilot.clear()   # sticks left behind do not keep a shore-control failsafe alive
        refusal = new.enter(self, t)
        if refusal:
            return Result("FAILED", f"{new.name}: {refusal}")
        self.modes[self.mode].exit(self, t)
        self.mode = number
        self._events.append(ModeChanged(number))
        if reason:
            self._text(Severity.WARNING if not requested else Severity.INFO, reason)
        return ACCEPTED

    def request_arm(self, arm: bool, force: bool = False, t: float | None = None) -> Result:
        t = self._now(t)
        if not arm:
            return self._disarm(t, "Disarmed")
        if self._armed:
            return ACCEPTED
        mode = self.modes[self.mode]
        if not mode.allows_arming:
            return Result("FAILED", f"Arming not allowed in {mode.name}")
        if not self.params.get_int("ARMING_CHECK"):
            self._text(Severity.WARNING, "Arming checks disabled (ARMING_CHECK 0)")
        elif not force:
            failures = self.prearm_failures()
            if failures:
                for text in failures:
                    self._text(Severity.CRITICAL, text)
                return Result("FAILED", failures[0])
        if self.interlock.request(t):
            self._text(Severity.INFO, f"Arming: engage 12 V Auto within {self._p['MARV_ARM_WAIT']:g} s")
        return Result(ARM_WAITING, "waiting for 12 V Auto")

    def _disarm(self, t: float, text: str) -> Result:
        self.interlock.release(self.dbw.auto_12v, f"Arming cancelled: {text}")
        self._set_armed(False, text)
        self.sequencer.pause()
        return ACCEPTED

    def _set_armed(self, armed: bool, text: str = "") -> None:
        if armed != self._armed:
            self._armed = armed
            self.pilot.clear()   # sticks count from the arming on: old ones neither drive nor trip the failsafe
            self._events.append(ArmedChanged(armed))
            if text:
                self._text(Severity.INFO if armed else Severity.NOTICE, text)

    def start_mission(self, first: int | None = None, t: float | None = None) -> Result:
        t = self._now(t)
        empty = check_for_auto(self.plan.missions[MissionType.MISSION])
        if empty:
            return Result("DENIED", empty)
        if first is not None and not 1 <= first <= self.sequencer.total:
            return Result("DENIED", f"item {first} is not in the mission")
        if self.mode == ModeNumber.AUTO and self.sequencer.state == MissionState.ACTIVE and first is None:
            return ACCEPTED
        if first is not None:
            self.sequencer.set_current(first, self.position if self.position_ok else None, t)
            if self.sequencer.state == MissionState.ACTIVE:
                return ACCEPTED
        elif self.sequencer.state == MissionState.COMPLETE:
            self.sequencer.set_current(1, None, t)
        return self._set_mode(ModeNumber.AUTO, t, requested=True)

    def set_mission_current(self, seq: int, t: float | None = None) -> Result:
        t = self._now(t)
        reason = self.sequencer.set_current(int(seq), self.position if self.position_ok else None, t)
        if reason:
            return Result("DENIED", reason)
        self.guidance.reset()
        return ACCEPTED

    def set_mission(self, mission_type: int, items: list[MissionItem], t: float | None = None) -> Result:
        """Keep an uploaded list if the plan takes it, and put a new MISSION in force."""
        t = self._now(t)
        result, findings = self.plan.store(mission_type, items)
        if not result.ok:
            return result
        self._events.append(MissionChanged(mission_type))
        for finding in findings:
            self._text(Severity.WARNING, f"Mission: {finding.text}")
        if mission_type == MissionType.MISSION:
            running = self.sequencer.state == MissionState.ACTIVE
            seq = self.sequencer.current
            self.sequencer.load(list(items))
            self.guidance.reset()
            if self.sequencer.state == MissionState.NO_MISSION and self.mode == ModeNumber.AUTO:
                self._set_mode(ModeNumber.HOLD, t, reason="Mission cleared: HOLD")
            elif running and self.mode == ModeNumber.AUTO and self.position_ok:
                self.sequencer.start(t, self.position, self.plan.frame, clamp(seq, 1, self.sequencer.total))
        return ACCEPTED

    def goto(self, lat: float, lon: float, speed: float | None = None, t: float | None = None) -> Result:
        """GUIDED to (lat, lon): the target is set first, so that GUIDED starts with it."""
        t = self._now(t)
        refused = self.modes[ModeNumber.GUIDED].goto(self, lat, lon, speed)
        if refused:
            return refused
        if self.mode != ModeNumber.GUIDED:
            self.guided_target_fresh = True
            result = self._set_mode(ModeNumber.GUIDED, t, requested=True)
            if not result.ok:
                return result
        self.guidance.reset()
        return ACCEPTED

    def guided_velocity(self, heading: float, speed: float, turn_rate: float | None = None,
                        t: float | None = None) -> Result:
        """GUIDED: hold ``heading`` (rad) or turn at ``turn_rate`` (rad/s), at ``speed`` (m/s, at most the
        GUIDED speed as ArduPilot constrains it); must be renewed within 3 s."""
        if self.mode != ModeNumber.GUIDED:
            return Result("DENIED", "not in GUIDED")
        refused = self.modes[ModeNumber.GUIDED].set_velocity(self, heading, speed, turn_rate, self._now(t))
        return Result("DENIED", refused) if refused else ACCEPTED

    def set_speed(self, speed: float, t: float | None = None) -> Result:
        if not finite(speed) or speed <= 0 \
                or speed > self.params["MARV_SPEED_MAX"]:
            return Result("DENIED", f"speed {speed} m/s outside 0..{self.params['MARV_SPEED_MAX']:g}")
        if self.mode == ModeNumber.AUTO or self.sequencer.state == MissionState.ACTIVE:
            self.sequencer.speed = float(speed)
        self.modes[ModeNumber.GUIDED].speed = float(speed)
        return ACCEPTED

    def set_home(self, lat: float, lon: float, alt: float = 0.0, use_current: bool = False,
                 t: float | None = None) -> Result:
        if use_current:
            if not self.position_ok:
                return Result("FAILED", "no position to set home at")
            lat, lon = self.nav.lat, self.nav.lon
        result = self.plan.set_home(lat, lon, alt, (self.nav.lat, self.nav.lon) if self.position_ok else None)
        if result.ok:
            self._home_moved()
        return result

    def _home_moved(self) -> None:
        """A new home: SMART_RTL's path starts again there, and the edges are told."""
        self._restart_path()
        self._events.append(HomeChanged(*self.plan.home))

    def _restart_path(self) -> None:
        """A new home, or a new frame for the points: SMART_RTL's path starts again at home, and the
        sequencer's RTL items go to home where it now is in the frame."""
        home = self.plan.home_point
        self.sequencer.home = home
        if home is not None:
            self.breadcrumbs.reset(home, self.params["SRTL_ACCURACY"], self.params.get_int("SRTL_POINTS"))

    def set_reference(self, lat: float, lon: float) -> Result:
        """Move the local frame's origin (the thesis's reference position); the path sailed and the
        leg in hand were in the old frame."""
        result = self.plan.set_reference(lat, lon)
        if result.ok:
            self._restart_path()
            self.sequencer.leg_start = None
            self.guidance.reset()
        return result

    # --- callbacks from modes -------------------------------------------------------------
    def mission_done_behaviour(self, t: float, where: Point | None, text: str) -> None:
        """At the mission's end, MIS_DONE_BEHAVE: 0 HOLD, 1 LOITER (station keeping where the boat is),
        2 ACRO (HOLD here: ACRO steers by the operator's sticks, and there are none at a mission's end),
        3 MANUAL. ArduPilot stays in AUTO to loiter; the mode changes here so the GCS shows what the boat does."""
        behave = self.params.get_int("MIS_DONE_BEHAVE")
        if behave == 1:
            self.modes[ModeNumber.LOITER].next_center = where
            target = ModeNumber.LOITER
        elif behave == 3:
            target = ModeNumber.MANUAL
        else:
            target = ModeNumber.HOLD
        result = self._set_mode(target, t)
        if not result.ok:
            self._set_mode(ModeNumber.HOLD, t)
        self._text(Severity.INFO, f"{text}: {self.modes[self.mode].name}")

    def report_reached_target(self) -> None:
        self._text(Severity.INFO, "Reached destination")

    def fall_back(self, number: ModeNumber, t: float, text: str) -> None:
        """A mode cannot go on (FOLLOW's lead lost): switch to ``number`` and say why."""
        self._set_mode(number, t)
        self._text(Severity.WARNING, text)

    # --- FOLLOW's lead ----------------------------------------------------------------------
    def lead_report(self, report: LeadReport, t: float | None = None) -> None:
        """Another system's position (GLOBAL_POSITION_INT, FOLLOW_TARGET); the lead's is kept."""
        self.lead.report(self._now(t), report)

    @property
    def follow_state(self) -> FollowState | None:
        """FOLLOW's lead, point, report age and separation this tick; None outside FOLLOW."""
        return self.modes[ModeNumber.FOLLOW].state if self.mode == ModeNumber.FOLLOW else None

    # --- the loop ------------------------------------------------------------------------
    def _update_nav(self, t: float, nav: NavState | None) -> None:
        self.nav = nav
        if nav is None or not nav.trusted or position_problem(nav.lat, nav.lon):
            return
        plan = self.plan
        if plan.home is None:   # the first home also sets the frame, if no reference has
            plan.apply_home(nav.lat, nav.lon, 0.0)
            self._home_moved()
            self._text(Severity.INFO, "Home set at the first trusted fix")
        self.position = plan.frame.to_ned(nav.lat, nav.lon)
        self.guidance.observe(nav)
        if self.mode != ModeNumber.SMART_RTL:   # the path sailed, whoever steers (the operator rides it too)
            lost = self.breadcrumbs.record(self.position)
            if lost:
                self._text(Severity.WARNING, lost)

    def _handle_ocu(self, t: float, dbw: DbwStatus) -> None:
        if dbw.start_requested is not None:
            scenario, dbw.start_requested = dbw.start_requested, None
            if scenario != WP_NAV_SCENARIO:
                self._text(Severity.WARNING, f"OCU scenario {scenario} not supported; 7 WP_NAV is")
            else:
                result = self._set_mode(ModeNumber.AUTO, t, requested=True)
                if result.ok:
                    result = self.request_arm(True, t=t)
                if not result.ok:
                    self._text(Severity.WARNING, f"COULD NOT START: {result.reason}")
        if dbw.reset_requested:
            dbw.reset_requested = False
            self._disarm(t, "OCU reset: disarmed")

    def _interlock(self, t: float, dbw: DbwStatus) -> None:
        step = self.interlock.update(t, dbw, self._armed, self._p["MARV_ARM_WAIT"])
        if step.took_over:
            self._set_armed(False)
            self.sequencer.pause()
            self._set_mode(ModeNumber.MANUAL, t)
            cause = "PDU after DbW failure" if "DBW" in self.failsafe.active else "Operator takeover"
            self._events.append(Takeover(cause))
            self._text(Severity.WARNING, f"{cause}: 12 V Auto off, MANUAL")
        if step.timed_out:
            self._text(Severity.WARNING, step.timed_out)
        if step.released:
            self.sequencer.pause()
            self._text(Severity.WARNING, "Disarmed: NCU/TCU released the ACU")
        self._set_armed(step.armed, "Armed: 12 V Auto with the ACU in control" if step.armed else "Disarmed")

    def _failsafes(self, t: float, position_ok: bool) -> Decision:
        """Ask the failsafe manager and apply its action (it never acts once the operator has taken over)."""
        controlling = self._armed or self.interlock.want_control
        breach = self.fence_breach()
        self.fence_status.update(t, breach)
        decision = self.failsafe.update(t, Inputs(
            controlling=controlling, position_ok=position_ok,
            needs_position=self.mode != ModeNumber.INITIALISING and self.modes[self.mode].requires_position,
            in_auto=self.mode == ModeNumber.AUTO, dbw_problems=self.interlock.problems(self.dbw),
            fence_breach=breach, pilot_silence=self._pilot_silence(t)))
        for severity, text in decision.texts:
            self._text(severity, text)
        if decision.action == Action.NONE:
            return decision
        if decision.action == Action.RTL and self.mode != ModeNumber.RTL:
            self.sequencer.pause()
            if not self._set_mode(ModeNumber.RTL, t).ok:
                self._failsafe_hold(t)
        elif decision.action in (Action.HOLD, Action.DISARM):
            self._failsafe_hold(t, piloted="RC" in decision.entered)
        if decision.action == Action.DISARM:
            self._disarm(t, "Navigation lost: disarmed")
        return decision

    def _pilot_silence(self, t: float) -> float | None:
        """Seconds since the last sticks, while they drive a piloted mode armed (or their failsafe is on)."""
        last = self.pilot.last
        if last is None or not self._armed or not (self.modes[self.mode].piloted or "RC" in self.failsafe.active):
            return None
        return t - last.t

    def _failsafe_hold(self, t: float, piloted: bool = False) -> None:
        """HOLD, except in MANUAL where the operator rides, unless shore-side sticks drove MANUAL."""
        exempt = (ModeNumber.HOLD, ModeNumber.INITIALISING) if piloted else \
            (ModeNumber.HOLD, ModeNumber.MANUAL, ModeNumber.INITIALISING)
        if self.mode not in exempt:
            self.sequencer.pause()
            self._set_mode(ModeNumber.HOLD, t)

    def step(self, t: float, nav: NavState | None, dbw: DbwStatus) -> VehicleOutput:
        """One control tick: read the state, run the mode, control, limit, report."""
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        self.dbw = dbw
        self._update_nav(t, nav)
        position_ok = self.position_ok   # nav, t and frame stay as they are until the mode has run
        if self.mode == ModeNumber.INITIALISING and position_ok:
            self._set_mode(ModeNumber.MANUAL, t)
        self._handle_ocu(t, dbw)
        self._interlock(t, dbw)
        decision = self._decision = self._failsafes(t, position_ok)
        failsafe = bool(decision.active)
        mode = self.modes[self.mode]
        demand = mode.update(self, t) if (position_ok or not mode.requires_position) else Idle()
        self._collect_sequencer_events(t)
        helmed = self.helm.command(demand, self.nav, self._armed and not decision.zero_throttle, dt)
        g = demand.guidance if isinstance(demand, Steer) else None
        if g is not None:
            self._steered = g
        seq = self.sequencer
        out = VehicleOutput(
            command=helmed.command, want_control=self.interlock.want_control, armed=self._armed, mode=self.mode,
            mission_state=int(seq.state), mission_seq=seq.current, mission_total=seq.total,
            failsafe=failsafe,
            scenario_state=self.interlock.scenario_state(self._armed, failsafe, seq.state == MissionState.COMPLETE),
            speed_ref=helmed.speed_ref, speed_tracked=helmed.speed_tracked, heading_ref=helmed.heading_ref,
            xtrack=g.xtrack if g else 0.0, wp_dist=g.wp_dist if g else 0.0,
            target_bearing=g.target_bearing if g else 0.0)
        self.last_output = out
        return out

    def _collect_sequencer_events(self, t: float) -> None:
        for event in self.sequencer.drain():
            if isinstance(event, Reached):
                self._events.append(ItemReached(event.seq))
            elif isinstance(event, Text):
                self._text(event.severity, event.text)
            elif isinstance(event, SetHome):
                if event.use_current:
                    result = self.set_home(0.0, 0.0, use_current=True)
                else:
                    result = self.set_home(event.lat, event.lon, event.alt)
                if not result.ok:
                    self._text(Severity.WARNING, f"Mission DO_SET_HOME refused: {result.reason}")
            elif isinstance(event, Completed):
                if self.mode == ModeNumber.AUTO:
                    self.mission_done_behaviour(t, self.position, "Mission complete")
