"""The simulated hull: the thesis 3-DoF manoeuvring model integrated with fixed-step RK4.

In Fossen's notation, with eta = [N, E, psi] and nu = [u, v, r]:

    M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau(u_tr, Psi, u_r) + tau_env
    eta_dot = R(psi) nu_r + V_c                         (NED, V_c the steady current)

M, C(nu) nu, D(nu) nu and the jet's tau are the model's (``marv_autopilot.core.model``): the hull
only adds them up and integrates (a model without Coriolis terms, the thesis's decoupled hull,
without them). The current enters as Fossen's relative-velocity model: for
an irrotational steady current the water-relative velocity nu_r = nu - nu_c obeys the
current-free equations and the current only adds to the kinematics. The integrator state is
therefore (eta, nu_r); the over-ground nu that an INS sees is derived. The jet inflow is the
water-relative surge u_r.

The state is plain floats: the 3x3 M is diagonal, and numpy's per-call overhead on 3-vectors
would dominate the whole-stack benchmark.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Protocol

from marv_autopilot.core.model import THESIS_MODEL, Vector3, VesselModel

MAX_DT = 0.01
"""Largest step accepted (100 Hz): well inside RK4's stability for the ~0.4 s yaw and ~1.8 s surge
time constants, and the rate the NCU and INS simulations need."""


NO_FORCE: Vector3 = (0.0, 0.0, 0.0)


class Disturbance(Protocol):
    """What the hull needs from an environment (``sitl.environment.Environment`` is one)."""

    current_ned: tuple[float, float]

    @property
    def exerts_forces(self) -> bool:
        """False when ``tau_env`` is zero at all times (a current alone): the hull then skips it."""

    def tau_env(self, t: float, eta: Vector3, nu: Vector3) -> Vector3:
        """Body forces/moment [X, Y, N] from wind and waves at time t."""


class VesselSim:
    """The boat as a steppable system: give it throttle and nozzle angle, it moves by ``dt``.

    ``eta`` = (north, east, psi) in m, m, rad; ``nu`` = (u, v, r) over ground in m/s, m/s, rad/s.
    Steering is the nozzle angle in degrees, positive to port (turns the boat to port).
    Environment forces are evaluated once per step and held over its RK4 stages: their
    bandwidth (wave peaks >= 2 s, gusts) is far below the 100 Hz step.
    """

    def __init__(self, model: VesselModel = THESIS_MODEL, dt: float = MAX_DT,
                 eta: Vector3 = (0.0, 0.0, 0.0), nu: Vector3 = (0.0, 0.0, 0.0),
                 environment: Disturbance | None = None, t: float = 0.0) -> None:
        if not (0.0 < dt <= MAX_DT * (1.0 + 1e-9)):
            raise ValueError(f"dt must be in (0, {MAX_DT}] s (>= 100 Hz), got {dt!r}")
        if model.thrust_model not in ("jet", "linear"):
            raise ValueError(f"unknown thrust_model {model.thrust_model!r} (expected 'jet' or 'linear')")
        if model.x_hump and not model.w_hump > 0.0:
            raise ValueError(f"the planing hump needs a width w_hump > 0 m/s, got {model.w_hump!r}")
        numbers = [getattr(model, f.name) for f in fields(model) if f.name != "thrust_model"]
        if not (model.m_u > 0 and model.m_v > 0 and model.I_r > 0 and all(math.isfinite(x) for x in numbers)):
            raise ValueError("model parameters must be finite, with positive effective masses")
        self.model = model
        self.dt = float(dt)
        self.environment = environment
        m_u, m_v, I_r = model.M
        self._M_inv = (1.0 / m_u, 1.0 / m_v, 1.0 / I_r)   # M is diagonal
        self._vc = (0.0, 0.0) if environment is None else tuple(map(float, environment.current_ned))
        self._drifting = self._vc != (0.0, 0.0)   # False: over-ground and water-relative nu are one
        self._forced = environment is not None and environment.exerts_forces
        self._coriolis = model.coriolis if model.has_coriolis else None   # None: C(nu) nu is zero
        self._t0, self._steps = 0.0, 0
        self.reset(eta, nu, t)

    # --- state ---------------------------------------------------------------------------
    def reset(self, eta: Vector3, nu: Vector3, t: float | None = None) -> None:
        """Place the boat at ``eta`` moving at over-ground ``nu`` (e.g. a logged INS state).

        The clock keeps running unless ``t`` is given.
        """
        values = (*eta, *nu) + (() if t is None else (t,))
        if len(values) != 6 + (t is not None) or not all(math.isfinite(x) for x in values):
            raise ValueError(f"eta and nu must be 3 finite numbers each, got eta={eta!r} nu={nu!r}")
        self._t0 = self.t if t is None else float(t)
        self._steps = 0
        self._north, self._east, self._psi = (float(x) for x in eta)
        uc, vc = self._current_body(self._psi)
        self._ur, self._vr, self._r = float(nu[0]) - uc, float(nu[1]) - vc, float(nu[2])
        self._tau: tuple[Vector3, Vector3] | None = None   # the last step's (tau_0, tau_u): jet and environment

    def _current_body(self, psi: float) -> tuple[float, float]:
        """The current's velocity in body axes at heading psi (none to rotate in still water)."""
        if not self._drifting:
            return (0.0, 0.0)
        cn, ce = self._vc
        c, s = math.cos(psi), math.sin(psi)
        return c * cn + s * ce, -s * cn + c * ce

    @property
    def t(self) -> float:
        """Simulated time, t0 + n dt (counted, not summed, so that it does not drift)."""
        return self._t0 + self._steps * self.dt

    @property
    def eta(self) -> Vector3:
        """(north, east, psi); psi is unwrapped (continuous) so that its integral is exact."""
        return (self._north, self._east, self._psi)

    @property
    def nu_r(self) -> Vector3:
        """Velocity relative to the water (u_r, v_r, r)."""
        return (self._ur, self._vr, self._r)

    @property
    def nu(self) -> Vector3:
        """Over-ground body velocity (u, v, r): what the INS measures."""
        uc, vc = self._current_body(self._psi)
        return (self._ur + uc, self._vr + vc, self._r)

    @property
    def nu_dot(self) -> Vector3:
        """d/dt of the over-ground nu at the end of the last step (body-frame derivative)."""
        uc, vc = self._current_body(self._psi)
        tau = self._tau
        ud, vd, rd = (0.0, 0.0, 0.0) if tau is None else self._rates(self._ur, self._vr, self._r, self._psi, *tau)[:3]
        return (ud + self._r * vc, vd - self._r * uc, rd)

    @property
    def accel_body(self) -> tuple[float, float]:
        """Kinematic acceleration of the CG in body axes (ax, ay): nu_dot + r x nu.

        This is what an accelerometer at the CG reads, minus gravity, in the horizontal plane.
        """
        u, v, r = self.nu
        ud, vd, _ = self.nu_dot
        return (ud - r * v, vd + r * u)

    @property
    def velocity_ned(self) -> tuple[float, float]:
        """Over-ground velocity in NED (vel_n, vel_e)."""
        c, s = math.cos(self._psi), math.sin(self._psi)
        return (c * self._ur - s * self._vr + self._vc[0], s * self._ur + c * self._vr + self._vc[1])

    # --- the equations of motion -----------------------------------------------------------
    def _rates(self, u: float, v: float, r: float, psi: float, tau_0: Vector3,
               tau_u: Vector3) -> tuple[float, float, float, float, float]:
        """(nu_r_dot, N_dot, E_dot) at nu_r = (u, v, r), heading psi and tau = tau_0 + tau_u u:

            nu_r_dot = M^-1 (tau - C(nu_r) nu_r - D(nu_r) nu_r),  [N_dot, E_dot] = R(psi) nu_r + V_c

        (psi_dot is r). One call per RK4 stage, so the kinematics share it.
        """
        X_0, Y_0, N_0 = tau_0
        X_u, Y_u, N_u = tau_u
        X_C, Y_C, N_C = NO_FORCE if self._coriolis is None else self._coriolis(u, v, r)
        X_D, Y_D, N_D = self.model.damping(u, v, r)
        M_inv_u, M_inv_v, M_inv_r = self._M_inv
        V_cn, V_ce = self._vc
        c, s = math.cos(psi), math.sin(psi)
        return ((X_0 + X_u * u - X_D - X_C) * M_inv_u,
                (Y_0 + Y_u * u - Y_D - Y_C) * M_inv_v,
                (N_0 + N_u * u - N_D - N_C) * M_inv_r,
                c * u - s * v + V_cn,
                s * u + c * v + V_ce)

    def step(self, throttle_pct: float, steering_deg: float, reverse_pct: float = 0.0) -> None:
        """Advance by ``dt`` holding the jet input: throttle and reverse lever in % (0-100), nozzle
        angle in deg. The reverse lever counts only for a model with a bucket (``model.reversing``)."""
        if not (math.isfinite(throttle_pct) and math.isfinite(steering_deg) and math.isfinite(reverse_pct)):
            raise ValueError(f"inputs must be finite, got throttle={throttle_pct!r} steering={steering_deg!r} "
                             f"reverse={reverse_pct!r}")
        tau_0, tau_u = self.model.jet(throttle_pct, math.radians(steering_deg), reverse_pct)
        if self._forced:   # wind and waves: a slowly varying force, held over the step
            X_env, Y_env, N_env = self.environment.tau_env(self.t, self.eta, self.nu)
            tau_0 = (tau_0[0] + X_env, tau_0[1] + Y_env, tau_0[2] + N_env)
        # RK4 on (u_r, v_r, r, N, E, psi); psi_dot is the stage's own r
        h = self.dt
        u0, v0, r0, n0, e0, p0 = self._ur, self._vr, self._r, self._north, self._east, self._psi
        k1u, k1v, k1r, k1n, k1e = self._rates(u0, v0, r0, p0, tau_0, tau_u)
        r2 = r0 + 0.5 * h * k1r
        k2u, k2v, k2r, k2n, k2e = self._rates(u0 + 0.5 * h * k1u, v0 + 0.5 * h * k1v, r2, p0 + 0.5 * h * r0,
                                              tau_0, tau_u)
        r3 = r0 + 0.5 * h * k2r
        k3u, k3v, k3r, k3n, k3e = self._rates(u0 + 0.5 * h * k2u, v0 + 0.5 * h * k2v, r3, p0 + 0.5 * h * r2,
                                              tau_0, tau_u)
        r4 = r0 + h * k3r
        k4u, k4v, k4r, k4n, k4e = self._rates(u0 + h * k3u, v0 + h * k3v, r4, p0 + h * r3, tau_0, tau_u)
        w = h / 6.0
        self._ur = u0 + w * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        self._vr = v0 + w * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        self._r = r0 + w * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
        self._north = n0 + w * (k1n + 2.0 * k2n + 2.0 * k3n + k4n)
        self._east = e0 + w * (k1e + 2.0 * k2e + 2.0 * k3e + k4e)
        self._psi = p0 + w * (r0 + 2.0 * r2 + 2.0 * r3 + r4)
        self._tau = (tau_0, tau_u)
        self._steps += 1
