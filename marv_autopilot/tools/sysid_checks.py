"""Checks of a fitted model at every speed the boat can reach, beyond the runs that fitted it.
Why, and how strict the check is: docs/sysid.md.
"""

from __future__ import annotations

import numpy as np

from marv_autopilot.core.arming import steady_state_speed
from marv_autopilot.core.model import VesselModel

MIN_SPEED = 0.5
"""m/s: the lowest surge speed checked (below it the hull hardly moves and the Munk terms vanish)."""
SPEED_STEP = 0.1
"""m/s between the checked speeds."""
_DELTA = 1e-4
"""Step (m/s in v, rad/s in r) of the central differences."""


def top_speed(model: VesselModel) -> float:
    """The model's straight-running speed at full throttle (m/s): the top of the speed envelope."""
    return steady_state_speed(model, 100.0)


def sway_yaw_matrix(model: VesselModel, u: float) -> np.ndarray:
    """A of d(v, r)/dt = A (v, r), the sway-yaw dynamics linearised about straight running at u."""
    def force(v: float, r: float) -> np.ndarray:
        _, Y_D, N_D = model.damping(u, v, r)
        _, Y_C, N_C = model.coriolis(u, v, r)
        return -np.array([Y_D + Y_C, N_D + N_C])

    jacobian = np.column_stack([(force(_DELTA, 0.0) - force(-_DELTA, 0.0)) / (2.0 * _DELTA),
                                (force(0.0, _DELTA) - force(0.0, -_DELTA)) / (2.0 * _DELTA)])
    return jacobian / np.array([[model.m_v], [model.I_r]])


def check_speeds(model: VesselModel) -> np.ndarray:
    """The surge speeds checked: ``MIN_SPEED`` to ``top_speed`` every ``SPEED_STEP`` (the top included)."""
    top = max(top_speed(model), MIN_SPEED)
    return np.append(np.arange(MIN_SPEED, top, SPEED_STEP), top)


def unstable_speed(model: VesselModel, speeds: np.ndarray | None = None) -> float | None:
    """The lowest of ``speeds`` (default ``check_speeds``) at which straight running is unstable (an
    eigenvalue of ``sway_yaw_matrix`` with a positive real part: a yaw rate that grows with the
    nozzle centred), or None where it is stable at every one."""
    for u in check_speeds(model) if speeds is None else speeds:
        if np.linalg.eigvals(sway_yaw_matrix(model, float(u))).real.max() > 0.0:
            return float(u)
    return None


def directional_problem(model: VesselModel, base: VesselModel) -> tuple[float, float] | None:
    """(speed, top speed) where ``model`` first runs unstable in sway-yaw and ``base`` does not, on
    ``model``'s speed envelope; None when ``model`` is stable wherever ``base`` is."""
    speeds = check_speeds(model)
    u = unstable_speed(model, speeds)
    if u is None or unstable_speed(base, speeds[speeds <= u]) is not None:
        return None
    return u, float(speeds[-1])


def directional_warning(name: str, model: VesselModel, base: VesselModel) -> str | None:
    """What ``marv sysid`` says of a fit it writes although straight running turns unstable (no
    held-out days to hold it back: ``--acceptance none``), or None when ``directional_problem`` finds nothing."""
    problem = directional_problem(model, base)
    if problem is None:
        return None
    speed, top = problem
    return (f"{name}: straight running unstable in sway and yaw from {speed:.1f} m/s (top speed {top:.1f} m/s): "
            "a day that runs that fast may replay far worse than the starting model "
            "(by default, --acceptance shrink, such laws are held back)")
