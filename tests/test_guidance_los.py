"""LOS and integral LOS path following, turn anticipation, and the live MARV_GUIDANCE switch."""

import math

import pytest

from marv_autopilot.guidance import ILOS, LOS, THESIS, Guidance, LosGuidance
from marv_autopilot.guidance.base import Adaptation, Leg, cross_track
from marv_autopilot.params import ParamStore

A = Adaptation(u_min=3.0, delta_t=1.0, s_r=1.5, v_diff=math.radians(5.0))
LA, TURN = 20.0, math.radians(15.0)


def test_cross_track_error_is_positive_to_starboard_of_the_leg():
    leg = Leg((0.0, 0.0), (100.0, 0.0), 6.0, 15.0)          # northbound
    assert cross_track((50.0, 3.0), leg) == pytest.approx(3.0)
    assert cross_track((50.0, -3.0), leg) == pytest.approx(-3.0)


def test_los_heading_is_path_angle_minus_atan_of_cross_track_over_lookahead():
    leg = Leg((0.0, 0.0), (0.0, 200.0), 6.0, 15.0)          # eastbound, pi_p = 90 deg
    out = LosGuidance(integral=False).update(0.0, (-10.0, 50.0), math.pi / 2, leg, A, LA, 0.0, TURN)
    y_e = -(-10.0) * 1.0                                      # 10 m to port... of an eastbound leg is north
    assert out.xtrack == pytest.approx(y_e)
    assert out.heading_ref == pytest.approx(math.pi / 2 - math.atan(y_e / LA))


def test_los_turns_onto_the_next_leg_before_the_waypoint_and_switches_at_the_bisector():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 5.0, next=(200.0, 200.0))   # north, then east
    u_turn = 6.0 - math.sin(math.pi / 4) * 3.0
    lag = 1.0
    d = u_turn / TURN * math.tan(math.pi / 4) + u_turn * lag
    assert LosGuidance.anticipation(math.pi / 2, u_turn, TURN, lag, 200.0) == pytest.approx(d)
    g = LosGuidance(integral=False)
    before = g.update(0.0, (200.0 - d - 0.5, 0.0), 0.0, leg, A, LA, 0.0, TURN, lag)
    assert before.heading_ref == pytest.approx(0.0) and not before.reached
    turning = g.update(0.1, (200.0 - d + 0.5, 0.0), 0.0, leg, A, LA, 0.0, TURN, lag)
    y_n = d - 0.5                                       # south of the eastbound next leg is to its starboard
    assert turning.heading_ref == pytest.approx(math.pi / 2 - math.atan(y_n / LA))
    assert not turning.reached
    # the 45 deg bisector through (200, 0): reached once n + e >= 200
    assert not g.update(0.2, (195.0, 4.0), 0.5, leg, A, LA, 0.0, TURN, lag).reached
    assert g.update(0.3, (197.0, 4.0), 0.5, leg, A, LA, 0.0, TURN, lag).reached


