"""The simulated hull against cases worked out independently of it (thesis ch. 3 equations)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from marv_autopilot.core.model import THESIS_MODEL
from sitl.dynamics import VesselSim

# The thesis numbers, written out here so that the checks do not lean on the code under test.
RHO, D_NOZZLE, U_REL, K_FT, F_K = 1025.0, 0.08, 8224.92, 0.39, 18.7635
M_U = 480.5 * 21 / 20                       # m - X_udot, X_udot = -m/20


def jet_thrust(u_tr: float, u: float) -> float:
    v2 = math.sqrt(2 * U_REL * u_tr / RHO)
    return RHO * math.pi * (D_NOZZLE / 2) ** 2 * v2 * (v2 - u) * K_FT


def drag(u: float) -> float:
    return 0.972 * u**3 - 26.2 * u**2 + 285.7 * u


def run(sim: VesselSim, seconds: float, throttle: float, steering: float) -> None:
    for _ in range(round(seconds / sim.dt)):
        sim.step(throttle, steering)


@pytest.mark.parametrize("throttle", [20.0, 40.0, 70.0])
def test_throttle_step_settles_where_jet_thrust_balances_the_cubic_drag(throttle: float) -> None:
    expected = brentq(lambda u: jet_thrust(throttle, u) - drag(u), 0.1, 30.0)
    sim = VesselSim()
    run(sim, 40.0, throttle, 0.0)
    assert sim.nu[0] == pytest.approx(expected, abs=1e-3)
    assert sim.nu[1] == 0.0 and sim.nu[2] == 0.0
    assert sim.nu_dot[0] == pytest.approx(0.0, abs=1e-4)


def test_linear_thrust_model_settles_where_fk_times_throttle_balances_the_drag() -> None:
    expected = brentq(lambda u: F_K * 40.0 - drag(u), 0.1, 30.0)
    sim = VesselSim(THESIS_MODEL.with_(thrust_model="linear"))
    run(sim, 40.0, 40.0, 0.0)
    assert sim.nu[0] == pytest.approx(expected, abs=1e-3)


def test_zero_input_decays_as_the_coast_down_law() -> None:
    law = solve_ivp(lambda t, u: -drag(u[0]) / M_U, (0.0, 8.0), [15.0], dense_output=True,
                    rtol=1e-11, atol=1e-11)
    sim = VesselSim(nu=(15.0, 0.0, 0.0))
    for t_check in (1.0, 3.0, 8.0):
        run(sim, t_check - sim.t, 0.0, 0.0)
        assert sim.t == pytest.approx(t_check)
        assert sim.nu[0] == pytest.approx(law.sol(t_check)[0], abs=1e-6)
    assert sim.eta[1] == 0.0 and sim.eta[2] == 0.0


def test_steering_to_port_turns_the_boat_to_port() -> None:
    sim = VesselSim(nu=(8.0, 0.0, 0.0))
    run(sim, 5.0, 40.0, 10.0)
    north, east, psi = sim.eta
    assert sim.nu[2] < -0.1                 # r negative: turning to port
    assert psi < -0.5                       # heading decreasing from north
    assert east < 0.0                       # the track bends to port (west)
    mirror = VesselSim(nu=(8.0, 0.0, 0.0))
    run(mirror, 5.0, 40.0, -10.0)
    assert mirror.eta == pytest.approx((north, -east, -psi), abs=1e-9)


def test_steady_turn_feels_the_centripetal_acceleration_towards_the_centre() -> None:
    sim = VesselSim(nu=(8.0, 0.0, 0.0))
    run(sim, 120.0, 40.0, 10.0)
    u, v, r = sim.nu
    ud, vd, _ = sim.nu_dot
    ax, ay = sim.accel_body
    assert (ax, ay) == pytest.approx((ud - r * v, vd + r * u), rel=1e-12)
    assert abs(ud) < 1e-5 and abs(vd) < 1e-5                   # settled
    assert ay == pytest.approx(r * u, rel=1e-4) and ay < 0.0   # centre of a port turn is to port


def test_heading_east_runs_east() -> None:
    sim = VesselSim(eta=(10.0, 20.0, math.pi / 2), nu=(5.0, 0.0, 0.0))
    steady = brentq(lambda u: jet_thrust(30.0, u) - drag(u), 0.1, 30.0)
    sim.reset(sim.eta, (steady, 0.0, 0.0))
    run(sim, 10.0, 30.0, 0.0)
    assert sim.eta[0] == pytest.approx(10.0, abs=1e-9)
    assert sim.eta[1] == pytest.approx(20.0 + 10.0 * steady, rel=1e-6)
    assert sim.velocity_ned == pytest.approx((0.0, steady), abs=1e-6)


def test_rk4_error_falls_with_the_fourth_power_of_the_step() -> None:
    def final(dt: float) -> np.ndarray:
        sim = VesselSim(dt=dt, nu=(9.0, -0.3, -0.2))
        run(sim, 4.0, 60.0, 15.0)
        return np.array(sim.eta + sim.nu)

    reference = final(0.0005)
    errors = [np.max(np.abs(final(dt) - reference)) for dt in (0.01, 0.005, 0.0025)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(11.0 < q < 22.0 for q in ratios), ratios     # 2^4 = 16


def test_nu_dot_is_the_model_force_balance_with_every_coupling_scaled() -> None:
    model = THESIS_MODEL.with_(steering_bias_deg=2.5, k_yaw=0.8, k_sway=1.3, k_mv=0.4)
    for m in (model, model.with_(thrust_model="linear")):
        sim = VesselSim(m, nu=(7.0, 0.4, -0.15))
        sim.step(55.0, -6.0)
        u, v, r = sim.nu
        X, Y, N = m.tau(55.0, math.radians(-6.0), u)
        expected = ((X - m.surge_drag(u)) / m.m_u, (Y - m.sway_damping(v)) / m.m_v,
                    (N - m.yaw_damping(r)) / m.I_r)
        assert sim.nu_dot == pytest.approx(expected, rel=1e-12)


BUCKET = THESIS_MODEL.with_(k_rev=0.2, k_rev_thr=0.5, k_yaw_rev=2.0, steering_bias_rev_deg=4.0)
"""A model with a reverse bucket (the thesis's has none)."""


def test_the_thesis_model_knows_no_bucket_and_ignores_the_reverse_lever() -> None:
    pulled, free = VesselSim(nu=(5.0, 0.1, 0.02)), VesselSim(nu=(5.0, 0.1, 0.02))
    run(free, 2.0, 30.0, 3.0)
    for _ in range(200):
        pulled.step(30.0, 3.0, 60.0)
    assert pulled.nu == free.nu and pulled.eta == free.eta


def test_the_bucket_backs_the_boat_up_to_where_its_thrust_balances_the_drag() -> None:
    """X = -k_ft rho A v2 (k_rev v2 + u) on the pump's throttle k_rev_thr x lever; the forward
    lever is ignored while the bucket is down, as on the RiDE boat."""
    sim = VesselSim(BUCKET)
    for _ in range(3000):
        sim.step(80.0, 4.0, 60.0)
    u = sim.nu[0]
    v2 = math.sqrt(2 * U_REL * 30.0 / RHO)             # 0.5 x 60 %
    thrust = -RHO * math.pi * (D_NOZZLE / 2) ** 2 * v2 * (0.2 * v2 + u) * K_FT
    assert u < -0.3
    assert thrust == pytest.approx(-drag(-u), rel=1e-3)


def test_the_bucket_brakes_a_boat_running_ahead_harder_than_one_backing_up() -> None:
    ahead, astern = (BUCKET.tau(0.0, math.radians(4.0), u, reverse_pct=60.0)[0] for u in (8.0, -1.0))
    assert ahead < astern < 0.0


def test_with_the_bucket_down_steering_past_its_straight_angle_turns_to_port() -> None:
    port, starboard = VesselSim(BUCKET, nu=(-0.8, 0, 0)), VesselSim(BUCKET, nu=(-0.8, 0, 0))
    for _ in range(200):
        port.step(0.0, 9.0, 50.0), starboard.step(0.0, 0.0, 50.0)
    assert port.nu[2] < 0.0 < starboard.nu[2]


def test_the_bucket_forces_are_the_models_in_both_thrust_models() -> None:
    for m in (BUCKET, BUCKET.with_(thrust_model="linear")):
        sim = VesselSim(m, nu=(3.0, 0.2, -0.1))
        sim.step(40.0, 7.0, 70.0)
        u, v, r = sim.nu
        X, Y, N = m.tau(40.0, math.radians(7.0), u, reverse_pct=70.0)
        expected = ((X - m.surge_drag(u)) / m.m_u, (Y - m.sway_damping(v)) / m.m_v,
                    (N - m.yaw_damping(r)) / m.I_r)
        assert sim.nu_dot == pytest.approx(expected, rel=1e-12)



EVERY_TERM = THESIS_MODEL.with_(x_rr=1100.0, n_u=120.0, throttle_idle_pct=8.0, y_ur=450.0, n_uv=250.0,
                                x_hump=300.0, u_hump=4.5, w_hump=1.2, steering_bias_deg=2.5, k_yaw=0.8,
                                k_sway=1.3, k_mv=0.4, k_rev=0.15, k_rev_thr=0.6, k_yaw_rev=-1.5,
                                steering_bias_rev_deg=-3.0)
"""A model with every term the thesis leaves at zero switched on (turning drag, speed damping,
idle thrust, sway-yaw coupling, planing hump, nozzle biases and couplings, reverse bucket)."""


def test_the_models_resistance_is_the_thesis_laws_and_the_single_terms_are_read_out_of_it() -> None:
    """D(nu) nu at 5 m/s, 0.5 m/s sway, 0.3 rad/s: the cubic (0.972 u^2 - 26.2 u + 285.7) u, the
    sway (300 |v| + 20) v and the yaw (1500 |r| + 130) r of tables 3.6-3.7; the EKF's and sysid's
    single-term laws are the same numbers, turning drag included (x_rr r^2 once past 1 m/s)."""
    assert THESIS_MODEL.damping(5.0, 0.5, 0.3) == pytest.approx((895.0, 85.0, 174.0), rel=1e-12)
    assert THESIS_MODEL.turn_drag(5.0, 0.3) == 0.0
    m, (u, v, r) = EVERY_TERM, (2.5, -0.4, 0.35)
    X, Y, N = m.damping(u, v, r)
    assert m.surge_drag(u) + m.turn_drag(u, r) == pytest.approx(X, rel=1e-12)
    assert m.turn_drag(u, r) == pytest.approx(1100.0 * r * r, rel=1e-9)
    assert (m.sway_damping(v), m.yaw_damping(r, u)) == (Y, N)


@pytest.mark.parametrize("nu", [(2.5, -0.4, 0.35), (0.6, 0.2, -0.5), (-0.7, 0.1, 0.2), (9.0, 1.2, -0.1),
                                (4.5, 0.05, -0.02)])
def test_the_damping_jacobian_is_the_derivative_of_the_resistance_laws(nu: tuple[float, float, float]) -> None:
    """d(D(nu) nu)/d nu, row by row, against central differences of ``damping`` itself, with every
    term on (inside the fade, beyond it, astern, on the hump's peak) and for the thesis's laws."""
    h = 1e-6
    for m in (THESIS_MODEL, EVERY_TERM):
        numeric = []
        for j in range(3):
            ahead, behind = list(nu), list(nu)
            ahead[j] += h
            behind[j] -= h
            numeric.append([(a - b) / (2 * h) for a, b in zip(m.damping(*ahead), m.damping(*behind))])
        rows = m.damping_jacobian(*nu)
        for i in range(3):
            assert rows[i] == pytest.approx([numeric[j][i] for j in range(3)], rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("thrust_model", ["jet", "linear"])
def test_the_hull_integrates_the_models_force_laws_and_nothing_else(thrust_model: str) -> None:
    """Across speeds from backing up to 15 m/s, sideslip and yaw of both signs, the whole throttle
    range, full lock and the reverse lever: nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu), each term
    from the model's own law."""
    m = EVERY_TERM.with_(thrust_model=thrust_model)
    rng = np.random.default_rng(16)
    states = [(u, v, r) for u in (-2.0, -0.4, 0.0, 0.6, 3.0, 4.5, 9.0, 15.0) for v in (-0.8, 0.0, 0.5)
              for r in (-0.6, 0.0, 0.3)]
    for u0, v0, r0 in states:
        throttle, steering = rng.uniform(-10.0, 110.0), rng.uniform(-24.0, 24.0)
        reverse = float(rng.choice([0.0, 45.0, 100.0]))
        sim = VesselSim(m, nu=(u0, v0, r0))
        sim.step(throttle, steering, reverse)
        u, v, r = sim.nu
        X, Y, N = m.tau(throttle, math.radians(steering), u, reverse)
        damping = (m.surge_drag(u) + m.turn_drag(u, r), m.sway_damping(v), m.yaw_damping(r, u))
        coriolis = m.coriolis(u, v, r)
        expected = [(f - c - d) / mass for f, c, d, mass in zip((X, Y, N), coriolis, damping, (m.m_u, m.m_v, m.I_r))]
        assert sim.nu_dot == pytest.approx(expected, rel=1e-12, abs=1e-12), (u0, v0, r0, throttle, steering, reverse)


def test_throttle_is_clamped_to_the_dbw_range() -> None:
    over, full = VesselSim(nu=(5.0, 0, 0)), VesselSim(nu=(5.0, 0, 0))
    under, idle = VesselSim(nu=(5.0, 0, 0)), VesselSim(nu=(5.0, 0, 0))
    for _ in range(100):
        over.step(150.0, 0.0), full.step(100.0, 0.0), under.step(-20.0, 0.0), idle.step(0.0, 0.0)
    assert over.nu == full.nu and under.nu == idle.nu


@pytest.mark.parametrize("throttle, steering, reverse",
                         [(math.nan, 0.0, 0.0), (10.0, math.inf, 0.0), (10.0, -math.nan, 0.0), (0.0, 0.0, math.nan)])
def test_non_finite_inputs_are_refused_and_leave_the_state_alone(throttle: float, steering: float,
                                                                 reverse: float) -> None:
    sim = VesselSim(nu=(5.0, 0.1, 0.0))
    with pytest.raises(ValueError, match="finite"):
        sim.step(throttle, steering, reverse)
    assert sim.nu == pytest.approx((5.0, 0.1, 0.0)) and sim.t == 0.0


def test_steps_slower_than_100_hz_and_bad_states_are_refused() -> None:
    with pytest.raises(ValueError, match="100 Hz"):
        VesselSim(dt=0.02)
    with pytest.raises(ValueError, match="finite"):
        VesselSim(eta=(0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="thrust_model"):
        VesselSim(THESIS_MODEL.with_(thrust_model="propeller"))
    with pytest.raises(ValueError, match="model parameters"):
        VesselSim(THESIS_MODEL.with_(k_ft=math.nan))
    with pytest.raises(ValueError, match="model parameters"):
        VesselSim(THESIS_MODEL.with_(I_z=-300.0))


@pytest.mark.slow
def test_time_is_counted_in_whole_steps_and_reset_can_restart_it() -> None:
    sim = VesselSim(dt=0.01)
    run(sim, 1000.0, 10.0, 0.0)
    assert sim.t == 1000.0
    sim.reset((0.0, 0.0, 0.0), (3.0, 0.0, 0.0), t=5.0)
    sim.step(0.0, 0.0)
    assert sim.t == pytest.approx(5.01, abs=1e-12)
