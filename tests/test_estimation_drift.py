"""Dead reckoning that holds on runs it was not tuned on: the fallback's two surge chains, the
thrust scale it learns for the controller, and a 30 s outage on a day the model never saw."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marv_autopilot.core.estimation.ekf import BV, KB, UM, V, FallbackEkf
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand
from marv_autopilot.files.modelfile import load_model
from marv_autopilot.files.segments import load_segment
from marv_autopilot.tools.estimator_replay import Outage, run_segment
from sitl.dynamics import VesselSim
from tests.support import SEA_TRIALS

REPO = SEA_TRIALS.parents[1]


def test_the_thrust_scale_is_unknown_before_the_filter_starts():
    assert FallbackEkf(THESIS_MODEL).thrust_scale() == (1.0, math.inf)


def test_the_filter_learns_a_jet_weaker_than_its_model_while_gnss_is_there():
    """A hull whose jet gives 75 % of the model's thrust: fed its ground velocity and heading,
    the filter's thrust scale goes to about 0.75 and its variance shrinks as it does."""
    boat = VesselSim(THESIS_MODEL.with_(k_ft=0.75 * THESIS_MODEL.k_ft), nu=(3.0, 0.0, 0.0))
    ekf = FallbackEkf(THESIS_MODEL)
    ekf.initialise(0.0, 0.0, 0.0, 3.0, 0.0, 0.0)
    _, start_var = ekf.thrust_scale()
    cmd = ActuatorCommand(35.0, 0.0)
    for k in range(1200):   # 120 s at 10 Hz
        for _ in range(5):
            boat.step(cmd.throttle_pct, cmd.steering_deg)
        ekf.predict(0.1, cmd)
        (_, _, psi), (u, v, r) = boat.eta, boat.nu
        c, s = math.cos(psi), math.sin(psi)
        ekf.update_gyro(r)
        ekf.update_heading(psi, 0.005)
        ekf.innovation_velocity(c * u - s * v, s * u + c * v, 0.05)
    scale, var = ekf.thrust_scale()
    assert scale == pytest.approx(0.75, abs=0.05)
    assert var < 0.1 * start_var


def test_with_an_imu_the_surge_follows_the_accelerometer_and_the_model_keeps_its_own():
    """Throttle shut while the accelerometer says the boat gains 1 m/s^2 (over the planing hump,
    say): the kinematic surge u goes up, the model's own surge u_m coasts down."""
    ekf = FallbackEkf(THESIS_MODEL)
    ekf.initialise(0.0, 0.0, 0.0, 5.0, 0.0, 0.0)
    for _ in range(20):   # 1 s, the tie far looser than the gap it sees
        ekf.predict(0.05, ActuatorCommand(0.0, 0.0), imu=(1.0, 0.0), imu_x=1.13)
    assert ekf.x[3] == pytest.approx(6.0, abs=0.05)
    assert ekf.x[UM] < 5.0 - 0.3


def test_the_tie_draws_the_two_surge_chains_together_by_their_variances():
    ekf = FallbackEkf(THESIS_MODEL)
    ekf.initialise(0.0, 0.0, 0.0, 5.0, 0.0, 0.0, vel_sigma=0.1)
    ekf.kf.x[UM, 0] = 4.0
    ekf.kf.P[UM, UM] = 1.0   # the model's speed is the less certain one
    gap_var = ekf.P[3, 3] + ekf.P[UM, UM]
    innovation = ekf.update_model_speed()
    assert innovation.accepted and innovation.dim == 1
    u, um = ekf.x[3], ekf.x[UM]
    assert 4.0 < um < u < 5.0 and 5.0 - u < um - 4.0   # the certain one moves less
    assert ekf.P[3, 3] + ekf.P[UM, UM] - 2 * ekf.P[3, UM] < gap_var


