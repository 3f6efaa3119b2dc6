"""The lead rescue boat MARV follows: its own hull, its own mission, its own skipper.

The thesis's concept (§1.1, §2.8): the WaveRunner follows a lead rescue boat that carries the
GNSS base-station unit. The lead here is one more ``VesselSim`` — the same force laws
(``marv_autopilot.core.model``) with the numbers of an ~11 m, 9 t twin-jet rescue boat — sailing a
mission file with the project's own sequencer (DO_CHANGE_SPEED speeds, waypoint hold times and
NAV_DELAY / loiter items as stops) and LOS guidance, steered by a plain skipper: a speed loop with
the hull's steady-state throttle as feed-forward, a PD heading loop, the bucket to stop.
Pure and clock-driven: ``step()`` advances it by one ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marv_autopilot.core.control.synthesis import holding_throttle
from marv_autopilot.core.geo import LocalFrame, wrap_pi
from marv_autopilot.core.guidance import LOS, Guidance
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.mission.sequencer import (
    FollowLeg,
    MissionState,
    Sequencer,
    TurnTo,
)
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore
from marv_autopilot.files.mission_plan import MissionPlan
from sitl.dynamics import MAX_DT, Disturbance, VesselSim

RESCUE_BOAT = VesselModel(
    m=9000.0, I_z=68000.0,            # 9 t; radius of gyration ~ L/4
    a=0.8, b=1.8, L=11.0,             # draught, half beam, waterline length
    d3=2.0, d2=-40.0, d1=900.0,       # 5.7 kN at 8 m/s, 13.6 kN at 17 m/s (top speed)
    X_u_lin=-700.0,
    y1=3000.0, y0=2000.0, n1=1.0e5, n0=5000.0, n_u=5000.0, N_r_lin=-50000.0,
    h=0.6, d_nozzle=0.333, u_rel=4612.5,  # twin jets as one: 30 m/s jet at full throttle
    l_nozzle=4.5,
    k_rev=0.5,                         # reversing buckets: the skipper stops with them
    u_ss=12.0, F_ss=7000.0,
)
"""An SSRS-style ~11 m rescue boat on MARV's hull laws (Fossen: M nu_dot + C nu + D nu = tau):
heavier, faster (17 m/s flat out) and slower to turn (~8 deg/s at 10 m/s) than the WaveRunner."""

NOZZLE_MAX_DEG = 25.0
NOZZLE_RATE_DEG_S = 30.0          # hydraulic steering
THROTTLE_RATE_PCT_S = 25.0        # the skipper's hand on the levers
HEADING_KP = 1.2                  # deg of nozzle per deg of heading error
HEADING_KD = 1.5                  # deg of nozzle per deg/s of yaw rate
SPEED_KP, SPEED_KI = 8.0, 1.5     # % per m/s, % per m s
STOP_REVERSE_PCT = 60.0           # bucket down while stopping from above STOP_SPEED
STOP_SPEED = 0.5                  # m/s
SKIPPER_PARAMS = {                # the lead's own guidance settings (a ParamStore of its own)
    "MARV_GUIDANCE": LOS, "MARV_LOS_LA": 40.0, "MARV_TURN_RATE": 7.0, "WP_RADIUS": 25.0,
    "MARV_U_RATE": 1.0, "MARV_DELTA_T": 2.0,
}
TURN_SPEED_SHARE = 0.6            # the skipper takes a 90 deg turn at about 60-75 % of the leg speed


@dataclass(frozen=True, slots=True)
class LeadState:
    """The lead's true state in the SITL's local frame: eta, over-ground velocity, yaw rate."""

    t: float
    north: float
    east: float
    psi: float
    vel_n: float
    vel_e: float
    r: float
    u: float

    @property
    def course(self) -> float:
        """The track direction: course over ground under way, the heading when (nearly) stopped."""
        if math.hypot(self.vel_n, self.vel_e) < STOP_SPEED:
            return self.psi
        return math.atan2(self.vel_e, self.vel_n)


def start_pose(plan: MissionPlan, frame: LocalFrame) -> tuple[float, float, float]:
    """(north, east, psi) the lead starts at: its plan's home, facing its first waypoint."""
    n0, e0 = frame.to_ned(plan.home[0], plan.home[1])
    for item in plan.waypoints():
        n, e = frame.to_ned(item.lat, item.lon)
        if math.hypot(n - n0, e - e0) > 1.0:
            return n0, e0, math.atan2(e - e0, n - n0)
    return n0, e0, 0.0


