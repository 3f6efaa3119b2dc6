"""marv_autopilot.core.limits: the one place actuator limits are enforced."""

import math

import pytest

from marv_autopilot.core.limits import Limiter, clamp
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, finite


@pytest.fixture
def lim():
    return Limiter(ParamStore())


def test_throttle_is_saturated_at_thr_max_and_never_negative(lim):
    assert lim.apply(ActuatorCommand(80.0, 0.0), 0.02).throttle_pct == 50.0
    assert lim.apply(ActuatorCommand(-5.0, 0.0), 0.02).throttle_pct == 0.0


def test_steering_is_limited_in_angle_and_in_rate(lim):
    lim.params.set("MARV_STEER_RATE", 500.0, persist=False)
    assert lim.apply(ActuatorCommand(0.0, 40.0), 1.0).steering_deg == 22.0
    assert lim.apply(ActuatorCommand(0.0, -40.0), 1.0).steering_deg == -22.0
    lim.params.set("MARV_STEER_RATE", 60.0, persist=False)
    lim.last_steering_deg = 0.0
    assert lim.apply(ActuatorCommand(0.0, 20.0), 0.02).steering_deg == pytest.approx(1.2)  # 60 deg/s * 0.02 s
    assert lim.apply(ActuatorCommand(0.0, 20.0), 0.02).steering_deg == pytest.approx(2.4)


def test_non_finite_commands_become_zero_throttle_and_keep_the_steering(lim):
    lim.apply(ActuatorCommand(10.0, 5.0), 0.0)
    for bad in (ActuatorCommand(math.nan, 5.0), ActuatorCommand(10.0, math.inf), ActuatorCommand(10.0, 5.0, math.nan)):
        out = lim.apply(bad, 0.02)
        assert out.throttle_pct == 0.0 and out.reverse_pct == 0.0
        assert math.isfinite(out.steering_deg)
    assert lim.rejected == 3
    assert lim.apply(ActuatorCommand(math.nan, math.nan), 0.02).steering_deg == pytest.approx(5.0)


def test_throttle_and_reverse_are_exclusive(lim):
    out = lim.apply(ActuatorCommand(10.0, 0.0, 20.0), 0.02)
    assert out.throttle_pct == 10.0 and out.reverse_pct == 0.0


def test_the_reverse_lever_is_capped_at_rev_max_and_zero_keeps_the_bucket_up(lim):
    assert lim.apply(ActuatorCommand(0.0, 0.0, 90.0), 0.02).reverse_pct == 60.0
    assert lim.apply(ActuatorCommand(0.0, 0.0, -5.0), 0.02).reverse_pct == 0.0
    lim.params.set("MARV_REV_MAX", 0.0, persist=False)
    assert lim.apply(ActuatorCommand(0.0, 0.0, 90.0), 0.02).reverse_pct == 0.0


def test_speed_reference_is_clamped_to_speed_max(lim):
    assert lim.speed_ref(30.0) == 12.0
    assert lim.speed_ref(-1.0) == 0.0
    assert lim.speed_ref(math.nan) == 0.0


def test_limits_follow_live_parameter_changes(lim):
    lim.params.set("MARV_THR_MAX", 70.0, persist=False)
    assert lim.apply(ActuatorCommand(80.0, 0.0), 0.02).throttle_pct == 70.0


def test_a_param_set_of_thr_max_or_steer_max_applies_to_the_next_command(lim):
    assert lim.apply(ActuatorCommand(80.0, 0.0), 0.02).throttle_pct == 50.0
    lim.params.set("MARV_THR_MAX", 70.0, persist=False)
    lim.params.set("MARV_STEER_MAX", 10.0, persist=False)
    lim.params.set("MARV_STEER_RATE", 500.0, persist=False)
    out = lim.apply(ActuatorCommand(80.0, 40.0), 1.0)
    assert (out.throttle_pct, out.steering_deg) == (70.0, 10.0)


@pytest.mark.parametrize("value", [-3.0, 0.0, 0.5, 1.0, 7.0, math.inf, -math.inf, math.nan, 2])
@pytest.mark.parametrize("lo, hi", [(0.0, 1.0), (-2.0, 5.0), (0, 100), (1.0, 1.0), (math.nan, 1.0), (0.0, math.nan)])
def test_clamp_is_min_of_max_exactly(value, lo, hi):
    expected, got = min(max(value, lo), hi), clamp(value, lo, hi)
    assert got is expected or (math.isnan(got) and math.isnan(expected))


def test_only_real_finite_numbers_pass_as_outside_input():
    assert finite(1, -2.5, 0.0) and finite()
    for bad in (math.nan, math.inf, -math.inf, None, "1", [1.0], complex(1, 0)):
        assert not finite(1.0, bad)
