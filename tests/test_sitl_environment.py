"""Current, wind and waves: seeded, in the sailors' direction conventions, and sized for MARV."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.dynamics import VesselSim
from sitl.environment import GUST_INTENSITY, Environment


def drift(env: Environment, seconds: float, eta=(0.0, 0.0, 0.0), nu=(0.0, 0.0, 0.0),
          throttle: float = 0.0, steering: float = 0.0) -> VesselSim:
    sim = VesselSim(eta=eta, nu=nu, environment=env)
    for _ in range(round(seconds / sim.dt)):
        sim.step(throttle, steering)
    return sim


@pytest.mark.slow
def test_the_same_seed_gives_the_same_run_and_another_seed_another() -> None:
    sea = dict(wind=(7.0, 200.0), waves=(0.8, 4.0, 120.0), current=(0.4, 30.0))
    a = drift(Environment(seed=7, **sea), 30.0, throttle=30.0, steering=3.0)
    b = drift(Environment(seed=7, **sea), 30.0, throttle=30.0, steering=3.0)
    c = drift(Environment(seed=8, **sea), 30.0, throttle=30.0, steering=3.0)
    assert a.eta == b.eta and a.nu == b.nu
    assert math.dist(a.eta[:2], c.eta[:2]) > 0.05


def test_disturbances_are_functions_of_time_not_of_how_often_they_are_asked() -> None:
    env = Environment(seed=3, wind=(6.0, 90.0), waves=(1.0, 5.0, 0.0))
    state = ((5.0, -3.0, 0.4), (4.0, 0.2, 0.05))
    first = [env.tau_env(t, *state) for t in (0.0, 12.5, 99.0)]
    env.tau_env(50.0, *state)
    assert [env.tau_env(t, *state) for t in (0.0, 12.5, 99.0)] == first


def test_current_drifts_a_boat_at_rest_with_the_current() -> None:
    sim = drift(Environment(current=(0.5, 90.0)), 150.0)
    vel_n, vel_e = sim.velocity_ned
    assert vel_n == pytest.approx(0.0, abs=1e-9)
    assert vel_e == pytest.approx(0.5, rel=0.03)
    assert sim.eta[1] > 40.0 and sim.eta[2] == 0.0


def test_a_boat_moving_with_the_water_is_carried_exactly_by_the_current() -> None:
    env = Environment(current=(0.6, 225.0))
    vn, ve = env.current_ned
    assert (vn, ve) == pytest.approx((-0.6 / math.sqrt(2), -0.6 / math.sqrt(2)))
    psi = 0.3
    nu = (vn * math.cos(psi) + ve * math.sin(psi), -vn * math.sin(psi) + ve * math.cos(psi), 0.0)
    sim = drift(env, 10.0, eta=(0.0, 0.0, psi), nu=nu)
    assert sim.nu_r == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert sim.eta[:2] == pytest.approx((10 * vn, 10 * ve), abs=1e-9)


def test_speed_through_the_water_does_not_depend_on_the_current() -> None:
    still = drift(None, 40.0, throttle=40.0)                      # both start at rest in the water
    with_current = drift(Environment(current=(1.0, 0.0)), 40.0, nu=(1.0, 0.0, 0.0), throttle=40.0)
    assert with_current.nu_r == pytest.approx(still.nu_r, abs=1e-9)
    assert with_current.nu[0] == pytest.approx(still.nu[0] + 1.0, abs=1e-9)


def test_wind_pushes_a_drifting_boat_downwind() -> None:
    sim = drift(Environment(seed=1, wind=(10.0, 0.0)), 60.0)      # from the north
    assert sim.eta[0] < -2.0 and abs(sim.eta[1]) < 0.1
    beam = drift(Environment(seed=1, wind=(10.0, 270.0)), 60.0)   # from the west, on the beam
    assert beam.eta[1] > 2.0


def test_no_wind_is_no_force_even_when_the_boat_moves() -> None:
    for env in (Environment(wind=(0.0, 45.0)), Environment()):
        assert env.tau_env(3.0, (0.0, 0.0, 1.0), (8.0, 0.5, 0.1)) == (0.0, 0.0, 0.0)


def test_gusts_have_the_mean_and_spread_asked_for() -> None:
    env = Environment(seed=5, wind=(8.0, 0.0))
    w = np.array([env.wind_speed(t) for t in np.arange(0.0, 4000.0, 0.5)])
    assert w.mean() == pytest.approx(8.0, rel=0.05)
    assert w.std() == pytest.approx(GUST_INTENSITY * 8.0, rel=0.25)
    assert w.min() >= 0.0


def test_waves_have_the_significant_height_asked_for() -> None:
    env = Environment(seed=2, waves=(1.2, 5.0, 0.0))
    z = np.array([env.wave_elevation(t) for t in np.arange(0.0, 3000.0, 0.1)])
    assert 4.0 * z.std() == pytest.approx(1.2, rel=0.05)


@pytest.mark.slow
def test_waves_rock_the_boat_and_drift_it_away_from_where_they_come_from() -> None:
    sim = VesselSim(environment=Environment(seed=4, waves=(1.0, 4.0, 90.0)))
    v = []
    for _ in range(30000):                       # 300 s
        sim.step(0.0, 0.0)
        v.append(sim.nu[1])
    assert np.std(v[3000:]) > 0.1                # beam sea: the hull rides the orbits
    assert sim.eta[1] < -20.0                    # from the east: drifts west


def test_calm_water_waves_and_zero_current_leave_the_boat_as_without_an_environment() -> None:
    calm = drift(Environment(seed=9, waves=(0.0, 5.0, 0.0), current=(0.0, 10.0)), 20.0, throttle=35.0, steering=4.0)
    none = drift(None, 20.0, throttle=35.0, steering=4.0)
    assert calm.eta == pytest.approx(none.eta, abs=1e-12) and calm.nu == pytest.approx(none.nu, abs=1e-12)


@pytest.mark.parametrize("kwargs", [dict(current=(-1.0, 0.0)), dict(wind=(math.nan, 0.0)),
                                    dict(waves=(1.0, 0.0, 0.0)), dict(waves=(1.0, 5.0)),
                                    dict(current="fast")])
def test_bad_sea_states_are_refused_with_a_clear_error(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        Environment(**kwargs)
