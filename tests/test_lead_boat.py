"""The simulated lead rescue boat: it sails its mission at its own speeds and stops where told,
and its base-station unit is heard at its rate, late by its latency, lossy by its loss, the
same way every time for a seed."""

from __future__ import annotations

import math

import pytest

from marv_autopilot.app.lead_runner import LeadError, LeadOptions, LeadPublisher
from marv_autopilot.core.control.synthesis import holding_throttle
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.files.missions import load_mission
from sitl.lead import RESCUE_BOAT, LeadBoat
from sitl.lead_radio import LeadRadio, RadioSettings
from tests.support import REPO

LEAD_MISSIONS = REPO / "missions" / "lead"


def sail(name: str, speed: float, until: float) -> tuple[LeadBoat, list]:
    """The lead sailing missions/lead/NAME, its true state every 0.5 s."""
    plan = load_mission(LEAD_MISSIONS / name)
    boat = LeadBoat(plan, LocalFrame(*plan.home[:2]), speed)
    states = []
    while boat.t < until and not boat.finished:
        boat.step()
        if round(boat.t * 100) % 50 == 0:
            states.append(boat.state())
    return boat, states


def test_the_rescue_boat_is_heavier_and_faster_than_the_waverunner_on_the_same_hull_laws():
    assert RESCUE_BOAT.m > 10 * THESIS_MODEL.m and RESCUE_BOAT.L > 3 * THESIS_MODEL.L
    assert holding_throttle(RESCUE_BOAT, 15.0) < 100.0          # 15 m/s with throttle to spare
    assert holding_throttle(RESCUE_BOAT, 18.0) == 100.0         # ... not 18


def test_the_lead_holds_its_speed_on_a_straight_line():
    _, states = sail("straight.waypoints", 8.0, 120.0)
    cruising = [s for s in states if s.t > 45.0]
    assert all(abs(s.u - 8.0) < 0.2 for s in cruising)
    assert max(abs(s.east) for s in states) < 0.5              # due north, on the line
    assert cruising[-1].north == pytest.approx(cruising[0].north + 8.0 * (cruising[-1].t - cruising[0].t), rel=0.02)


def test_the_lead_turns_through_each_90_degree_corner_and_finishes_the_course():
    plan = load_mission(LEAD_MISSIONS / "turns90.waypoints")
    frame = LocalFrame(*plan.home[:2])
    boat, states = sail("turns90.waypoints", 12.0, 600.0)
    assert boat.finished
    for wp in plan.waypoints():
        n, e = frame.to_ned(wp.lat, wp.lon)
        assert min(math.hypot(s.north - n, s.east - e) for s in states) < 25.0   # its WP_RADIUS
    assert max(abs(s.r) for s in states) == pytest.approx(math.radians(10.0), abs=math.radians(3.0))


def test_the_lead_sails_the_speed_profile_its_mission_gives():
    _, states = sail("speed_profile.waypoints", 8.0, 200.0)
    first = [s.u for s in states if 60.0 < s.t < 90.0]          # DO_CHANGE_SPEED 4 to (400, 0)
    second = [s.u for s in states if 150.0 < s.t < 180.0]       # DO_CHANGE_SPEED 10 to (1400, 0)
    assert all(abs(u - 4.0) < 0.2 for u in first)
    assert all(abs(u - 10.0) < 0.3 for u in second)


def test_the_lead_stops_at_a_waypoint_with_a_hold_time_and_goes_on():
    _, states = sail("stop_and_go.waypoints", 8.0, 125.0)
    stopped = [s for s in states if s.u < 1.0 and s.t > 20.0]
    assert stopped and all(abs(s.north - 500.0) < 15.0 for s in stopped)
    assert stopped[-1].t - stopped[0].t >= 10.0   # the 20 s hold counts from the waypoint: braking, then at rest
    assert states[-1].north > 750.0 and states[-1].u > 7.5       # and off again


def test_fixes_come_at_the_rate_late_by_the_latency():
    radio = LeadRadio(RadioSettings(rate_hz=5.0, latency_s=0.2))
    heard = []
    for k in range(1, 1001):   # 10 s in 10 ms steps
        t = k * 0.01
        if radio.fix_due(t):
            radio.send(t, t)
        heard += [(t, sent) for sent in radio.receive(t)]
    assert len(heard) == 50                        # 51 sent (at once, then every 0.2 s), the last one on the air
    assert all(arrived - sent == pytest.approx(0.2, abs=1e-6) for arrived, sent in heard)
    assert [round(sent, 2) for _, sent in heard[:4]] == [0.01, 0.2, 0.4, 0.6]


def test_losses_and_noise_are_as_asked_and_the_same_for_a_seed():
    mission = LEAD_MISSIONS / "straight.waypoints"
    frame = LocalFrame(*load_mission(mission).home[:2])

    def run(seed: int) -> tuple[list, LeadPublisher]:
        pub = LeadPublisher(LeadOptions(str(mission), speed=5.0, rate_hz=10.0, latency_s=0.0, loss=0.3,
                                        noise_m=2.0), frame, seed)
        got = []
        for _ in range(6000):   # 60 s: a fix every 0.1 s and a heartbeat every second, both from the start
            pub.step()
            got += [(pub.t, m) for m in pub.heard(pub.t) if m.get_type() == "GLOBAL_POSITION_INT"]
        return got, pub

    got, pub = run(7)
    assert pub.radio.sent == 601 + 61                                   # t = 0.01 s, 0.1 s, ... 60 s
    assert 0.24 < 1.0 - len(got) / 600 < 0.36                          # 30 % lost
    errors = []
    for _, m in got:                                                   # 2 m per axis about the true track
        north, east = frame.to_ned(m.lat / 1e7, m.lon / 1e7)
        errors.append(east)
    sd = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert 1.7 < sd < 2.3
    again, _ = run(7)
    assert [m.get_msgbuf() for _, m in again] == [m.get_msgbuf() for _, m in got]
    other, _ = run(8)
    assert [m.lat for _, m in other] != [m.lat for _, m in got]


def test_bad_lead_options_are_refused_with_the_reason(tmp_path):
    frame = LocalFrame(57.6667, 11.8333)
    mission = str(LEAD_MISSIONS / "straight.waypoints")
    with pytest.raises(LeadError, match="loss"):
        LeadPublisher(LeadOptions(mission, loss=1.0), frame)
    with pytest.raises(LeadError, match="--lead-speed"):
        LeadPublisher(LeadOptions(mission, speed=40.0), frame)
    with pytest.raises(LeadError, match="no such|No such"):
        LeadPublisher(LeadOptions(str(tmp_path / "missing.plan")), frame)
