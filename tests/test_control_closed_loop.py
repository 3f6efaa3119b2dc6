"""Step responses of the regulators on the simulated hull (sitl.dynamics, the thesis model).

Limits stated here (synthesised LQR, default parameters, calm water):
- surge 5 -> 8 m/s: overshoot < 2 %, within 2 % of the step after 12 s, no steady error;
- heading 0 -> 90 deg at 8 m/s: overshoot < 2 deg, within 2 deg after 9 s;
- the boat's fixed gains: heading overshoot < 8 deg, settled within 12 s;
- a saturating surge step (throttle held at MARV_THR_MAX) overshoots < 3 % with the
  back-calculation anti-windup and clearly more without it.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from marv_autopilot.core.control import Autopilot
from marv_autopilot.core.limits import Limiter
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, NavState
from sitl.dynamics import VesselSim

DT = 0.02


def equilibrium_throttle(u: float) -> float:
    return brentq(lambda x: THESIS_MODEL.thrust(x, u) - THESIS_MODEL.surge_drag(u), 0.01, 100.0)


def step_response(params: ParamStore, u0: float, u_ref: float, psi_ref: float, seconds: float):
    ap, lim = Autopilot(params, THESIS_MODEL), Limiter(params)
    sim = VesselSim(THESIS_MODEL, 0.01, nu=(u0, 0.0, 0.0))

    def nav(t):
        (n, e, psi), (u, v, r) = sim.eta, sim.nu
        return NavState(t, n, e, psi, u, v, r, 57.7, 11.65)

    ap.engage(nav(0.0), ActuatorCommand(equilibrium_throttle(u0), 0.0))
    t, u, psi, thr = [], [], [], []
    for k in range(int(seconds / DT)):
        cmd = lim.apply(ap.update(u_ref, psi_ref, nav(k * DT)), DT)
        ap.applied(cmd)
        sim.step(cmd.throttle_pct, cmd.steering_deg)
        sim.step(cmd.throttle_pct, cmd.steering_deg)
        t.append((k + 1) * DT), u.append(sim.nu[0]), psi.append(sim.eta[2]), thr.append(cmd.throttle_pct)
    return np.array(t), np.array(u), np.array(psi), np.array(thr)


def settling_time(t, y, target, band):
    outside = np.nonzero(np.abs(y - target) > band)[0]
    return 0.0 if outside.size == 0 else t[outside[-1]]


def test_surge_step_5_to_8_m_s_settles_without_overshoot():
    t, u, _, _ = step_response(ParamStore(), 5.0, 8.0, 0.0, 30.0)
    assert (u.max() - 8.0) / 3.0 < 0.02
    assert settling_time(t, u, 8.0, 0.02 * 3.0) < 12.0
    assert u[-1] == pytest.approx(8.0, abs=0.01)


def test_heading_step_90_deg_at_8_m_s_settles_within_limits():
    t, _, psi, _ = step_response(ParamStore(), 8.0, 8.0, math.radians(90), 25.0)
    deg = np.degrees(psi)
    assert deg.max() - 90.0 < 2.0
    assert settling_time(t, deg, 90.0, 2.0) < 9.0
    assert deg[-1] == pytest.approx(90.0, abs=0.1)


def test_heading_step_to_port_turns_the_boat_to_port():
    _, _, psi, _ = step_response(ParamStore(), 8.0, 8.0, math.radians(-45), 15.0)
    assert math.degrees(psi[-1]) == pytest.approx(-45.0, abs=0.5)


def test_the_boats_fixed_gains_track_heading_with_some_overshoot():
    params = ParamStore()
    params.set("MARV_CTRL_GAINS", 1, persist=False)
    t, u, psi, _ = step_response(params, 8.0, 8.0, math.radians(90), 25.0)
    deg = np.degrees(psi)
    assert 0.0 < deg.max() - 90.0 < 8.0
    assert settling_time(t, deg, 90.0, 2.0) < 12.0


def test_saturating_surge_step_overshoot_is_contained_by_anti_windup():
    def overshoot(k_aw):
        params = ParamStore()
        params.set("MARV_THR_MAX", 40.0, persist=False)
        params.set("MARV_KAW_U", k_aw, persist=False)
        params.set("MARV_U_RATE", 10.0, persist=False)   # a sharp step, so that throttle saturates
        t, u, _, thr = step_response(params, 3.0, 5.5, 0.0, 40.0)
        assert thr.max() == pytest.approx(40.0)
        return (u.max() - 5.5) / 2.5
    with_aw, without_aw = overshoot(-3.0), overshoot(0.0)
    assert with_aw < 0.03
    assert without_aw > 0.1