class LeadBoat:
    """The lead sailing ``plan`` at ``speed`` where the plan sets none, in ``frame`` (the SITL's)."""

    def __init__(self, plan: MissionPlan, frame: LocalFrame, speed: float, dt: float = MAX_DT,
                 model: VesselModel = RESCUE_BOAT, environment: Disturbance | None = None,
                 control_every: int = 5) -> None:
        if not plan.waypoints():
            raise ValueError("the lead's mission has no waypoint to sail")
        self.params = ParamStore(None)
        for name, value in SKIPPER_PARAMS.items():
            self.params.set(name, value)
        self.params.set("WP_SPEED", speed)
        self.params.set("MARV_U_MIN", min(TURN_SPEED_SHARE * speed, 10.0))
        self.frame = frame
        self.model = model
        self.hull = VesselSim(model, dt=dt, eta=start_pose(plan, frame), environment=environment)
        self.sequencer = Sequencer(self.params)
        self.sequencer.load(plan.items)
        self.guidance = Guidance(self.params)
        self._control_every = control_every
        self._k = 0
        self.throttle = self.nozzle = self.reverse = 0.0
        self.speed_ref = 0.0
        self._psi_ref = self.hull.eta[2]
        self._integral = 0.0
        self._ff: dict[float, float] = {}
        north, east, _ = self.hull.eta
        self.sequencer.start(0.0, (north, east), frame)

    @property
    def t(self) -> float:
        return self.hull.t

    @property
    def finished(self) -> bool:
        return self.sequencer.state == MissionState.COMPLETE

    def state(self) -> LeadState:
        north, east, psi = self.hull.eta
        u, _v, r = self.hull.nu
        vel_n, vel_e = self.hull.velocity_ned
        return LeadState(self.hull.t, north, east, wrap_pi(psi), vel_n, vel_e, r, u)

    def step(self) -> None:
        """One ``dt``: the skipper every ``control_every`` steps, the hull every step."""
        if self._k % self._control_every == 0:
            self._skipper(self._control_every * self.hull.dt)
        self._k += 1
        self.hull.step(self.throttle, self.nozzle, self.reverse)

    # --- the skipper ----------------------------------------------------------------------
    def _skipper(self, dt: float) -> None:
        north, east, psi = self.hull.eta
        u, _v, r = self.hull.nu
        t = self.hull.t
        directive = self.sequencer.update(t, (north, east), self.frame, psi)
        speed_ref, psi_ref = 0.0, self._psi_ref
        if isinstance(directive, FollowLeg):
            out = self.guidance.update(t, (north, east), psi, directive.leg)
            if out.reached:
                self.sequencer.leg_reached(t, (north, east), self.frame)
            speed_ref, psi_ref = (0.0, psi) if out.finished else (out.speed_ref, out.heading_ref)
        elif isinstance(directive, TurnTo):
            speed_ref, psi_ref = directive.speed, directive.heading
        # LoiterAt (a waypoint's hold time, a loiter) and Drift (NAV_DELAY) are stops: a rescue boat
        # waits where it is; the mission's end too
        self.speed_ref, self._psi_ref = speed_ref, psi_ref
        self._steer(psi, r, psi_ref, dt)
        self._drive(u, speed_ref, dt)

    def _steer(self, psi: float, r: float, psi_ref: float, dt: float) -> None:
        """PD on heading; positive nozzle turns to port, so a heading error to starboard asks for negative."""
        e = math.degrees(wrap_pi(psi_ref - psi))
        want = clamp(-HEADING_KP * e + HEADING_KD * math.degrees(r), -NOZZLE_MAX_DEG, NOZZLE_MAX_DEG)
        step = NOZZLE_RATE_DEG_S * dt
        self.nozzle += clamp(want - self.nozzle, -step, step)

    def _drive(self, u: float, speed_ref: float, dt: float) -> None:
        """Feed-forward throttle of the steady speed plus PI; the bucket when stopping under way."""
        if speed_ref <= 0.0:
            self._integral = 0.0
            self.throttle = 0.0
            self.reverse = STOP_REVERSE_PCT if u > STOP_SPEED else 0.0
            return
        self.reverse = 0.0
        key = round(speed_ref, 1)
        ff = self._ff.get(key)
        if ff is None:
            ff = self._ff[key] = holding_throttle(self.model, key)
        error = speed_ref - u
        want = ff + SPEED_KP * error + self._integral
        if 0.0 < want < 100.0:   # no wind-up against the throttle's stops
            self._integral += SPEED_KI * error * dt
        want = clamp(want, 0.0, 100.0)
        step = THROTTLE_RATE_PCT_S * dt
        self.throttle += clamp(want - self.throttle, -step, step)
