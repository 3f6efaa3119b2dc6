"""LOS and integral LOS path following, turn anticipation, and the live MARV_GUIDANCE switch."""

import math

import pytest

from marv_autopilot.core.guidance import ILOS, LOS, THESIS, Guidance, LosGuidance
from marv_autopilot.core.guidance.base import Adaptation, Leg, cross_track
from marv_autopilot.core.guidance.los import INNER
from marv_autopilot.core.params import ParamStore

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


def test_turn_anticipation_is_the_arc_tangent_length_plus_the_heading_lag():
    u_turn, lag = 4.0, 1.0
    radius = u_turn / TURN
    d = LosGuidance.anticipation(math.pi / 2, u_turn, TURN, lag, 200.0, radius=100.0)
    assert d == pytest.approx(radius * math.tan(math.pi / 4) + u_turn * lag)


def test_turn_anticipation_is_cut_so_that_the_arc_passes_inside_the_acceptance_circle():
    u_turn = 6.0
    r = u_turn / TURN                                    # 22.9 m arc: its tangent length is 22.9 m
    d = LosGuidance.anticipation(math.pi / 2, u_turn, TURN, 0.0, 500.0, radius=10.0)
    assert d < r
    # a circle of radius r, centred r abeam d before W_n, comes within sqrt(d^2 + r^2) - r of it
    assert math.hypot(d, r) - r == pytest.approx(INNER * 10.0)


def test_hairpins_are_anticipated_only_as_far_as_the_acceptance_circle_allows():
    r = 3.0 / TURN
    d = LosGuidance.anticipation(math.radians(170), 3.0, TURN, 1.0, 200.0, radius=15.0)
    assert d == pytest.approx(math.sqrt((INNER * 15.0 + r) ** 2 - r**2) + 3.0)
    assert d < r * math.tan(math.radians(85))                 # far short of the tangent length


def test_turn_anticipation_never_exceeds_half_the_leg():
    assert LosGuidance.anticipation(math.pi / 2, 6.0, TURN, 2.0, 20.0, radius=50.0) == pytest.approx(10.0)


def test_los_turns_onto_the_next_leg_before_the_waypoint_and_switches_inside_the_radius_at_the_bisector():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 15.0, next=(200.0, 200.0))   # north, then east
    u_turn = 6.0 - math.sin(math.pi / 4) * 3.0
    lag = 1.0
    d = LosGuidance.anticipation(math.pi / 2, u_turn, TURN, lag, 200.0, radius=15.0)
    g = LosGuidance(integral=False)
    before = g.update(0.0, (200.0 - d - 0.5, 0.0), 0.0, leg, A, LA, 0.0, TURN, lag)
    assert before.heading_ref == pytest.approx(0.0) and not before.reached
    turning = g.update(0.1, (200.0 - d + 0.5, 0.0), 0.0, leg, A, LA, 0.0, TURN, lag)
    y_n = d - 0.5                                       # south of the eastbound next leg is to its starboard
    assert turning.heading_ref == pytest.approx(math.pi / 2 - math.atan(y_n / LA))
    assert not turning.reached
    # the 45 deg bisector through (200, 0): reached once n + e >= 200 inside the 15 m circle
    assert not g.update(0.2, (192.0, 6.0), 0.5, leg, A, LA, 0.0, TURN, lag).reached
    assert g.update(0.3, (195.0, 6.0), 0.5, leg, A, LA, 0.0, TURN, lag).reached


def test_a_waypoint_passed_outside_its_radius_is_not_reached_and_the_boat_goes_back_to_it():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 10.0, next=(200.0, 200.0))
    g = LosGuidance(integral=False)
    wide = g.update(0.0, (215.0, -20.0), 0.5, leg, A, LA, 0.0, TURN)      # past the bisector, 25 m off
    assert not wide.reached
    assert wide.heading_ref == pytest.approx(math.atan2(20.0, -15.0))      # the bearing back to W_n
    assert wide.speed_ref <= 6.0
    assert g.update(0.1, (205.0, -5.0), 2.0, leg, A, LA, 0.0, TURN).reached


