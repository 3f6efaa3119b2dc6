"""The simulated lead boat with its base-station unit on the air: inside the SITL or as ``marv lead``.

``LeadPublisher`` steps the lead's hull, takes the unit's fixes at their rate and puts its
HEARTBEAT and position messages on the simulated radio; what has arrived by ``t`` comes out of
``heard``. The SITL frames those as the lead's MAVLink bytes onto its ``HeardLink`` in lockstep;
``run_lead`` sends them from the lead's own system id on real links, in real time, so that a
ground station sees a second vehicle (and the follower hears it as it would hear QGroundControl
streaming a phone's position).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from marv_autopilot.app.clock import RealTimeClock
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.files.mission_plan import MissionFileError, MissionPlan
from marv_autopilot.files.missions import load_mission
from mavlink.lead import LEAD_COMPID, LEAD_SYSID, lead_follow_target, lead_heartbeat, lead_position
from sitl.dynamics import MAX_DT, Disturbance
from sitl.lead import LeadBoat, LeadState
from sitl.lead_radio import LeadRadio, RadioSettings

LEAD_SPEED_DEFAULT = 5.0   # m/s where neither --lead-speed nor the lead's mission sets one: what the boat keeps
                           # up with at its default MARV_THR_MAX of 50 % (faster leads need more throttle)
HEARTBEAT_S = 1.0


class LeadError(ValueError):
    """A lead option or mission that cannot be sailed; the message says which and why."""


@dataclass
class LeadOptions:
    """The lead's options as ``marv sitl --lead`` and ``marv lead`` name them."""

    mission: str
    speed: float | None = None      # --lead-speed: legs the mission gives no speed (default: its cruise speed)
    rate_hz: float = 5.0            # --lead-rate
    latency_s: float = 0.2          # --lead-latency
    loss: float = 0.0               # --lead-loss
    noise_m: float = 0.0            # --lead-noise
    sysid: int = LEAD_SYSID         # --lead-sysid
    follow_target: bool = False     # --lead-follow-target: FOLLOW_TARGET beside GLOBAL_POSITION_INT


def load_lead_plan(opts: LeadOptions) -> tuple[MissionPlan, float]:
    """The lead's mission and its default leg speed, or LeadError."""
    try:
        plan = load_mission(opts.mission)
    except MissionFileError as exc:
        raise LeadError(f"--lead {exc}") from None
    if not plan.waypoints():
        raise LeadError(f"--lead {opts.mission}: no waypoint for the lead to sail")
    speed = opts.speed if opts.speed is not None else (plan.cruise_speed or LEAD_SPEED_DEFAULT)
    if not (math.isfinite(speed) and 0.0 < speed <= 15.0):
        raise LeadError(f"--lead-speed {speed!r}: must be in (0, 15] m/s")
    if not 1 <= opts.sysid <= 255:
        raise LeadError(f"--lead-sysid {opts.sysid}: must be 1..255")
    return plan, speed


class LeadPublisher:
    """The lead boat, its unit and its radio, stepped ``dt`` at a time from t = 0."""

    def __init__(self, opts: LeadOptions, frame: LocalFrame, seed: int = 0, dt: float = MAX_DT,
                 environment: Disturbance | None = None) -> None:
        plan, speed = load_lead_plan(opts)
        try:
            self.radio = LeadRadio(RadioSettings(opts.rate_hz, opts.latency_s, opts.loss, opts.noise_m), seed)
        except ValueError as exc:
            raise LeadError(str(exc)) from None
        self.opts = opts
        self.frame = frame
        self.plan = plan
        self.boat = LeadBoat(plan, frame, speed, dt=dt, environment=environment)
        self._next_heartbeat = 0.0
        self.last_fix_t: float | None = None   # the sample time of the newest fix heard

    @property
    def t(self) -> float:
        return self.boat.t

    def state(self) -> LeadState:
        """The lead's true state (for scoring; the follower only hears the fixes)."""
        return self.boat.state()

    def step(self) -> None:
        """Advance the lead by one ``dt`` and put what is due on the air."""
        self.boat.step()
        t = self.boat.t
        if t + 1e-9 >= self._next_heartbeat:
            self._next_heartbeat += HEARTBEAT_S
            self.radio.send(t, (None, lead_heartbeat()))
        if self.radio.fix_due(t):
            fix = self.radio.fix(self.boat.state())
            for msg in self._messages(fix):
                self.radio.send(t, (fix.t, msg))

    def _messages(self, fix: LeadState) -> list[Any]:
        lat, lon = self.frame.to_geodetic(fix.north, fix.east)
        ms = round(fix.t * 1000.0)
        out = [lead_position(ms, lat, lon, fix.vel_n, fix.vel_e, fix.psi)]
        if self.opts.follow_target:
            out.append(lead_follow_target(ms, lat, lon, fix.vel_n, fix.vel_e, fix.psi, fix.r, self.opts.noise_m))
        return out

    def heard(self, t: float) -> list[Any]:
        """The lead's messages that have come over the radio by ``t``."""
        out = []
        for fix_t, msg in self.radio.receive(t):
            if fix_t is not None:
                self.last_fix_t = fix_t if self.last_fix_t is None else max(self.last_fix_t, fix_t)
            out.append(msg)
        return out

    def report_age(self, t: float) -> float | None:
        """Seconds since the newest fix the follower has heard was taken (None before the first)."""
        return None if self.last_fix_t is None else t - self.last_fix_t


@dataclass
class LeadRunOptions:
    lead: LeadOptions
    mavlink: list[str] = field(default_factory=lambda: ["udpout:127.0.0.1:14550"])
    speedup: float = 1.0
    duration: float | None = None
    until_done: bool = False
    seed: int = 0


def run_lead(opts: LeadRunOptions, stop: Callable[[], bool] = lambda: False) -> dict:
    """``marv lead``: the lead in real time on ``opts.mavlink``; returns a short summary of the run."""
    from mavlink.links import LinkError, open_link

    plan, _speed = load_lead_plan(opts.lead)
    frame = LocalFrame(plan.home[0], plan.home[1])
    publisher = LeadPublisher(opts.lead, frame, opts.seed)
    links = []
    try:
        for i, url in enumerate(opts.mavlink):
            try:
                links.append(open_link(url, opts.lead.sysid, LEAD_COMPID, link_id=i))
            except (OSError, LinkError) as exc:
                raise LeadError(f"--mavlink {url}: {getattr(exc, 'strerror', None) or exc}") from None
        clock = RealTimeClock(opts.speedup)
        wall0 = time.monotonic()
        while not stop():
            if opts.duration is not None and publisher.t >= opts.duration:
                break
            if opts.until_done and publisher.boat.finished:
                break
            clock.wait_until(publisher.t + publisher.boat.hull.dt)
            publisher.step()
            for msg in publisher.heard(publisher.t):
                for link in links:
                    link.send(msg)
            for link in links:
                link.receive()   # a ground station's traffic: read and let go (it keeps udpin peers alive)
        state = publisher.state()
        return {"sim_time_s": round(publisher.t, 3), "wall_time_s": round(time.monotonic() - wall0, 3),
                "finished": publisher.boat.finished, "sent": publisher.radio.sent, "lost": publisher.radio.lost,
                "north_m": round(state.north, 1), "east_m": round(state.east, 1)}
    finally:
        for link in links:
            link.close()