def test_los_hairpin_counts_as_done_once_turned_onto_the_next_leg():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 5.0, next=(0.0, 20.0))     # 174 deg back
    g = LosGuidance(integral=False)
    assert not g.update(0.0, (190.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).reached   # turning starts
    assert not g.update(0.1, (195.0, 15.0), math.pi / 2, leg, A, LA, 0.0, TURN).reached
    assert g.update(0.2, (185.0, 25.0), math.pi - 0.2, leg, A, LA, 0.0, TURN).reached


def test_los_last_waypoint_slows_to_u_min_and_stops_inside_the_radius():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 10.0)
    g = LosGuidance(integral=False)
    assert g.update(0.0, (100.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).speed_ref == 6.0
    near = g.update(0.1, (189.0, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    stop = 10.0 + 1.0 * 6.0 + (6.0 - 3.0) ** 2 / (2 * 1.5)   # r_n + delta_t b_v + (b_v - u_min)^2 / 2 s_r
    assert near.speed_ref == pytest.approx(3.0 + 3.0 * (11.0 - 10.0) / (stop - 10.0))
    assert g.update(0.2, (191.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).finished


def test_los_speed_never_exceeds_the_leg_speed():
    leg = Leg((0.0, 0.0), (0.0, 500.0), 7.0, 15.0)
    g = LosGuidance(integral=False)
    speeds = [g.update(0.0, (0.0, 0.0), math.radians(k), leg, A, LA, 0.0, TURN).speed_ref for k in range(-180, 180, 3)]
    assert max(speeds) <= 7.0 and min(speeds) >= 3.0


def sail_across_current(law: LosGuidance, seconds: float = 300.0) -> float:
    """A point boat that holds the commanded heading at 5 m/s through the water, 0.5 m/s of current
    setting it to starboard of a northbound leg; returns the cross-track error at the end."""
    leg = Leg((0.0, 0.0), (5000.0, 0.0), 5.0, 15.0)
    n, e, dt = 0.0, 0.0, 0.1
    out = None
    for k in range(int(seconds / dt)):
        out = law.update(k * dt, (n, e), 0.0, leg, A, LA, 0.05, TURN)
        n += dt * 5.0 * math.cos(out.heading_ref)
        e += dt * (5.0 * math.sin(out.heading_ref) + 0.5)
    return out.xtrack


def test_plain_los_leaves_a_steady_offset_in_a_cross_current():
    # steady state: sin(atan(y/LA)) = 0.5/5, so y = LA tan(asin(0.1))
    assert sail_across_current(LosGuidance(integral=False)) == pytest.approx(LA * math.tan(math.asin(0.1)), rel=0.02)


def test_integral_los_removes_the_offset():
    assert abs(sail_across_current(LosGuidance(integral=True))) < 0.2


def test_guidance_law_is_switched_live_by_marv_guidance():
    params = ParamStore()
    g = Guidance(params)
    leg = Leg((0.0, 0.0), (0.0, 200.0), 6.0, 15.0, next=(100.0, 200.0))
    pos = (-10.0, 50.0)
    params.set("MARV_GUIDANCE", THESIS, persist=False)
    thesis = g.update(0.0, pos, math.pi / 2, leg)
    params.set("MARV_GUIDANCE", LOS, persist=False)
    los = g.update(0.02, pos, math.pi / 2, leg)
    assert thesis.heading_ref == pytest.approx(math.atan2(150.0, 10.0))        # at the waypoint
    assert los.heading_ref == pytest.approx(math.pi / 2 - math.atan(10.0 / 20.0))  # onto the leg
    params.set("MARV_GUIDANCE", ILOS, persist=False)
    assert g.update(0.04, pos, math.pi / 2, leg).heading_ref == pytest.approx(los.heading_ref, abs=1e-3)
    assert g.active == ILOS


def nav_with_course(t, psi, course, r=0.0, sog=5.0):
    from marv_autopilot.types import NavState
    return NavState(t, 0.0, 0.0, psi, sog, 0.0, r, 57.7, 11.65, sog * math.cos(course), sog * math.sin(course))


def test_ilos_learns_the_crab_angle_on_straight_runs_only():
    params = ParamStore()
    g = Guidance(params)
    for k in range(500):                                  # 10 s at 50 Hz, sliding 10 deg to starboard
        g.observe(nav_with_course(k * 0.02, 0.0, math.radians(10)))
    assert g.crab == pytest.approx(math.radians(10), rel=0.05)
    before = g.crab
    for k in range(500, 600):                             # in a turn the sideslip is not a crab
        g.observe(nav_with_course(k * 0.02, 0.0, math.radians(40), r=0.3))
    assert g.crab == before


def test_ilos_subtracts_the_crab_angle_and_plain_los_does_not():
    params = ParamStore()
    g = Guidance(params)
    g.crab = math.radians(8)
    leg = Leg((0.0, 0.0), (300.0, 0.0), 6.0, 15.0)
    params.set("MARV_GUIDANCE", LOS, persist=False)
    assert g.update(0.0, (10.0, 0.0), 0.0, leg).heading_ref == pytest.approx(0.0)
    params.set("MARV_GUIDANCE", ILOS, persist=False)
    assert g.update(0.02, (10.0, 0.0), 0.0, leg).heading_ref == pytest.approx(math.radians(-8))