def test_a_crab_learnt_at_speed_is_an_angle_and_shrinks_with_the_speed():
    """A hull that runs straight with a sway of -0.1 u (2022-08-30 crabbed so, -1.2 m/s at 10 m/s
    and -0.15 at 1): learnt at 10 m/s while GNSS is there, then dead reckoned down to 2 m/s on
    the accelerometer, the sway goes with the speed to -0.2 m/s, not on at the -1 m/s a constant
    sway offset would keep (0.8 m/s sideways, 24 m in 30 s)."""
    ekf = FallbackEkf(THESIS_MODEL)
    ekf.initialise(0.0, 0.0, 0.0, 10.0, 0.0, 0.0)
    cmd = ActuatorCommand(60.0, 0.0)
    for _ in range(600):   # 60 s at 10 Hz, heading north: ground velocity (u, v) = (10, -1)
        ekf.predict(0.1, cmd, imu=(0.0, 0.0), imu_x=1.13)
        ekf.update_gyro(0.0)
        ekf.update_heading(0.0, 0.005)
        ekf.innovation_velocity(10.0, -1.0, 0.05)
    assert ekf.x[BV] == pytest.approx(-0.1, abs=0.01)
    for k in range(60):    # no GNSS: 4 s at -2 m/s^2, then 2 s steady
        ekf.predict(0.1, cmd, imu=(-2.0 if k < 40 else 0.0, 0.0), imu_x=1.13)
        ekf.update_gyro(0.0)
        ekf.update_heading(0.0, 0.005)
    assert ekf.x[3] == pytest.approx(2.0, abs=0.2)
    assert ekf.x[V] == pytest.approx(-0.2, abs=0.05)


def test_the_logged_surge_specific_force_carries_the_imus_lever_arm():
    """On the turning circles the logged velocity and the IMU's f_x agree only with the r^2 l_x
    of an IMU about 1.1 m ahead of the point the solution refers to, which the replay gives the
    fallback (without it the surge residual moved with every turn)."""
    seg = load_segment(SEA_TRIALS / "dev_0623_turning_circles.csv")
    u, v, r = seg["u"], seg["v"], seg["r"]
    residual = np.gradient(u, seg.t) - (seg["ax"] - 9.80665 * np.sin(seg["pitch"]) + r * v)
    ok = np.isfinite(residual) & np.isfinite(r)
    lever, _bias = np.linalg.lstsq(np.c_[r[ok] ** 2, np.ones(ok.sum())], residual[ok], rcond=None)[0]
    assert 0.9 < lever < 1.4


@pytest.mark.parametrize("start", [10.0, 85.0])
def test_a_30_s_outage_on_a_day_the_model_was_not_fitted_on_drifts_under_10_m(start):
    """The autonomous run of 2021-09-23 at 5 m/s, dead reckoned with the model fitted on
    2021-07-20 alone, from 10 s (the filter has had 10 s of GNSS) and from 85 s."""
    seg = load_segment(SEA_TRIALS / "dev_0923_vastervik_sok_auto.csv").window(None, start + 30.0)
    model = load_model(REPO / "params" / "marv_fitted.2021-07-20.yaml")
    result = run_segment(seg, ParamStore(), model, Outage(start, 30.0))
    assert 4.0 < result["outage_mean_speed_mps"] < 6.5
    assert result["drift_at_30s_m"] < 10.0
    assert result["drift_at_30s_m"] < 2.0 * result["sigma_at_30s_m"]


def test_the_drift_splits_into_what_the_surge_and_the_sway_errors_carried():
    """The outage 10 s into dev_0720_zcourse_auto, over the climb onto the plane (4.8 to 6.8 m/s
    at a constant 35 %) with 10 s of GNSS before it: the fallback's surge falls behind the
    boat's (the drift is along track, behind it), its sway matters less."""
    seg = load_segment(SEA_TRIALS / "dev_0720_zcourse_auto.csv").window(None, 40.0)
    result = run_segment(seg, ParamStore(), THESIS_MODEL, Outage(10.0, 30.0))
    assert result["drift_surge_m"] < -0.7 * result["drift_at_30s_m"]
    assert abs(result["drift_sway_m"]) < 0.5 * abs(result["drift_surge_m"])


