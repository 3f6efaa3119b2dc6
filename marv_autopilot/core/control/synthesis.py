"""LQR synthesis of the surge and heading regulators from the declared vessel model.

Thesis section 4.1 with python-control: continuous ``lqr`` and, at the loop period, ``c2d``
(zero-order hold) + ``dlqr`` with the same weights. The thesis's printed eq. 4.4 puts the
linear drag X_u*/(m - X_udot) on the integral state (row 2, column 1); that reproduces the
gains left commented out in the boat's code but is not the surge dynamics. The product
synthesises from the PHYSICALLY RIGHT model (drag on the diagonal, acting on u_e), and keeps
the printed variant only so that a test can show where the boat's commented-out gains came from.
"""

from __future__ import annotations

import math

import control
import numpy as np

from marv_autopilot.core.model import VesselModel

# What the boat flew (marv-system.md section 7.1): re-tuned by hand, not from the weights.
BOAT_SURGE_GAINS = (4.798, 16.726)              # [integral, proportional]
BOAT_HEADING_GAINS = (-1.1113, -1.3918, -0.8918)  # [integral, heading error, yaw rate]


def surge_plant(model: VesselModel, as_printed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the integral-augmented surge error dynamics, states [int u_e, u_e] (eq. 4.4)."""
    a = model.X_u_lin / model.m_u
    b = model.F_k / model.m_u
    A = np.array([[0.0, 1.0], [a, 0.0]]) if as_printed else np.array([[0.0, 1.0], [0.0, a]])
    return A, np.array([[0.0], [b]])


def heading_force(model: VesselModel, u_ss: float) -> float:
    """Thrust F_ss that holds surge speed u_ss: the table value scaled with the drag law."""
    u_ss = max(u_ss, 0.5)
    return model.F_ss * model.surge_drag(u_ss) / model.surge_drag(model.u_ss)


def heading_plant(model: VesselModel, u_ss: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the yaw dynamics, states [int psi_e, psi_e, r] (eq. 4.11 with its typos fixed).

    Physically right: N_r*/(I_z - N_rdot k_mr) acts on r (row 3, column 3) and the input term
    has the same inertia; steering positive to port gives negative yaw acceleration.
    """
    F = model.F_ss if u_ss is None else heading_force(model, u_ss)
    a = model.N_r_lin / model.I_r
    b = -model.l_nozzle * F / model.I_r
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, a]])
    return A, np.array([[0.0], [0.0], [b]])


def lqr_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, dt: float | None = None) -> np.ndarray:
    """State-feedback row K (u = -K x): continuous if ``dt`` is None, else ZOH-discretised at dt."""
    if dt is None:
        K, _, _ = control.lqr(A, B, Q, R)
    else:
        n = A.shape[0]
        sysd = control.c2d(control.ss(A, B, np.eye(n), np.zeros((n, 1))), dt, method="zoh")
        K, _, _ = control.dlqr(sysd.A, sysd.B, Q, R)
    K = np.asarray(K, dtype=float).ravel()
    if not np.all(np.isfinite(K)):
        raise ValueError("LQR synthesis gave non-finite gains")
    return K


def surge_gains(model: VesselModel, q: tuple[float, float], r: float, dt: float | None,
                as_printed: bool = False) -> tuple[float, float]:
    """[K_int, K_p] such that throttle = K_int * int(u_ref - u) + K_p * (u_ref - u)."""
    A, B = surge_plant(model, as_printed)
    K = lqr_gains(A, B, np.diag(q), np.array([[r]]), dt)
    return float(K[0]), float(K[1])


def heading_gains(model: VesselModel, q: tuple[float, float, float], r: float, dt: float | None,
                  u_ss: float | None = None) -> tuple[float, float, float]:
    """[K_int, K_psi, K_r] (rad/rad), steering = K_int int(e) + K_psi e - K_r r, e = psi_ref - psi."""
    A, B = heading_plant(model, u_ss)
    K = lqr_gains(A, B, np.diag(q), np.array([[r]]), dt)
    return float(K[0]), float(K[1]), float(K[2])


def holding_throttle(model: VesselModel, u: float) -> float:
    """Throttle (%, 0..100) whose jet thrust balances the model's drag at surge speed u running
    straight: the surge feed-forward. Found by bisection, thrust rising with throttle."""
    steering = math.radians(model.steering_bias_deg)
    drag = model.surge_drag(u)

    def surplus(throttle: float) -> float:
        return model.tau(throttle, steering, u)[0] - drag

    lo, hi = 0.0, 100.0
    if surplus(hi) <= 0.0:
        return hi
    if surplus(lo) >= 0.0:
        return lo
    for _ in range(30):   # 100 % / 2^30: far below a DbW step
        mid = 0.5 * (lo + hi)
        if surplus(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
