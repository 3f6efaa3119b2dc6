"""The thesis's waypoint guidance (appendix A.1, eqs. 4.14-4.25) pinned against hand values."""

import math

import pytest

from marv_autopilot.core.guidance import Guidance, ThesisGuidance
from marv_autopilot.core.guidance.base import (Adaptation, Leg, bridge_angle, change_radius, heading_error,
                                          heading_error_speed, turn_reduction)
from marv_autopilot.core.params import ParamStore

A = Adaptation(u_min=3.0, delta_t=1.0, s_r=1.5, v_diff=math.radians(5.0))


def test_heading_error_is_psi_minus_reference_wrapped():            # eq. 4.16
    assert heading_error(math.radians(170), math.radians(-170)) == pytest.approx(math.radians(-20))
    assert heading_error(0.3, 0.1) == pytest.approx(0.2)


def test_bridge_angle_between_legs():                                 # eq. 4.19
    straight = Leg((0, 0), (100, 0), 7.0, 15.0, next=(200, 0))
    right_angle = Leg((0, 0), (100, 0), 7.0, 15.0, next=(100, 100))
    back = Leg((0, 0), (100, 0), 7.0, 15.0, next=(0, 0))
    assert bridge_angle(straight) == pytest.approx(0.0)
    assert bridge_angle(right_angle) == pytest.approx(math.pi / 2)
    assert bridge_angle(back) == pytest.approx(math.pi)
    assert bridge_angle(Leg((0, 0), (0, 0), 7.0, 15.0, next=(1, 1))) == 0.0  # duplicate point: no NaN


def test_turn_reduction_and_change_radius():                          # eqs. 4.23, 4.24
    v_turn = turn_reduction(math.pi / 2, 7.0, A)
    assert v_turn == pytest.approx(math.sin(math.pi / 4) * 4.0)
    assert change_radius(15.0, 7.0, v_turn, A) == pytest.approx(15.0 + 1.0 * 7.0 + v_turn**2 / 3.0)


def test_heading_error_speed_rule():                                  # eqs. 4.20-4.22
    assert heading_error_speed(math.radians(4), 7.0, A) == 7.0
    h_e = math.radians(60)
    assert heading_error_speed(h_e, 7.0, A) == pytest.approx(7.0 - math.sin(0.5 * h_e - A.v_diff) * 4.0)
    assert heading_error_speed(math.pi, 7.0, A) == pytest.approx(7.0 - math.cos(A.v_diff) * 4.0)


def test_speed_rule_in_radians_stays_between_u_min_and_the_leg_speed():
    """The degrees/radians bug (thesis 4.3): with h_e in degrees v_r swung far above b_v and down
    to u_min at once. In radians v_r never leaves [u_min, b_v + sin(v_diff/2)(b_v - u_min)]."""
    g = Guidance(ParamStore())
    a = g.adaptation()
    assert a.v_diff == pytest.approx(math.radians(5.0))      # MARV_V_DIFF is given in degrees
    ceiling = 7.0 + math.sin(a.v_diff / 2) * 4.0
    leg = Leg((0.0, 0.0), (0.0, 500.0), 7.0, 15.0)            # last leg: only the heading rule
    speeds = []
    for k in range(-180, 181, 5):
        psi = math.pi / 2 + math.radians(k)
        speeds.append(ThesisGuidance().update(0.0, (0.0, 0.0), psi, leg, a).speed_ref)
    assert min(speeds) >= 3.0 - 1e-9 and max(speeds) <= ceiling + 1e-9
    # the bug, for contrast: a 10 deg error fed in degrees gives far more than b_v
    assert heading_error_speed(10.0, 7.0, a) > ceiling


def test_pure_pursuit_points_at_the_waypoint():                       # eqs. 4.14, 4.15
    leg = Leg((0.0, 0.0), (100.0, 100.0), 7.0, 15.0, next=(200.0, 100.0))
    out = ThesisGuidance().update(0.0, (0.0, 50.0), 0.0, leg, A)
    assert out.heading_ref == pytest.approx(math.atan2(50.0, 100.0))
    assert out.wp_dist == pytest.approx(math.hypot(100.0, 50.0))


def test_inside_the_change_radius_the_turn_speed_is_commanded():
    leg = Leg((0.0, 0.0), (100.0, 0.0), 7.0, 15.0, next=(100.0, 100.0))
    v_turn = turn_reduction(math.pi / 2, 7.0, A)
    r_c = change_radius(15.0, 7.0, v_turn, A)
    g = ThesisGuidance()
    assert g.update(0.0, (100.0 - r_c - 1.0, 0.0), 0.0, leg, A).speed_ref == 7.0
    assert g.update(0.0, (100.0 - r_c + 1.0, 0.0), 0.0, leg, A).speed_ref == pytest.approx(7.0 - v_turn)


def test_inside_the_waypoint_radius_heading_follows_the_next_bridge_then_leaving_moves_on():
    leg = Leg((0.0, 0.0), (100.0, 0.0), 7.0, 15.0, next=(100.0, 100.0))
    g = ThesisGuidance()
    inside = g.update(0.0, (90.0, 5.0), 0.0, leg, A)
    assert inside.heading_ref == pytest.approx(math.pi / 2)   # along W_n+1 - W_n, not from the boat
    assert not inside.reached
    left = g.update(0.1, (95.0, 16.0), 0.0, leg, A)
    assert left.reached and left.heading_ref == pytest.approx(math.pi / 2)


def test_last_waypoint_has_no_slow_down_circle_and_finishes_sticky():
    leg = Leg((0.0, 0.0), (100.0, 0.0), 7.0, 15.0)
    g = ThesisGuidance()
    assert g.update(0.0, (80.0, 0.0), 0.0, leg, A).speed_ref == 7.0    # 20 m out, heading good
    done = g.update(0.1, (90.0, 0.0), 0.3, leg, A)
    assert done.finished and done.speed_ref == 0.0 and done.heading_ref == 0.3
    again = g.update(0.2, (60.0, 0.0), 0.4, leg, A)                     # drifted out: still finished
    assert again.finished and again.heading_ref == 0.4


def test_negative_heading_errors_slow_down_too():
    leg = Leg((0.0, 0.0), (0.0, 500.0), 7.0, 15.0)
    g = ThesisGuidance()
    port = g.update(0.0, (0.0, 0.0), math.pi / 2 - 1.0, leg, A).speed_ref
    starboard = g.update(0.0, (0.0, 0.0), math.pi / 2 + 1.0, leg, A).speed_ref
    assert port == pytest.approx(starboard) and port < 7.0
