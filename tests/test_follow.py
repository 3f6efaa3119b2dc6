"""FOLLOW: the lead tracker (whose reports count, how old they are, where the lead is now) and the mode on
the simulated hull in lockstep (``tests.test_vehicle.Harness``), the lead's reports computed by the test.

The over-UDP version, with a pymavlink lead and MAVProxy changing the mode, is ``test_follow_sitl``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from marv_autopilot.core.follow import LeadReport, LeadTracker
from marv_autopilot.core.geo import LocalFrame, distance
from marv_autopilot.core.limits import approach_speed
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.vehicle import Vehicle
from marv_autopilot.files.modelfile import load_model
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.follow import LeadInput, from_follow_target, from_global_position_int
from sitl.dynamics import VesselSim
from sitl.environment import Environment
from tests.support import REPO
from tests.support.mavlink_harness import stepped_vehicle
from tests.test_mavlink_commands import long, make, run
from tests.test_vehicle import FRAME, HOME, Harness

FOLLOW, HOLD, MANUAL = ModeNumber.FOLLOW, ModeNumber.HOLD, ModeNumber.MANUAL
LEAD = 2
FITTED = load_model(REPO / "params" / "marv_fitted.yaml")   # the hull with a reverse bucket


def gpi(tracker: LeadTracker, t: float, north: float, east: float, vn: float = 0.0, ve: float = 0.0,
        sysid: int = LEAD, heading: float | None = None, stamp: float | None = None, source="GLOBAL_POSITION_INT"):
    lat, lon = FRAME.to_geodetic(north, east)
    return tracker.report(t, LeadReport(sysid, source, lat, lon, vn, ve, heading, None, stamp))


# --- the tracker ------------------------------------------------------------------------------------
def test_with_foll_sysid_0_the_first_other_system_is_the_lead_never_this_vehicle_nor_its_gcs():
    params = ParamStore()
    tracker = LeadTracker(params)
    assert not gpi(tracker, 0.0, 10.0, 0.0, sysid=1)            # SYSID_THISMAV
    assert not gpi(tracker, 0.0, 10.0, 0.0, sysid=255)          # SYSID_MYGCS
    assert gpi(tracker, 0.1, 10.0, 0.0, sysid=7) and tracker.sysid == 7
    assert not gpi(tracker, 0.2, 50.0, 0.0, sysid=8)            # one lead at a time
    assert gpi(tracker, 4.0, 50.0, 0.0, sysid=8) and tracker.sysid == 8   # 7 silent past MARV_FOLL_HOLD
    params.set("FOLL_SYSID", 255)                               # a ground station may lead when asked for
    assert not gpi(tracker, 4.1, 50.0, 0.0, sysid=8)
    assert gpi(tracker, 4.2, 50.0, 0.0, sysid=255) and tracker.sysid == 255


def test_reports_that_are_no_position_or_come_late_are_not_taken():
    tracker = LeadTracker(ParamStore())
    assert not gpi(tracker, 0.0, math.nan, 0.0)
    assert not tracker.report(0.0, LeadReport(LEAD, "GLOBAL_POSITION_INT", 0.0, 0.0))   # an unset position
    assert gpi(tracker, 1.0, 0.0, 0.0, stamp=10.0)
    assert not gpi(tracker, 1.2, 5.0, 0.0, stamp=9.8)          # measured before the one already seen


def test_the_lead_is_predicted_along_its_velocity_and_round_its_turn():
    params = ParamStore()
    tracker = LeadTracker(params)
    gpi(tracker, 0.0, 100.0, 50.0, vn=6.0, ve=-2.0)
    lead = tracker.predict(1.5, FRAME)
    assert (lead.north, lead.east) == pytest.approx((109.0, 47.0), abs=0.05) and lead.age == pytest.approx(1.5)
    assert tracker.predict(10.0, FRAME).north == pytest.approx(100.0 + 6.0 * params["MARV_FOLL_HOLD"], abs=0.05)

    turning = LeadTracker(params)                               # FOLLOW_TARGET's yaw rate: 0.2 rad/s to starboard
    lat, lon = FRAME.to_geodetic(0.0, 0.0)
    turning.report(0.0, LeadReport(LEAD, "FOLLOW_TARGET", lat, lon, 8.0, 0.0, 0.0, 0.2, None))
    lead = turning.predict(2.0, FRAME)
    radius, turned = 8.0 / 0.2, 0.4
    assert (lead.north, lead.east) == pytest.approx((radius * math.sin(turned), radius * (1 - math.cos(turned))),
                                                    abs=0.05)
    assert math.atan2(lead.vel_e, lead.vel_n) == pytest.approx(turned) and lead.heading == pytest.approx(turned)


def test_without_a_yaw_rate_the_turn_is_seen_in_the_heading_changing_between_reports():
    tracker = LeadTracker(ParamStore())
    rate, speed = math.radians(6.0), 7.0
    for k in range(25):                                         # 5 s of reports at 5 Hz through a steady turn
        t = 0.2 * k
        psi = rate * t
        gpi(tracker, t, 0.0, 0.0, vn=speed * math.cos(psi), ve=speed * math.sin(psi), heading=psi)
    assert tracker.predict(4.8, FRAME).turn_rate == pytest.approx(rate, rel=0.02)


def test_a_noisy_heading_on_a_straight_run_is_no_turn():
    random = np.random.default_rng(1)
    tracker = LeadTracker(ParamStore())
    rates = []
    for k in range(300):                                        # 1 deg of heading noise at 5 Hz, 8 m/s north
        t = 0.2 * k
        gpi(tracker, t, 8.0 * t, 0.0, vn=8.0, heading=math.radians(random.normal(0.0, 1.0)))
        rates.append(math.degrees(tracker.predict(t, FRAME).turn_rate))
    assert math.sqrt(np.mean(np.square(rates[10:]))) < 1.0     # deg/s: differenced report to report, ~5


def test_a_stamped_reports_age_is_its_delay_beyond_the_quickest_one_plus_the_links_latency():
    params = ParamStore()
    tracker = LeadTracker(params)
    delays = [0.30, 0.10, 0.25, 0.10, 0.45]                    # 0.1 s the quickest
    for k, delay in enumerate(delays):
        stamp = 1000.0 + 0.2 * k                                # the lead's clock: 1000 s since its boot
        gpi(tracker, 5.0 + 0.2 * k + delay, 0.0, 0.0, stamp=stamp)
        age_on_arrival = tracker.age(5.0 + 0.2 * k + delay)
    assert age_on_arrival == pytest.approx(0.35)
    params.set("MARV_FOLL_LAT", 0.1)                            # what no timestamp can show: the radio's own
    assert tracker.age(5.0 + 0.8 + 0.45) == pytest.approx(0.45)
    gpi(tracker, 7.0, 0.0, 0.0, stamp=3.0)                      # the lead rebooted: its clock starts again
    assert tracker.age(7.0) == pytest.approx(0.1)
    gpi(tracker, 7.5, 0.0, 0.0, source="FOLLOW_TARGET")         # no stamp: as old as the latency on arrival
    assert tracker.age(7.5) == pytest.approx(0.1)


def test_global_position_int_and_follow_target_decode_to_si_units_and_none_for_the_unknown():
    msg = mav.MAVLink_global_position_int_message(123_400, round(HOME[0] * 1e7), round(HOME[1] * 1e7), 0, 0,
                                                  450, -120, 0, 9000)
    r = from_global_position_int(msg, LEAD)
    assert (r.vel_n, r.vel_e, r.heading, r.stamp) == pytest.approx((4.5, -1.2, math.pi / 2, 123.4))
    msg.hdg, msg.time_boot_ms = 65535, 0
    assert from_global_position_int(msg, LEAD).heading is None and from_global_position_int(msg, LEAD).stamp is None
    q = (math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8))           # yaw 45 deg
    target = mav.MAVLink_follow_target_message(5_000, 1 | 2 | 8, round(HOME[0] * 1e7), round(HOME[1] * 1e7), 0.0,
                                               [3.0, 3.0, 0.0], [0.0] * 3, q, [0.0, 0.0, 0.1], [0.0] * 3, 0)
    r = from_follow_target(target, LEAD)
    assert (r.vel_n, r.vel_e, r.heading, r.yaw_rate, r.stamp) == pytest.approx((3.0, 3.0, math.pi / 4, 0.1, 5.0))
    target.est_capabilities = 1
    r = from_follow_target(target, LEAD)
    assert (r.vel_n, r.heading, r.yaw_rate) == (None, None, None)
    target.est_capabilities = 2
    assert from_follow_target(target, LEAD) is None                        # no position, no report


def test_the_speed_allowed_towards_the_lead_lets_the_boat_stop_short_of_the_line_should_the_lead_brake():
    assert approach_speed(8.0, 1.0) == pytest.approx(4.0)        # a lead at rest: sqrt(2 a gap)
    assert approach_speed(0.0, 1.0) == 0.0 and approach_speed(-3.0, 1.0) == 0.0
    assert approach_speed(0.0, 1.0, away=6.0) == pytest.approx(6.0)   # on the line: the lead's own speed
    assert approach_speed(8.0, 1.0, away=3.0) == pytest.approx(5.0)   # both braking at a: sqrt(2 a gap + w^2)
    assert approach_speed(8.0, 1.0, away=-1.0) == pytest.approx(3.0)  # a lead coming closer takes its speed off
    assert approach_speed(0.0, 1.0, away=-1.0) == -1.0                # ... and on the line the boat must move off


# --- the mode on the hull --------------------------------------------------------------------------
class Lead:
    """A lead boat the test moves: ``at(t)`` its position, reported at ``hz`` with its velocity and heading."""

    def __init__(self, start: tuple[float, float], velocity: tuple[float, float] = (0.0, 0.0), hz: float = 5.0):
        self.start, self.t0, self.velocity, self.hz = start, 0.0, velocity, hz
        self.silent = False
        self.last_sent = -math.inf
        self._next = 0.0

    def at(self, t: float) -> tuple[float, float]:
        dt = t - self.t0
        return self.start[0] + self.velocity[0] * dt, self.start[1] + self.velocity[1] * dt

    def change(self, t: float, velocity: tuple[float, float]) -> None:
        self.start, self.t0, self.velocity = self.at(t), t, velocity

    def publish(self, h: Harness) -> None:
        if self.silent or h.t < self._next:
            return
        self._next, self.last_sent = h.t + 1.0 / self.hz, h.t
        lat, lon = FRAME.to_geodetic(*self.at(h.t))
        vn, ve = self.velocity
        heading = math.atan2(ve, vn) if math.hypot(vn, ve) > 0.1 else 0.0
        h.vehicle.lead_report(LeadReport(LEAD, "GLOBAL_POSITION_INT", lat, lon, vn, ve, heading, None, h.t), t=h.t)


def follower(lead: Lead, fitted: bool = False, environment: Environment | None = None, **params: float) -> Harness:
    h = Harness(environment=environment)
    if fitted:
        h.vehicle, h.sim = Vehicle(h.params, FITTED), VesselSim(FITTED, 0.01, eta=(0.0, 0.0, 0.0))
    h.params.set("FOLL_ENABLE", 1)
    for name, value in params.items():
        h.params.set(name, value)
    h.run(0.1)
    h.arm()
    lead.publish(h)
    return h


def sail(h: Harness, lead: Lead, seconds: float, each=None) -> None:
    for _ in range(round(seconds / 0.02)):
        lead.publish(h)
        h.tick()
        if each is not None:
            each(h)


def test_follow_is_refused_without_the_parameter_without_a_lead_and_with_a_lead_too_far():
    h = Harness()
    h.run(0.1)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).reason == "FOLLOW: FOLL_ENABLE is 0"
    h.params.set("FOLL_ENABLE", 1)
    refused = h.vehicle.request_mode(FOLLOW, t=h.t)
    assert refused.code == "DENIED" and refused.reason == "FOLLOW: no lead: no other system publishes its position"
    Lead((300.0, 0.0)).publish(h)
    refused = h.vehicle.request_mode(FOLLOW, t=h.t)
    assert refused.code == "DENIED" and refused.reason == "FOLLOW: lead 300 m away, beyond FOLL_DIST_MAX 100 m"
    h.run(3.5)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).reason.startswith("FOLLOW: no lead: no position from system 2 for")
    assert h.vehicle.mode == MANUAL


def test_the_boat_takes_station_at_the_offset_beside_a_lead_at_constant_speed():
    lead = Lead((30.0, -15.0), (6.0, 0.0))                     # offset 30 m astern, 15 m to starboard
    h = follower(lead, FOLL_OFS_X=-30.0, FOLL_OFS_Y=15.0, FOLL_OFS_TYPE=1)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    errors = []
    sail(h, lead, 90.0, each=lambda h: errors.append(h.vehicle.follow_state) if h.t > 60.0 else None)
    worst = max(math.hypot(s.along_error, s.cross_error) for s in errors)
    assert worst < 1.0, f"{worst:.2f} m off the point"
    assert "FOLLOW: following system 2" in h.texts()
    assert h.sim.nu[0] == pytest.approx(6.0, abs=0.2)          # the lead's speed, matched
    state = errors[-1]
    assert state.phase == "track" and state.separation == pytest.approx(math.hypot(30, 15), abs=1.0)
    assert (state.target_north, state.target_east) == pytest.approx((lead.at(h.t)[0] - 30.0, 0.0), abs=1.5)


def test_a_forward_starboard_offset_swings_round_with_the_lead_through_a_turn():
    lead = Lead((25.0, 0.0), (6.0, 0.0))
    h = follower(lead, FOLL_OFS_X=-25.0, FOLL_OFS_TYPE=1)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    sail(h, lead, 60.0)
    errors = []

    def turn(h: Harness) -> None:                             # 90 deg to starboard at 4.5 deg/s
        psi = min(math.radians(4.5) * (h.t - started), math.pi / 2)
        lead.change(h.t, (6.0 * math.cos(psi), 6.0 * math.sin(psi)))
        errors.append(math.hypot(h.vehicle.follow_state.along_error, h.vehicle.follow_state.cross_error))

    started = h.t
    sail(h, lead, 30.0, each=turn)
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    # the point 25 m astern swings sideways at 25 m x the turn rate, and stops swinging when the turn ends
    assert rms < 2.5 and max(errors) < 3.5, f"RMS {rms:.1f} m, worst {max(errors):.1f} m off the point in the turn"
    sail(h, lead, 30.0)
    state = h.vehicle.follow_state
    assert math.hypot(state.along_error, state.cross_error) < 1.5   # on its point again, now heading east


def test_the_lead_stops_and_the_boat_never_comes_closer_than_the_minimum_separation_whatever_the_offset():
    lead = Lead((12.0, 0.0), (6.0, 0.0))
    h = follower(lead, fitted=True, FOLL_OFS_X=-8.0, FOLL_OFS_TYPE=1)   # an offset inside MARV_FOLL_SEP (10 m)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    closest = [math.inf]

    def track(h: Harness) -> None:
        closest[0] = min(closest[0], distance(h.pos, lead.at(h.t)))

    sail(h, lead, 40.0, each=track)
    assert h.vehicle.follow_state.separation == pytest.approx(15.0, abs=1.0)   # the point: 1.5 x MARV_FOLL_SEP

    def crash_stop(h: Harness) -> None:                         # 3 m/s/s, three times MARV_FOLL_DECEL
        lead.change(h.t, (max(lead.velocity[0] - 3.0 * 0.02, 0.0), 0.0))
        track(h)

    sail(h, lead, 60.0, each=crash_stop)
    assert closest[0] >= h.params["MARV_FOLL_SEP"], f"came within {closest[0]:.1f} m"
    assert h.vehicle.follow_state.phase in ("station", "back off") and abs(h.sim.nu[0]) < 1.0


def test_a_boat_inside_the_minimum_separation_backs_off_with_the_bucket():
    lead = Lead((6.0, 0.0))                                     # 6 m ahead of the bow, at rest
    h = follower(lead, fitted=True, FOLL_OFS_X=-25.0)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    bucket, astern = [0.0], [0.0]

    def track(h: Harness) -> None:
        bucket[0] = max(bucket[0], h.out.command.reverse_pct)
        astern[0] = min(astern[0], h.sim.nu[0])

    sail(h, lead, 30.0, each=track)
    assert bucket[0] == h.params["MARV_REV_MAX"] and astern[0] < -0.2   # the bucket down, the boat going astern
    assert distance(h.pos, lead.at(h.t)) > h.params["MARV_FOLL_SEP"]


def test_a_boat_ahead_of_the_lead_with_its_point_astern_lets_the_lead_by_at_the_separation():
    lead = Lead((-30.0, 0.0), (0.0, 0.0))                      # 30 m astern of the boat, both heading north
    h = follower(lead, fitted=True, FOLL_OFS_X=-20.0, FOLL_OFS_TYPE=1)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    lead.change(h.t, (5.0, 0.0))                                # under way: its point is 20 m astern of it
    closest = [math.inf]

    def track(h: Harness) -> None:
        closest[0] = min(closest[0], distance(h.pos, lead.at(h.t)))

    sail(h, lead, 90.0, each=track)
    assert closest[0] >= h.params["MARV_FOLL_SEP"], f"came within {closest[0]:.1f} m"
    state = h.vehicle.follow_state
    assert state.along_error > -2.0 and math.hypot(state.along_error, state.cross_error) < 3.0   # astern now


def test_a_silent_lead_slows_the_boat_after_marv_foll_tmo_and_holds_it_after_marv_foll_hold():
    lead = Lead((30.0, -15.0), (6.0, 0.0))
    h = follower(lead, FOLL_OFS_X=-30.0, FOLL_OFS_Y=15.0)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    sail(h, lead, 30.0)
    lead.silent = True
    assert h.run(3.0, until=lambda h: "FOLLOW: no lead report for 1.5 s, slowing" in h.texts())
    assert h.t - lead.last_sent == pytest.approx(h.params["MARV_FOLL_TMO"], abs=0.05)
    h.run(1.0)
    assert h.out.speed_ref < 0.5 * 6.0                          # two thirds of the way to MARV_FOLL_HOLD
    assert h.run(1.0, until=lambda h: h.vehicle.mode == HOLD)
    assert h.t - lead.last_sent == pytest.approx(h.params["MARV_FOLL_HOLD"], abs=0.05)
    assert "FOLLOW: lead lost, no report for 3.0 s: HOLD" in h.texts()
    h.run(10.0)
    assert h.out.command.throttle_pct == 0.0 and h.sim.nu[0] < 2.5


def test_a_lead_beyond_foll_dist_max_is_not_followed_until_it_is_back_within_it():
    lead = Lead((30.0, 0.0), (6.0, 0.0))
    h = follower(lead, FOLL_DIST_MAX=60.0)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    sail(h, lead, 20.0)
    lead.change(h.t, (14.0, 0.0))                               # faster than the jet at MARV_THR_MAX
    assert not any("beyond FOLL_DIST_MAX" in s for s in h.texts())
    sail(h, lead, 15.0)
    assert "FOLLOW: lead 60 m away, beyond FOLL_DIST_MAX 60 m: holding" in h.texts()
    assert h.vehicle.mode == FOLLOW and h.vehicle.follow_state.phase == "too far"
    held_at = h.pos
    sail(h, lead, 20.0)
    assert distance(h.pos, held_at) < h.params["LOIT_RADIUS"] + 15.0   # it stopped and kept station
    lead.change(h.t, (-8.0, 0.0))                               # comes back
    sail(h, lead, 60.0)
    assert "FOLLOW: lead within FOLL_DIST_MAX again, following" in h.texts()
    assert h.vehicle.follow_state.phase != "too far"


def test_the_operators_takeover_wins_over_follow():
    lead = Lead((30.0, 0.0), (6.0, 0.0))
    h = follower(lead, FOLL_OFS_X=-30.0)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    sail(h, lead, 20.0)
    h.operator_auto = False                                     # 12 V Auto off: the operator has the boat
    sail(h, lead, 0.5)
    assert h.vehicle.mode == MANUAL and not h.vehicle.armed and h.vehicle.follow_state is None
    assert "Operator takeover: 12 V Auto off, MANUAL" in h.texts()
    assert h.out.command.throttle_pct == 0.0


def test_current_and_wind_leave_no_offset_the_boat_lays_its_bow_off_by_its_own_crab():
    lead = Lead((30.0, -15.0), (6.0, 0.0))
    h = follower(lead, environment=Environment(current=(0.5, 90.0), wind=(8.0, 200.0)), FOLL_OFS_X=-30.0,
                 FOLL_OFS_Y=15.0)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    states = []
    sail(h, lead, 90.0, each=lambda h: states.append(h.vehicle.follow_state) if h.t > 60.0 else None)
    cross = sum(s.cross_error for s in states) / len(states)
    along = sum(s.along_error for s in states) / len(states)
    assert abs(cross) < 0.5 and abs(along) < 1.0, (along, cross)   # a heading on the course would leave ~5 m
    assert math.degrees(abs(h.sim.eta[2])) > 3.0                     # crabbing into the current


def test_set_mode_and_do_set_mode_to_follow_without_a_lead_are_denied_with_the_reason():
    vehicle = stepped_vehicle()
    vehicle.params.set("FOLL_ENABLE", 1)
    service = make(vehicle)
    result, texts = run(service, long(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, FOLLOW))
    reason = "Mode FOLLOW refused: FOLLOW: no lead: no other system publishes its position"
    assert result == mav.MAV_RESULT_DENIED and "".join(m.text for m in texts) == reason
    result, texts = run(service, mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, FOLLOW))
    assert result == mav.MAV_RESULT_DENIED and "".join(m.text for m in texts) == reason
    assert vehicle.mode == MANUAL


def test_position_reports_of_other_systems_on_mavlink_become_the_lead_and_the_vehicles_own_never_do():
    vehicle = stepped_vehicle(lat=HOME[0], lon=HOME[1])
    vehicle.params.set("FOLL_ENABLE", 1)
    lead_input = LeadInput(vehicle)
    north = LocalFrame(*HOME).to_geodetic(40.0, 0.0)
    msg = mav.MAVLink_global_position_int_message(5_000, round(north[0] * 1e7), round(north[1] * 1e7), 0, 0,
                                                  300, 0, 0, 0)
    assert lead_input.handle(msg, Sender(1, 1), 0.0) == []          # the vehicle's own, looped back
    assert vehicle.lead.sysid is None
    target = mav.MAVLink_follow_target_message(5_000, 1 | 2, msg.lat, msg.lon, 0.0, [3.0, 0.0, 0.0], [0.0] * 3,
                                               [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 0)
    lead_input.handle(target, Sender(9, 1), 0.0)
    assert vehicle.lead.sysid == 9 and vehicle.request_mode(FOLLOW).ok


def test_a_lead_heard_again_before_marv_foll_hold_is_followed_on_and_foll_enable_0_holds():
    lead = Lead((30.0, 0.0), (6.0, 0.0))
    h = follower(lead, FOLL_OFS_X=-30.0)
    assert h.vehicle.request_mode(FOLLOW, t=h.t).ok
    sail(h, lead, 30.0)
    lead.silent = True
    assert h.run(3.0, until=lambda h: h.vehicle.follow_state.phase == "slowing")
    h.run(0.5)
    lead.silent = False
    sail(h, lead, 10.0)
    assert "FOLLOW: lead reports again" in h.texts() and h.vehicle.mode == FOLLOW
    assert h.vehicle.follow_state.phase == "track" and h.out.speed_ref > 5.0
    h.params.set("FOLL_ENABLE", 0)
    sail(h, lead, 0.1)
    assert h.vehicle.mode == HOLD and "FOLLOW: FOLL_ENABLE set to 0: HOLD" in h.texts()
