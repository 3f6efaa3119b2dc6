"""The NCU steering stepper and the engine lag, as the firmware and the sea trials describe them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marv_autopilot.files.segments import load_segment
from sitl.actuators import (DEG_PER_MICROSTEP, NCU_GAIN, STEERING_LIMIT_DEG, SteeringActuator,
                            ThrottleActuator)

from tests.support import SEA_TRIALS as _SEA

SEA_TRIALS = str(_SEA)


def settle_time(act: SteeringActuator, target: float, band: float, dt: float = 0.001) -> float:
    t = 0.0
    while abs(act.step(target, dt) - target) > band:
        t += dt
        assert t < 5.0, "steering never got there"
    return t


def test_the_microstep_conversion_is_a_200_step_motor_at_1_32_through_the_26_50_pulleys() -> None:
    assert DEG_PER_MICROSTEP == pytest.approx(360.0 / (200 * 32) * 26 / 50)
    assert NCU_GAIN * DEG_PER_MICROSTEP == pytest.approx(6.29, abs=0.01)   # deg/s per deg error


def test_errors_inside_the_half_degree_deadband_do_not_move_the_stepper() -> None:
    act = SteeringActuator(5.0)
    for _ in range(100):
        act.step(5.45, 0.01)
    assert act.angle_deg == 5.0 and act.measured_deg == 5.0


def test_a_step_settles_in_about_the_lag_the_sea_trials_show_and_stops_in_the_deadband() -> None:
    act = SteeringActuator(0.0)
    t90 = settle_time(act, 10.0, band=1.0)
    assert 0.3 < t90 < 0.6
    for _ in range(200):
        act.step(10.0, 0.01)
    assert abs(act.angle_deg - 10.0) < 0.6
    assert abs(act.measured_deg - 10.0) < 0.5 + 1e-9


@pytest.mark.parametrize("error", [1.0, 2.0, -3.0])
def test_the_stepper_runs_at_215_microsteps_per_second_per_degree_of_error(error: float) -> None:
    act = SteeringActuator(0.0)
    act.step(error, 0.047)           # loops at 13.6 and 30.6 ms still see the unmoved angle
    assert act.rate_deg_s == pytest.approx(NCU_GAIN * error * DEG_PER_MICROSTEP, rel=1e-9)


def test_the_driver_ramps_the_stepper_at_its_configured_acceleration() -> None:
    act = SteeringActuator(0.0)
    act.step(20.0, 0.0136 + 0.010)   # 10 ms after the first loop asked for 126 deg/s
    assert act.rate_deg_s == pytest.approx(25000 * DEG_PER_MICROSTEP * 0.010, rel=1e-6)


def test_a_coarser_motor_configuration_turns_the_handlebar_faster_per_degree_of_error() -> None:
    act = SteeringActuator(0.0)
    act.configure(fullstep_resolution=100, max_acceleration=50000)
    act.step(2.0, 0.047)
    assert act.rate_deg_s == pytest.approx(2 * NCU_GAIN * 2.0 * DEG_PER_MICROSTEP, rel=1e-9)
    with pytest.raises(ValueError, match="motor configuration"):
        act.configure(fullstep_resolution=0)


def test_the_handlebar_stops_at_the_travel_limit() -> None:
    act = SteeringActuator(0.0)
    for _ in range(500):
        act.step(40.0, 0.01)
    assert act.angle_deg == STEERING_LIMIT_DEG
    act = SteeringActuator(0.0, limit_deg=22.0)
    for _ in range(500):
        act.step(-40.0, 0.01)
    assert act.angle_deg == -22.0


def test_the_reported_angle_is_the_mean_of_the_samples_17_to_30_ms_old() -> None:
    act = SteeringActuator(0.0)
    samples = [0.0]                                  # the sample taken at t = 0
    for _ in range(30):                              # one 3.4 ms sample per call
        samples.append(act.step(15.0, 0.0034))
        if len(samples) >= 10:
            assert act.measured_deg == pytest.approx(np.mean(samples[-10:-5]), abs=1e-12)
    assert act.angle_deg - act.measured_deg > 0.5    # it lags a moving shaft


def test_the_ncu_model_tracks_the_logged_angle_of_an_autonomous_run() -> None:
    seg = load_segment(f"{SEA_TRIALS}/dev_0720_heading_test_auto.csv")
    cmd, logged = seg["steering_cmd"], seg["steering_angle"]
    first = int(np.flatnonzero(np.isfinite(cmd))[0])
    act = SteeringActuator(logged[first])
    sim, last = [], cmd[first]
    for i in range(first, len(cmd)):
        last = cmd[i] if math.isfinite(cmd[i]) else last
        sim.append(act.measured_deg)
        act.step(last, 0.05)
    err = np.array(sim) - logged[first:]
    pure_delay = cmd[first:-5] - logged[first + 5:]     # best fixed delay, 0.25 s
    assert np.sqrt(np.mean(err**2)) < 1.5
    assert np.sqrt(np.mean(err**2)) < np.sqrt(np.nanmean(pure_delay**2))


def test_bad_steering_targets_and_steps_are_refused() -> None:
    act = SteeringActuator(0.0)
    with pytest.raises(ValueError, match="finite"):
        act.step(math.nan, 0.01)
    with pytest.raises(ValueError, match="dt"):
        act.step(1.0, -0.01)
    with pytest.raises(ValueError):
        SteeringActuator(math.inf)


def test_engine_lag_reaches_63_percent_after_one_time_constant_whatever_the_step() -> None:
    for dt in (0.001, 0.01, 0.05):
        engine = ThrottleActuator(0.25)
        for _ in range(round(0.25 / dt)):
            value = engine.step(80.0, dt)
        assert value == pytest.approx(80.0 * (1.0 - math.exp(-1.0)), rel=1e-9)


def test_engine_throttle_is_clamped_and_bad_values_refused() -> None:
    engine = ThrottleActuator(0.0)
    assert engine.step(130.0, 0.01) == 100.0
    assert engine.step(-5.0, 0.01) == 0.0
    with pytest.raises(ValueError, match="finite"):
        engine.step(math.nan, 0.01)
    with pytest.raises(ValueError):
        ThrottleActuator(-1.0)
