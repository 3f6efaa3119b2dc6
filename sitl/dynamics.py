"""The simulated hull: the thesis 3-DoF manoeuvring model integrated with fixed-step RK4.

    (M_RB + M_A) nu_r_dot + D(nu_r) nu_r = tau(u_tr, Psi, u_r) + tau_env
    eta_dot = R(psi) nu_r + V_c                         (NED, V_c the steady current)

The model is the thesis's decoupled one (no Coriolis), so for an irrotational steady current the
water-relative velocity nu_r = nu - nu_c obeys the current-free equations and the current only
adds to the kinematics (Fossen's relative-velocity current model). The integrator state is therefore (eta, nu_r);
the over-ground nu that an INS sees is derived. The jet inflow is the water-relative surge u_r.

The hot path uses plain floats and ``math``: the 3x3 systems are diagonal, and numpy's per-call
overhead on 3-vectors would dominate the whole-stack benchmark.
"""

from __future__ import annotations

import math
from typing import Callable, Protocol

from marv_autopilot.model import THESIS_MODEL, VesselModel

MAX_DT = 0.01
"""Largest step accepted (100 Hz): well inside RK4's stability for the ~0.4 s yaw and ~1.8 s surge
time constants, and the rate the NCU and INS simulations need."""


class Disturbance(Protocol):
    """What the hull needs from an environment (``sitl.environment.Environment`` is one)."""

    current_ned: tuple[float, float]

    def tau_env(self, t: float, eta: tuple[float, float, float],
                nu: tuple[float, float, float]) -> tuple[float, float, float]:
        """Body forces/moment [X, Y, N] from wind and waves at time t."""


