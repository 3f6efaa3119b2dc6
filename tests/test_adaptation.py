"""Online thrust adaptation: control takes the fallback EKF's thrust scale only while it can be
trusted, within bounds, in steps; the surge design follows it bumplessly; a SITL boat whose jet
is 30 % weaker than the model is flown with a scale that moves toward 0.7, logged."""

import math

import pytest

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.core.control import Autopilot
from marv_autopilot.core.control.adaptation import (DISABLED, HUMP, INS, REVERSE, SETTLE_S, SETTLING, TURN,
                                                    VARIANCE, Adaptation, ThrustEvidence, hump_band)
from marv_autopilot.core.control.synthesis import holding_throttle, surge_gains
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, NavState
from marv_autopilot.files.signals import read_signal_log

DT = 0.02


def evidence(estimate: float = 0.7, sigma: float = 0.02, aided: bool = True, reversing: bool = False,
             u: float = 7.0, r: float = 0.0) -> ThrustEvidence:
    return ThrustEvidence(estimate, sigma**2, aided, reversing, u, r)


def run(adaptation: Adaptation, seconds: float, t0: float = 0.0, **kw) -> float:
    """Feed the same evidence for ``seconds`` from ``t0``; the scale in use at the end."""
    for k in range(round(seconds / DT) + 1):
        scale = adaptation.update(t0 + k * DT, lambda: evidence(**kw))
    return scale


def store(**values) -> ParamStore:
    params = ParamStore()
    params.set_many({"MARV_ADAPT": 1, **values})
    return params


def adapting(**params) -> Adaptation:
    return Adaptation(store(**params), THESIS_MODEL)


def test_off_by_default_and_then_the_model_is_used_as_declared():
    a = Adaptation(ParamStore(), THESIS_MODEL)
    assert run(a, 10.0) == 1.0 and a.frozen & DISABLED


def test_a_trusted_estimate_is_taken_after_it_has_been_clean_for_the_settling_time():
    a = adapting()
    assert run(a, SETTLE_S - 0.1) == 1.0 and a.frozen == SETTLING
    assert run(a, 0.2, t0=SETTLE_S - 0.1) == pytest.approx(0.7) and a.frozen == 0


def test_small_moves_of_the_estimate_are_not_acted_on_a_step_is():
    a = adapting(MARV_ADAPT_STEP=0.05)
    run(a, 5.0, estimate=0.7)
    assert run(a, 5.0, t0=5.0, estimate=0.74) == pytest.approx(0.7)    # 0.04 away: held
    assert run(a, 5.0, t0=10.0, estimate=0.76) == pytest.approx(0.76)  # 0.06 away: taken


def test_the_scale_is_bounded_by_min_and_max():
    a = adapting(MARV_ADAPT_MIN=0.6, MARV_ADAPT_MAX=1.4)
    assert run(a, 5.0, estimate=0.2) == pytest.approx(0.6)
    assert run(a, 5.0, t0=5.0, estimate=2.5) == pytest.approx(1.4)


def test_a_tighter_bound_set_in_flight_applies_to_the_scale_in_use_at_once():
    params = store()
    a = Adaptation(params, THESIS_MODEL)
    assert run(a, 5.0, estimate=0.65) == pytest.approx(0.65)
    params.set("MARV_ADAPT_MIN", 0.8)
    assert a.update(5.1, lambda: evidence(estimate=0.65, reversing=True)) == pytest.approx(0.8)


@pytest.mark.parametrize("condition, bit", [
    ({"reversing": True}, REVERSE),
    ({"aided": False}, INS),
    ({"r": math.radians(8.0)}, TURN),
    ({"sigma": 0.2}, VARIANCE),
    ({"estimate": math.nan}, VARIANCE),
])
def test_frozen_while_the_estimate_cannot_be_trusted(condition, bit):
    a = adapting()
    assert run(a, 5.0, estimate=0.7) == pytest.approx(0.7)
    # the estimate runs off while the condition holds: the scale in use stays where it was
    assert run(a, 20.0, t0=5.0, **{"estimate": 1.3, **condition}) == pytest.approx(0.7)
    assert a.frozen & bit