def _lateral_ekf(u: float, r: float) -> FallbackEkf:
    ekf = FallbackEkf(THESIS_MODEL)
    ekf.initialise(0.0, 0.0, 0.0, u, 0.0, r)
    return ekf


def test_with_a_lateral_imu_a_steady_turn_sways_as_the_drift_law_not_as_the_jets_side_force():
    """A starboard turn at 5 m/s and 0.5 rad/s, nozzle 15 deg to starboard, the lateral
    accelerometer reading the turn's centripetal r u and nothing more: the sway settles to
    k_b r u (-1 m/s with the prior -0.4 s/rad). The thesis model's side force would hold it
    0.6 m/s off that, to port of where the logs sway."""
    ekf = _lateral_ekf(5.0, 0.5)
    cmd = ActuatorCommand(40.0, -15.0)
    for _ in range(100):   # 5 s
        u, v, r = ekf.x[3], ekf.x[V], ekf.x[5]
        ekf.predict(0.05, cmd, imu=(-r * v - r * r * 1.13, 0.0), imu_x=1.13, imu_y=(r * u, 0.0, 0.0))
        ekf.update_gyro(0.5)
    u, v, r, b_v, k_b = ekf.x[3], ekf.x[V], ekf.x[5], ekf.x[BV], ekf.x[KB]
    assert v == pytest.approx((k_b * r + b_v) * u, abs=0.05)
    assert v == pytest.approx(-1.0, abs=0.1)


def test_the_sway_follows_the_lateral_accelerometer_ahead_of_the_law_and_then_settles_back_to_it():
    """Running straight at 5 m/s, the IMU reads 1 m/s^2 to starboard for 0.3 s (a gust, a wave,
    the first instant of a turn): the sway picks it up at once, then relaxes to the law's 0
    over EST_SWAY_TC. Without the lateral axis the sway would not have moved."""
    ekf = _lateral_ekf(5.0, 0.0)
    cmd = ActuatorCommand(30.0, 0.0)
    for k in range(100):   # 5 s
        ekf.predict(0.05, cmd, imu=(0.0, 0.0), imu_x=1.13, imu_y=(1.0 if k < 6 else 0.0, 0.0, 0.0))
        ekf.update_gyro(0.0)
        if k == 5:
            assert ekf.x[V] > 0.2
    assert abs(ekf.x[V]) < 0.02


def test_the_sway_takes_the_roll_and_the_accelerometers_lever_arm_out_of_the_lateral_force():
    """At rest, heeled 10 deg to starboard, the accelerometer reads -g sin(10 deg); 1.13 m ahead
    of the reference point it also reads r_dot l_x while the yaw rate builds: neither is a sway."""
    ekf = _lateral_ekf(0.0, 0.0)
    roll = math.radians(10.0)
    for _ in range(20):
        ekf.predict(0.05, ActuatorCommand(0.0, 0.0), imu=(0.0, 0.0), imu_x=1.13,
                    imu_y=(-9.80665 * math.sin(roll) + 0.3 * 1.13, roll, 0.3))
    assert abs(ekf.x[V]) < 0.01


def test_the_turn_of_the_heading_test_is_dead_reckoned_with_the_sway_the_boat_ran():
    """dev_0720_heading_test_auto, GNSS out from 4 s: at 15-18 s the boat turns to port at up to
    0.75 rad/s, nozzle 19 deg to port, and sways 0.5-0.7 m/s to starboard. The jet's side force
    held the fallback's sway at 0.0-0.3 m/s, and the surge's r v carried the miss (12.7 m after
    30 s, 9.4 m of it along track); the lateral accelerometer keeps it under 10 m."""
    seg = load_segment(SEA_TRIALS / "dev_0720_heading_test_auto.csv")
    result = run_segment(seg, ParamStore(), THESIS_MODEL, Outage(4.0, 30.0))
    assert result["drift_end_m"] < 10.0