class VesselSim:
    """The boat as a steppable system: give it throttle and nozzle angle, it moves by ``dt``.

    ``eta`` = (north, east, psi) in m, m, rad; ``nu`` = (u, v, r) over ground in m/s, m/s, rad/s.
    Steering is the nozzle angle in degrees, positive to port (turns the boat to port).
    Environment forces are evaluated once per step and held over its RK4 stages: their
    bandwidth (wave peaks >= 2 s, gusts) is far below the 100 Hz step.
    """

    def __init__(self, model: VesselModel = THESIS_MODEL, dt: float = MAX_DT,
                 eta: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 nu: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 environment: Disturbance | None = None, t: float = 0.0) -> None:
        if not (0.0 < dt <= MAX_DT * (1.0 + 1e-9)):
            raise ValueError(f"dt must be in (0, {MAX_DT}] s (>= 100 Hz), got {dt!r}")
        if model.thrust_model not in ("jet", "linear"):
            raise ValueError(f"unknown thrust_model {model.thrust_model!r} (expected 'jet' or 'linear')")
        self.model = model
        self.dt = float(dt)
        self.environment = environment
        m = model
        self._inv_mu = 1.0 / m.m_u
        self._inv_mv = 1.0 / m.m_v
        self._inv_Ir = 1.0 / m.I_r
        self._d = (m.d3, m.d2, m.d1)
        self._y = (m.y1, m.y0)
        self._n = (m.n1, m.n0)
        self._turn = (m.x_rr, m.n_u)
        self._couple = (m.y_ur, m.n_uv)
        if m.x_hump and not m.w_hump > 0.0:
            raise ValueError(f"the planing hump needs a width w_hump > 0 m/s, got {m.w_hump!r}")
        self._hump = (m.x_hump, m.u_hump, 1.0 / m.w_hump if m.x_hump else 0.0)
        self._idle, self._idle_gain = m.throttle_idle_pct, 1.0 - m.throttle_idle_pct / 100.0
        self._linear = m.thrust_model == "linear"
        # jet: F = rho q (v2 - u) k_ft with q = A v2, v2 = sqrt(2 u_rel u_tr / rho)
        self._jet_k = m.rho * math.pi * (m.d_nozzle / 2.0) ** 2 * m.k_ft
        self._v2_per_pct = 2.0 * m.u_rel / m.rho
        self._bias = math.radians(m.steering_bias_deg)
        self._ky = m.k_sway
        self._kn = m.k_yaw * m.l_nozzle
        self._reverse = (m.k_rev, m.k_rev_thr, math.radians(m.steering_bias_rev_deg), m.k_yaw_rev * m.l_nozzle)
        constants = (self._jet_k, self._v2_per_pct, self._bias, self._ky, self._kn, m.F_k, *self._reverse,
                     *self._d, *self._y, *self._n, *self._turn, *self._couple, *self._hump, self._idle)
        if not (m.m_u > 0 and m.m_v > 0 and m.I_r > 0 and all(math.isfinite(c) for c in constants)):
            raise ValueError("model parameters must be finite, with positive effective masses")
        self._vc = (0.0, 0.0) if environment is None else tuple(map(float, environment.current_ned))
        # a calm environment (current only) is not asked for its zero forces every step
        self._forced = environment is not None and getattr(environment, "exerts_forces", True)
        self._t0, self._steps = 0.0, 0
        self._rhs = self._derivatives()
        self.reset(eta, nu, t)

    # --- state ---------------------------------------------------------------------------
    def reset(self, eta: tuple[float, float, float], nu: tuple[float, float, float],
              t: float | None = None) -> None:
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
        self._jet = None   # the last step's jet force coefficients (ax0, ax1, ay0, ay1, an0, an1)

    def _current_body(self, psi: float) -> tuple[float, float]:
        cn, ce = self._vc
        c, s = math.cos(psi), math.sin(psi)
        return c * cn + s * ce, -s * cn + c * ce

    @property
    def t(self) -> float:
        """Simulated time, t0 + n dt (counted, not summed, so that it does not drift)."""
        return self._t0 + self._steps * self.dt

    @property
    def eta(self) -> tuple[float, float, float]:
        """(north, east, psi); psi is unwrapped (continuous) so that its integral is exact."""
        return (self._north, self._east, self._psi)

    @property
    def nu_r(self) -> tuple[float, float, float]:
        """Velocity relative to the water (u_r, v_r, r)."""
        return (self._ur, self._vr, self._r)

    @property
    def nu(self) -> tuple[float, float, float]:
        """Over-ground body velocity (u, v, r): what the INS measures."""
        uc, vc = self._current_body(self._psi)
        return (self._ur + uc, self._vr + vc, self._r)

    @property
    def nu_dot(self) -> tuple[float, float, float]:
        """d/dt of the over-ground nu at the end of the last step (body-frame derivative)."""
        uc, vc = self._current_body(self._psi)
        jet = self._jet
        ud, vd, rd = (0.0, 0.0, 0.0) if jet is None else self._rhs(self._ur, self._vr, self._r, self._psi, *jet)[:3]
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

    # --- the model ------------------------------------------------------------------------
    def _derivatives(self) -> Callable[..., tuple[float, float, float, float, float]]:
        """The right-hand side f(u_r, v_r, r, psi, jet...) -> (u_r, v_r, r, north, east) rates.

        Built once: the model's constants live in its closure (a closure per step cost more than
        the integration's arithmetic); the jet's force, affine in u_r, comes in as arguments.
        """
        d3, d2, d1 = self._d
        y1, y0 = self._y
        n1, n0 = self._n
        x_rr, n_u = self._turn
        y_ur, n_uv = self._couple                           # model.turn_coupling
        x_hump, u_hump, k_hump = self._hump
        exp = math.exp
        imu, imv, imr = self._inv_mu, self._inv_mv, self._inv_Ir
        vcn, vce = self._vc
        cos, sin = math.cos, math.sin

        def f(ur: float, vr: float, r: float, psi: float, ax0: float, ax1: float, ay0: float, ay1: float,
              an0: float, an1: float) -> tuple[float, float, float, float, float]:
            au = abs(ur)
            drag = (d3 * au * au + d2 * au + d1) * ur      # odd in u_r: F_d(|u|) sign(u)
            fade = ur if au < 1.0 else (1.0 if ur > 0.0 else -1.0)
            drag += x_rr * r * r * fade                     # model.turn_drag
            if x_hump:                                      # the planing hump of model.surge_drag
                x = (au - u_hump) * k_hump
                drag += x_hump * exp(-x * x) * fade
            c, s = cos(psi), sin(psi)
            return ((ax0 + ax1 * ur - drag) * imu,
                    (ay0 + ay1 * ur - (y1 * abs(vr) + y0) * vr - y_ur * ur * r) * imv,
                    (an0 + an1 * ur - (n1 * abs(r) + n0 + n_u * au) * r - n_uv * ur * vr) * imr,
                    c * ur - s * vr + vcn,
                    s * ur + c * vr + vce)

        return f

    def step(self, throttle_pct: float, steering_deg: float, reverse_pct: float = 0.0) -> None:
        """Advance by ``dt`` holding the jet input: throttle and reverse lever in % (0-100), nozzle
        angle in deg. The reverse lever counts only for a model with a bucket (``model.reversing``)."""
        if not (math.isfinite(throttle_pct) and math.isfinite(steering_deg) and math.isfinite(reverse_pct)):
            raise ValueError(f"inputs must be finite, got throttle={throttle_pct!r} steering={steering_deg!r} "
                             f"reverse={reverse_pct!r}")
        # the jet's generalised force is affine in u_r per axis: a + b u_r (model.tau)
        k_rev = self._reverse[0]
        if k_rev > 0.0 and reverse_pct > 0.0:
            ax0, ax1, ay0, ay1, an0, an1 = self._astern(reverse_pct, steering_deg)
        else:
            # model.effective_throttle; min(max(throttle, 0), 100) as comparisons, at a tenth of the cost
            throttle = 0.0 if 0.0 > throttle_pct else throttle_pct
            u_tr = self._idle + self._idle_gain * (100.0 if 100.0 < throttle else throttle)
            psi_n = math.radians(steering_deg) - self._bias
            cs, sn = math.cos(psi_n), math.sin(psi_n)
            if self._linear:
                f0, f1 = self.model.F_k * u_tr, 0.0            # F = f0 + f1 u_r
            else:
                v2 = math.sqrt(self._v2_per_pct * u_tr)
                f1 = -self._jet_k * v2
                f0 = -f1 * v2
            ax0, ax1 = cs * f0, cs * f1
            ay0, ay1 = -sn * self._ky * f0, -sn * self._ky * f1
            an0, an1 = -sn * self._kn * f0, -sn * self._kn * f1
        if self._forced:
            xe, ye, ne = self.environment.tau_env(self.t, self.eta, self.nu)
        else:
            xe = ye = ne = 0.0
        ax0, ay0, an0 = ax0 + xe, ay0 + ye, an0 + ne
        f = self._rhs
        h = self.dt
        u0, v0, r0, x0, e0, p0 = self._ur, self._vr, self._r, self._north, self._east, self._psi
        # RK4; psi_dot is the stage's own r
        k1u, k1v, k1r, k1n, k1e = f(u0, v0, r0, p0, ax0, ax1, ay0, ay1, an0, an1)
        hh = 0.5 * h
        r2 = r0 + hh * k1r
        k2u, k2v, k2r, k2n, k2e = f(u0 + hh * k1u, v0 + hh * k1v, r2, p0 + hh * r0, ax0, ax1, ay0, ay1, an0, an1)
        r3 = r0 + hh * k2r
        k3u, k3v, k3r, k3n, k3e = f(u0 + hh * k2u, v0 + hh * k2v, r3, p0 + hh * r2, ax0, ax1, ay0, ay1, an0, an1)
        r4 = r0 + h * k3r
        k4u, k4v, k4r, k4n, k4e = f(u0 + h * k3u, v0 + h * k3v, r4, p0 + h * r3, ax0, ax1, ay0, ay1, an0, an1)
        w = h / 6.0
        self._ur = u0 + w * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        self._vr = v0 + w * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        self._r = r0 + w * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
        self._north = x0 + w * (k1n + 2.0 * k2n + 2.0 * k3n + k4n)
        self._east = e0 + w * (k1e + 2.0 * k2e + 2.0 * k3e + k4e)
        self._psi = p0 + w * (r0 + 2.0 * r2 + 2.0 * r3 + r4)
        self._jet = (ax0, ax1, ay0, ay1, an0, an1)
        self._steps += 1

    def _astern(self, reverse_pct: float, steering_deg: float) -> tuple[float, ...]:
        """The bucket's (a, b) per axis, X = a + b u_r etc. (``model.tau_reverse``)."""
        k_rev, k_thr, bias, kn = self._reverse
        u_tr = self._idle + self._idle_gain * min(k_thr * min(reverse_pct, 100.0), 100.0)
        psi_r = math.radians(steering_deg) - bias
        cs, sn = math.cos(psi_r), math.sin(psi_r)
        if self._linear:
            side = self.model.F_k * u_tr
            return (-k_rev * cs * side, 0.0, -sn * self._ky * side, 0.0, -sn * kn * side, 0.0)
        v2 = math.sqrt(self._v2_per_pct * u_tr)
        flux = self._jet_k * v2
        side = flux * v2
        return (-k_rev * cs * side, -flux, -sn * self._ky * side, 0.0, -sn * kn * side, 0.0)
