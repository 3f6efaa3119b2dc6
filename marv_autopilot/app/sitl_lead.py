"""The lead boat inside the SITL: stepped with the world, heard on a radio link, scored on the truth.

``marv sitl --lead FILE`` puts a ``LeadPublisher`` in the same lockstep as the WaveRunner. Its
messages are framed as its own MAVLink system and handed to a ``HeardLink`` of the vehicle's
endpoint as they arrive (delayed and lost as the options say), so the follower hears exactly
what it would hear from the base-station unit's radio, and a seeded run hears it the same way
every time. The scoring uses the lead's TRUE state: the station FOLLOW's own rule puts beside
the true lead, and the true separation.
"""

from __future__ import annotations

import math

from marv_autopilot.app.lead_runner import LeadOptions, LeadPublisher
from marv_autopilot.app.stack import LEAD_COLUMNS
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.files.mission_plan import MissionPlan
from mavlink.lead import HeardLink, LeadEncoder
from sitl.dynamics import Disturbance
from sitl.follow_scoring import FollowScorer
from sitl.lead import start_pose

START_ASTERN_M = 30.0   # where the WaveRunner waits: this far astern of the lead, on its heading


def astern_of_lead(plan: MissionPlan) -> tuple[float, float, float]:
    """(lat, lon, heading deg) START_ASTERN_M astern of where the lead starts, facing as it does."""
    frame = LocalFrame(plan.home[0], plan.home[1])
    north, east, psi = start_pose(plan, frame)
    lat, lon = frame.to_geodetic(north - START_ASTERN_M * math.cos(psi), east - START_ASTERN_M * math.sin(psi))
    return lat, lon, math.degrees(psi) % 360.0


class SitlLead:
    """The lead, its radio into the vehicle's endpoint, and the follow score."""

    def __init__(self, opts: LeadOptions, frame: LocalFrame, seed: int, dt: float, vehicle_sysid: int,
                 environment: Disturbance | None = None, warmup_s: float = 0.0) -> None:
        self.publisher = LeadPublisher(opts, frame, seed, dt, environment)
        self.link = HeardLink(sysid=vehicle_sysid, compid=1)
        self._encoder = LeadEncoder(opts.sysid)
        self.scorer = FollowScorer(warmup_s)
        self.sysid = opts.sysid

    def step(self) -> None:
        self.publisher.step()

    def deliver(self, t: float) -> None:
        """What has come over the radio by ``t``, onto the vehicle's link (its next poll hears it)."""
        for msg in self.publisher.heard(t):
            self.link.hear(self._encoder.frame(msg))

    def score(self, t: float, dt: float, boat: tuple[float, float], vehicle) -> dict[str, float | None]:
        """Sample the follow score; the signal-log columns of this tick."""
        lead = self.publisher.state()
        station = self._station(vehicle, lead) if vehicle.armed and vehicle.mode == ModeNumber.FOLLOW else None
        age = self.publisher.report_age(t)
        self.scorer.sample(t, dt, boat, lead, station, age)
        along, across, separation, _ = self.scorer.last
        return dict(zip(LEAD_COLUMNS, (lead.north, lead.east, lead.psi, lead.u, along, across, separation, age)))

    def _station(self, vehicle, lead) -> tuple[float, float]:
        """The point FOLLOW's own offset rule puts beside the TRUE lead."""
        from marv_autopilot.core.follow import LeadPrediction

        truth = LeadPrediction(self.sysid, lead.north, lead.east, lead.vel_n, lead.vel_e, lead.psi, lead.r, 0.0)
        point, _velocity = vehicle.modes[ModeNumber.FOLLOW].target(truth, vehicle.params)
        return point

    def report(self) -> dict:
        radio = self.publisher.radio
        return {**self.scorer.result(), "lead_finished": self.publisher.boat.finished,
                "lead_packets_sent": radio.sent, "lead_packets_lost": radio.lost}

    def close(self) -> None:
        self.link.close()
