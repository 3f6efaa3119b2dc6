"""Surge and heading regulators, prefilters and re-synthesis, against hand-computed values."""

import math

import pytest

from marv_autopilot.core.control import Autopilot
from marv_autopilot.core.control.filters import LowPass, RateLimiter, SecondOrderPrefilter
from marv_autopilot.core.control.regulators import HeadingRegulator, SurgeRegulator
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, NavState

DT = 0.02


def nav(u=5.0, psi=0.0, r=0.0):
    return NavState(0.0, 0.0, 0.0, psi, u, 0.0, r, 57.7, 11.65)


def test_surge_regulator_is_integral_plus_proportional_on_the_shaped_error():
    reg = SurgeRegulator((17.0, 36.0), -3.0, DT, 3.6, 0.8, 1.5)
    reg.reset(6.0)                       # shaped reference at rest at 6 m/s
    reg.integral = 0.0
    assert reg.update(6.0, 5.0) == pytest.approx(36.0 * 1.0)               # e = 1, integral still 0
    assert reg.update(6.0, 5.0) == pytest.approx(17.0 * DT * 1.0 + 36.0)   # forward Euler of e


def test_surge_anti_windup_bleeds_the_integral_by_the_saturation_excess():
    reg = SurgeRegulator((17.0, 36.0), -3.0, DT, 3.6, 0.8, 1.5)
    reg.reset(6.0)
    reg.integral = 0.0
    raw = reg.update(6.0, 5.0)
    reg.applied(30.0)                    # the limiter cut 36 % to 30 %
    reg.update(6.0, 5.0)
    assert reg.integral == pytest.approx(DT * (1.0 + -3.0 * (raw - 30.0)))


def test_heading_regulator_steers_to_starboard_for_a_reference_to_starboard():
    reg = HeadingRegulator((-1.3845, -1.7965, -0.6021), 5.0, DT, 3.0, 2.0, math.radians(20), 10.0)
    reg.reset(0.0, 0.0)
    reg.prefilter.reset(math.radians(10))  # shaped reference already 10 deg to starboard
    steering = reg.update(math.radians(10), 0.0, 0.0)
    assert steering == pytest.approx(math.degrees(-1.7965 * math.radians(10) + 0.6021 * reg.prefilter.rate))
    assert steering < 0


def test_heading_regulator_damps_yaw_rate_against_the_turn():
    reg = HeadingRegulator((-1.3845, -1.7965, -0.6021), 5.0, DT, 3.0, 2.0, math.radians(20), 10.0,
                           rate_feedforward=False)
    reg.reset(0.0, 0.2)                  # turning to starboard at 0.2 rad/s
    reg.integral = 0.0
    steering = reg.update(0.0, 0.0, 0.2)
    assert steering == pytest.approx(math.degrees(0.6021 * 0.2))  # to port, against the turn


def test_heading_error_is_wrapped_so_turns_through_south_go_the_short_way():
    reg = HeadingRegulator((-1.3845, -1.7965, -0.6021), 5.0, DT, 3.0, 2.0, math.radians(20), 10.0,
                           rate_feedforward=False)
    reg.reset(math.radians(-179), 0.0)
    reg.integral = 0.0
    reg.prefilter.reset(math.radians(179))   # shaped reference 2 deg to port of -179
    steering = reg.update(math.radians(179), math.radians(-179), 0.0)
    assert reg.error == pytest.approx(math.radians(-2), abs=1e-9)
    assert steering > 0                       # to port, not 358 deg round to starboard


def test_heading_reference_rate_limit_is_in_degrees_per_second():
    """The boat passed 20 'deg/s' as rad/s (section 7.5 item 2); here 90 deg takes >= 4.5 s."""
    pf = SecondOrderPrefilter(3.0, 2.0, math.radians(20.0), DT)
    rates = []
    for _ in range(int(1.0 / DT)):
        pf.update(math.radians(90))
        rates.append(pf.rate)
    assert math.degrees(pf.value) < 20.0
    assert max(rates) <= math.radians(20.0) + 1e-9
    for _ in range(int(20.0 / DT)):
        pf.update(math.radians(90))
    assert math.degrees(pf.value) == pytest.approx(90.0, abs=1e-3)  # unity DC gain (the FIR had 0.998)


def test_prefilter_is_the_standard_second_order_low_pass():
    """Without the rate limit: w^2/(s^2 + 2 zeta w s + w^2) at zeta 1 reaches 1 - 2 e^-2 at t = 2/w."""
    pf = SecondOrderPrefilter(2.0, 1.0, 1e9, 0.001)
    for _ in range(1000):
        pf.update(1.0)
    assert pf.value == pytest.approx(1.0 - (1.0 + 2.0) * math.exp(-2.0), abs=1e-3)


def test_rate_limiter_and_low_pass_hand_values():
    rl = RateLimiter(1.5, 0.0)
    assert rl.update(10.0, DT) == pytest.approx(0.03)   # 1.5 m/s^2 -> 0.03 m/s per step
    lp = LowPass(10.0, DT)
    assert lp.update(1.0) == pytest.approx(1.0 - math.exp(-0.2))


def test_resynthesis_on_a_parameter_change_is_bumpless():
    params = ParamStore()
    ap = Autopilot(params, THESIS_MODEL)
    state = nav(u=5.0, psi=0.0, r=0.0)
    ap.engage(state, ActuatorCommand(30.0, 0.0))
    cmds = []
    for _ in range(100):
        cmds.append(ap.update(7.0, math.radians(30), state))
    before = ap.heading_gains
    params.set("MARV_LQR_QH1", 800.0, persist=False)
    params.set("MARV_LQR_QU2", 3000.0, persist=False)
    naive_integral = ap.heading.integral          # what a plain gain swap would keep
    cmds.append(ap.update(7.0, math.radians(30), state))
    cmds.append(ap.update(7.0, math.radians(30), state))
    assert ap.resyntheses == 1 and ap.heading_gains != before
    # the step across the change is no larger than the steps before and after it
    for attr in ("steering_deg", "throttle_pct"):
        steps = [abs(getattr(b, attr) - getattr(a, attr)) for a, b in zip(cmds[-4:], cmds[-3:])]
        assert steps[1] <= 1.2 * max(steps[0], steps[2]) + 0.05, attr
    # whereas keeping the integral with the new gains would have kicked the nozzle by degrees
    k_i_new = ap.heading_gains[0]
    assert abs(math.degrees((k_i_new - before[0]) * naive_integral)) > 5.0


def test_unrelated_parameter_changes_do_not_resynthesise():
    params = ParamStore()
    ap = Autopilot(params, THESIS_MODEL)
    ap.engage(nav(), ActuatorCommand())
    params.set("WP_RADIUS", 10.0, persist=False)
    ap.update(5.0, 0.0, nav())
    assert ap.resyntheses == 0


def test_gain_scheduling_follows_surge_speed():
    params = ParamStore()
    params.set("MARV_GAIN_SCHED", 1, persist=False)
    ap = Autopilot(params, THESIS_MODEL)
    ap.engage(nav(u=4.0), ActuatorCommand())
    ap.update(4.0, 0.0, nav(u=4.0))
    slow = (ap.heading.k_i, ap.heading.k_psi, ap.heading.k_r)
    ap.update(4.0, 0.0, nav(u=10.0))
    fast = (ap.heading.k_i, ap.heading.k_psi, ap.heading.k_r)
    assert fast == pytest.approx(ap.heading_gains, abs=1e-9)      # u_ss = 10 m/s is the design point
    assert abs(slow[1]) > abs(fast[1])                              # less thrust: more gain on the error
