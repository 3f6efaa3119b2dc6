"""LQR synthesis against marv-system.md section 11.2 and the gains the boat flew."""

import math

import pytest

from marv_autopilot.core.control import Autopilot, BOAT_HEADING_GAINS, BOAT_SURGE_GAINS
from marv_autopilot.core.control.synthesis import (heading_gains, heading_plant, holding_throttle, surge_gains,
                                                   surge_plant)
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore

QU, RU = (300.0, 1000.0), 1.0
QH, RH = (200.0, 1.0, 1.0), 100.0


def test_surge_as_printed_eq_4_4_gives_the_boats_commented_out_gains():
    assert surge_gains(THESIS_MODEL, QU, RU, None, as_printed=True) == pytest.approx((11.194, 40.025), abs=2e-3)
    discrete = surge_gains(THESIS_MODEL, QU, RU, 0.02, as_printed=True)
    assert discrete == pytest.approx((10.914, 39.544), abs=2e-3)
    assert discrete == pytest.approx((10.9042, 39.2224), rel=0.01)  # left commented out on the boat


def test_surge_physically_right_model_gives_the_table_gains():
    assert surge_gains(THESIS_MODEL, QU, RU, None) == pytest.approx((17.321, 36.833), abs=2e-3)
    assert surge_gains(THESIS_MODEL, QU, RU, 0.02) == pytest.approx((17.085, 36.398), abs=2e-3)


def test_surge_plant_puts_drag_on_the_speed_error_not_on_its_integral():
    A, B = surge_plant(THESIS_MODEL)
    assert A[1, 1] == pytest.approx(-146.4 / (480.5 * 1.05))
    assert A[1, 0] == 0.0
    assert B[1, 0] == pytest.approx(18.7635 / (480.5 * 1.05))


def test_heading_physically_right_model_gives_the_table_gains():
    assert heading_gains(THESIS_MODEL, QH, RH, None) == pytest.approx((-1.4142, -1.8209, -0.6087), abs=2e-4)
    assert heading_gains(THESIS_MODEL, QH, RH, 0.02) == pytest.approx((-1.3845, -1.7965, -0.6021), abs=2e-4)


def test_heading_plant_uses_the_effective_inertia_and_steering_to_port_turns_to_port():
    A, B = heading_plant(THESIS_MODEL)
    assert THESIS_MODEL.I_r == pytest.approx(434.5, abs=0.1)
    assert A[2, 2] == pytest.approx(-850.0 / THESIS_MODEL.I_r)
    assert B[2, 0] == pytest.approx(-1.443 * 1052.0 / THESIS_MODEL.I_r)
    assert B[2, 0] < 0  # positive (port) steering gives negative (port) yaw acceleration


def test_heading_integral_gain_is_minus_root_q11_over_r_for_any_speed():
    for u in (4.0, 8.0, 12.0):
        k_i, _, _ = heading_gains(THESIS_MODEL, QH, RH, None, u_ss=u)
        assert k_i == pytest.approx(-math.sqrt(200.0 / 100.0), abs=1e-6)


def test_default_parameters_synthesise_the_discrete_physically_right_gains():
    ap = Autopilot(ParamStore(), THESIS_MODEL)
    assert ap.surge_gains == pytest.approx((17.085, 36.398), abs=2e-3)
    assert ap.heading_gains == pytest.approx((-1.3845, -1.7965, -0.6021), abs=2e-4)


def test_fixed_gain_option_uses_the_gains_the_boat_flew():
    params = ParamStore()
    params.set("MARV_CTRL_GAINS", 1, persist=False)
    ap = Autopilot(params, THESIS_MODEL)
    assert ap.surge_gains == BOAT_SURGE_GAINS == (4.798, 16.726)
    assert ap.heading_gains == BOAT_HEADING_GAINS == (-1.1113, -1.3918, -0.8918)


def test_weights_from_parameters_change_the_synthesis():
    params = ParamStore()
    params.set("MARV_LQR_RH", 10.0, persist=False)
    ap = Autopilot(params, THESIS_MODEL)
    assert ap.heading_gains == pytest.approx(heading_gains(THESIS_MODEL, QH, 10.0, 0.02))
    assert heading_gains(THESIS_MODEL, QH, 10.0, None)[0] == pytest.approx(-math.sqrt(20.0))


@pytest.mark.parametrize("u", [0.5, 3.0, 7.0, 12.0])
def test_the_feed_forward_throttle_balances_the_jets_thrust_against_the_drag(u):
    throttle = holding_throttle(THESIS_MODEL, u)
    assert THESIS_MODEL.thrust(throttle, u) == pytest.approx(THESIS_MODEL.surge_drag(u), rel=1e-6)
    # a jet 30 % weaker needs more throttle for the same speed; past full throttle it is capped
    assert holding_throttle(THESIS_MODEL.thrust_scaled(0.7), u) > throttle
    assert holding_throttle(THESIS_MODEL, 40.0) == 100.0


def test_a_scaled_jet_scales_the_surge_plants_input_and_not_the_heading_plant():
    weaker = THESIS_MODEL.thrust_scaled(0.7)
    assert surge_plant(weaker)[1][1, 0] == pytest.approx(0.7 * surge_plant(THESIS_MODEL)[1][1, 0])
    assert heading_plant(weaker, 6.0)[1] == pytest.approx(heading_plant(THESIS_MODEL, 6.0)[1])
    with pytest.raises(ValueError, match="thrust scale"):
        THESIS_MODEL.thrust_scaled(0.0)