def test_los_hairpin_is_one_full_rate_turn_to_the_next_legs_direction():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 15.0, next=(0.0, 20.0))    # 174 deg back
    pi_n = math.atan2(20.0, -200.0)
    out = LosGuidance(integral=False).update(0.0, (195.0, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    assert out.heading_ref == pytest.approx(pi_n) and out.speed_ref == pytest.approx(A.u_min)


def test_los_hairpin_is_reached_at_its_closest_approach_inside_the_radius():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 15.0, next=(0.0, 20.0))
    g = LosGuidance(integral=False)
    assert not g.update(0.0, (190.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).reached      # turning, 10 m off
    assert not g.update(0.1, (193.0, 3.0), 0.8, leg, A, LA, 0.0, TURN).reached      # closing in
    assert g.update(0.2, (194.0, 6.5), 1.6, leg, A, LA, 0.0, TURN).reached          # moving away again


def test_los_hairpin_turned_onto_the_next_leg_inside_the_radius_is_reached():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 15.0, next=(0.0, 20.0))
    assert LosGuidance(integral=False).update(0.0, (195.0, 10.0), math.pi - 0.2, leg, A, LA, 0.0, TURN).reached


def test_los_hairpin_turned_outside_the_radius_goes_back_to_the_waypoint():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 15.0, next=(0.0, 20.0))
    g = LosGuidance(integral=False)
    g.update(0.0, (199.0, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    out = g.update(0.1, (180.0, 25.0), math.pi - 0.2, leg, A, LA, 0.0, TURN)   # 32 m off, facing home
    assert not out.reached
    assert out.heading_ref == pytest.approx(math.atan2(-25.0, 20.0))


def test_speed_comes_down_to_the_turn_speed_on_a_deceleration_curve_that_ends_where_the_turn_starts():
    leg = Leg((0.0, 0.0), (500.0, 0.0), 7.0, 15.0, next=(500.0, 500.0))
    alpha = math.pi / 2
    u_turn = 7.0 - math.sin(alpha / 2) * (7.0 - A.u_min)
    d = LosGuidance.anticipation(alpha, u_turn, TURN, 0.0, 500.0, radius=15.0)
    g = LosGuidance(integral=False)
    far = g.update(0.0, (100.0, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    assert far.speed_ref == pytest.approx(7.0)
    x = 30.0                                             # along-track metres before the turn starts
    g2 = LosGuidance(integral=False)
    slowing = g2.update(0.0, (500.0 - d - x, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    expected = math.sqrt(u_turn**2 + 2.0 * A.s_r * (x - A.delta_t * u_turn))
    assert slowing.speed_ref == pytest.approx(min(expected, 7.0))
    g3 = LosGuidance(integral=False)
    assert g3.update(0.0, (500.0 - d + 1.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).speed_ref == \
        pytest.approx(u_turn)


def test_speed_reference_changes_are_rate_limited_at_s_r():
    leg = Leg((0.0, 0.0), (0.0, 900.0), 7.0, 15.0)
    g = LosGuidance(integral=False)
    slow = [g.update(0.02 * k, (0.0, 1.0), math.radians(135), leg, A, LA, 0.0, TURN).speed_ref for k in range(5)]
    assert slow[0] < 7.0 and slow[-1] == pytest.approx(slow[0])        # facing away: slowed down
    refs = [g.update(0.1 + 0.02 * k, (0.0, 1.0), math.pi / 2, leg, A, LA, 0.0, TURN).speed_ref for k in range(300)]
    assert refs[0] == pytest.approx(slow[0] + 0.02 * A.s_r)
    assert max(b - a for a, b in zip(refs, refs[1:])) <= 0.02 * A.s_r + 1e-9
    assert refs[-1] == pytest.approx(7.0)


def test_los_last_waypoint_slows_to_u_min_and_stops_well_inside_the_radius():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 10.0)
    g = LosGuidance(integral=False)
    assert g.update(0.0, (100.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).speed_ref == 6.0
    near = LosGuidance(integral=False).update(0.1, (180.0, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    stop = INNER * 10.0                                   # the stop is INNER r_n from W_n
    assert near.speed_ref == pytest.approx(math.sqrt(3.0**2 + 2 * A.s_r * (20.0 - stop - A.delta_t * 3.0)))
    assert not g.update(0.2, (191.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).finished   # inside r_n, not yet
    done = g.update(0.3, (192.0, 0.0), 0.0, leg, A, LA, 0.0, TURN)
    assert done.finished and done.speed_ref == 0.0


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
    assert los.heading_ref == pytest.approx(math.pi / 2 - math.atan(10.0 / params["MARV_LOS_LA"]))  # onto the leg
    params.set("MARV_GUIDANCE", ILOS, persist=False)
    assert g.update(0.04, pos, math.pi / 2, leg).heading_ref == pytest.approx(los.heading_ref, abs=1e-3)
    assert g.active == ILOS


def nav_with_course(t, psi, course, r=0.0, sog=5.0):
    from marv_autopilot.core.types import NavState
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


def test_heading_already_along_the_leg_after_next_is_no_missed_hairpin_at_the_start_of_a_leg():
    # out of one hairpin into a leg that ends in another: still facing the way the next leg goes
    leg = Leg((0.0, 0.0), (-100.0, 0.0), 4.0, 15.0, next=(0.0, 10.0))
    out = LosGuidance(integral=False).update(0.0, (-1.0, 3.0), 0.0, leg, A, LA, 0.0, TURN)
    assert not out.reached
    assert math.remainder(out.heading_ref - (math.pi + math.atan(3.0 / LA)), 2 * math.pi) == pytest.approx(0.0)


def test_a_boat_sitting_well_inside_the_circle_has_reached_the_waypoint_without_passing_it():
    leg = Leg((0.0, 0.0), (200.0, 0.0), 6.0, 15.0, next=(200.0, 200.0))
    g = LosGuidance(integral=False)
    # 10 m short of the corner and not past its bisector: inside, but the turn is still to come
    assert not g.update(0.0, (190.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).reached
    # 2 m short (within CLOSE of the radius), stopped or crawling: nothing more to wait for
    assert g.update(0.1, (198.0, 0.0), 0.0, leg, A, LA, 0.0, TURN).reached


def test_a_param_set_of_the_lookahead_or_turn_rate_takes_effect_at_the_next_step():
    params = ParamStore()
    params.set("MARV_GUIDANCE", LOS, persist=False)
    g = Guidance(params)
    leg = Leg((0.0, 0.0), (0.0, 200.0), 6.0, 15.0, next=(100.0, 200.0))
    g.update(0.0, (-10.0, 50.0), math.pi / 2, leg)
    params.set("MARV_LOS_LA", 40.0, persist=False)
    out = g.update(0.02, (-10.0, 50.0), math.pi / 2, leg)
    assert out.heading_ref == pytest.approx(math.pi / 2 - math.atan(10.0 / 40.0))
    # a slower turn rate makes a wider arc, started further before the waypoint: turning already
    near = (-1.0, 170.0)
    assert g.update(0.04, near, math.pi / 2, leg).heading_ref == pytest.approx(math.pi / 2, abs=0.1)
    params.set("MARV_TURN_RATE", 2.0, persist=False)
    assert g.update(0.06, near, math.pi / 2, leg).heading_ref < math.radians(45)


@pytest.mark.parametrize("legs", [
    [Leg((0.0, 0.0), (0.0, 200.0), 6.0, 15.0, next=(100.0, 200.0)),
     Leg((0.0, 200.0), (100.0, 200.0), 6.0, 15.0, next=(-50.0, 210.0)),     # a hairpin next
     Leg((100.0, 200.0), (-50.0, 210.0), 6.0, 15.0)],
    [Leg((5.0, 5.0), (5.0, 5.0), 4.0, 15.0, next=(50.0, 5.0)),              # degenerate: start at W_n
     Leg((5.0, 5.0), (50.0, 5.0), 4.0, 15.0, next=(50.0, 5.0))],
])
def test_one_law_sailing_leg_after_leg_steers_as_a_fresh_law_on_each_leg(legs):
    # what a law keeps per leg (geometry, corner, turn state) starts over with each new leg; only
    # the speed reference carries over, rate-limited, by design
    shared = LosGuidance(integral=False)
    for i, leg in enumerate(legs):
        fresh = LosGuidance(integral=False)
        for k in range(40):
            f = k / 39   # along the leg to its waypoint, a little off it
            p = (leg.start[0] + f * (leg.end[0] - leg.start[0]) + 2.0, leg.start[1] + f * (leg.end[1] - leg.start[1]) - 1.0)
            args = (i + k * 0.02, p, 0.3 * k - 1.0, leg, A, LA, 0.0, TURN, 0.5)
            a, b = shared.update(*args), fresh.update(*args)
            assert (a.heading_ref, a.xtrack, a.wp_dist, a.target_bearing, a.reached, a.finished) == \
                (b.heading_ref, b.xtrack, b.wp_dist, b.target_bearing, b.reached, b.finished)