def test_after_a_freeze_the_estimate_waits_the_settling_time_again():
    a = adapting()
    run(a, 5.0, estimate=0.7)
    run(a, 5.0, t0=5.0, estimate=1.0, reversing=True)
    assert run(a, SETTLE_S - 0.2, t0=10.02, estimate=1.0) == pytest.approx(0.7) and a.frozen == SETTLING
    assert run(a, 0.4, t0=10.02 + SETTLE_S - 0.2, estimate=1.0) == pytest.approx(1.0)


def test_switching_it_off_in_flight_returns_to_the_model_as_declared():
    params = store()
    a = Adaptation(params, THESIS_MODEL)
    run(a, 5.0)
    params.set("MARV_ADAPT", 0)
    assert a.update(5.1, evidence) == 1.0


def test_frozen_in_the_planing_hump_of_a_model_that_has_one():
    humped = THESIS_MODEL.with_(x_hump=285.0, u_hump=4.05, w_hump=1.64)
    assert hump_band(THESIS_MODEL) is None
    assert hump_band(humped) == pytest.approx((2.41, 5.69))
    a = Adaptation(store(), humped)
    assert run(a, 10.0, u=4.0) == 1.0 and a.frozen & HUMP
    assert run(a, 10.0, t0=10.02, u=7.0) == pytest.approx(0.7)


def test_the_surge_design_follows_the_thrust_scale_bumplessly():
    params = ParamStore()
    ap = Autopilot(params, THESIS_MODEL)
    nav = NavState(0.0, 0.0, 0.0, 0.0, 6.0, 0.0, 0.0, 57.7, 11.65)
    ap.engage(nav, ActuatorCommand(holding_throttle(THESIS_MODEL, 6.0), 0.0))
    before = ap.update(6.0, 0.0, nav)
    ap.set_thrust_scale(0.7)
    after = ap.update(6.0, 0.0, nav._replace(t=DT))
    assert ap.resyntheses == 1
    assert after.throttle_pct == pytest.approx(before.throttle_pct, abs=0.05)   # no kick
    weaker = THESIS_MODEL.thrust_scaled(0.7)
    dt = 1.0 / params["MARV_LOOP_HZ"]
    assert ap.surge_gains == pytest.approx(surge_gains(weaker, (300.0, 1000.0), 1.0, dt))
    assert ap.surge.feedforward(6.0) == pytest.approx(holding_throttle(weaker, 6.0), abs=0.05)
    assert holding_throttle(weaker, 6.0) > holding_throttle(THESIS_MODEL, 6.0)
    ap.update(6.0, 0.0, nav._replace(t=2 * DT))
    assert ap.resyntheses == 1   # the same scale again: nothing to redo


@pytest.mark.slow
def test_a_sitl_boat_with_a_weaker_jet_is_flown_with_a_scale_moving_toward_it(tmp_path):
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=60.0, mavlink=[], plant_thrust=0.7,
                            params={"MARV_ADAPT": 1}, log_dir=str(tmp_path)))
    try:
        sitl.run()
        stack = sitl.stack
        scale = stack.adaptation.scale
        assert scale <= 0.85                        # at least half-way from the model's 1.0 to the true 0.7
        assert stack.vehicle.helm.autopilot.thrust_scale == scale
        assert stack.vehicle.helm.autopilot.resyntheses >= 1
    finally:
        sitl.close()
    log = read_signal_log(sitl.log_dir / "signals.csv")
    assert log["thrust_scale"][0] == 1.0 and log["thrust_scale"][-1] == pytest.approx(scale)
    assert log["thrust_est"][-1] < 0.85 and log["thrust_sigma"][-1] < 0.05
    assert log["adapt_frozen"][-1] == 0
