"""The vessel model: its parameter set and its force laws, shared by the simulator, the EKF,
the controller synthesis and sysid.

One declared set (thesis chapter 3, tables 3.2-3.7) that a fitted model file replaces
everywhere: ``sitl`` integrates it, the EKF predicts with it, ``control`` linearises it,
``sysid`` fits it. Each force law is written here once. Notation is Fossen's:
M nu_dot + C(nu) nu + D(nu) nu = tau, with M = M_RB + M_A and tau = [X, Y, N].
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from functools import cached_property

from marv_autopilot.core.limits import clamp


Vector3 = tuple[float, float, float]
"""[X, Y, N] or (u, v, r): the plain floats the hot paths use instead of 3-element arrays."""


def jet_tau(jet: tuple[Vector3, Vector3], u: float) -> Vector3:
    """The force tau = tau_0 + tau_u u of a ``VesselModel.jet`` result at surge speed u: the jet
    worked out once for inputs held over several speeds (the fallback EKF's step and Jacobian)."""
    (X_0, Y_0, N_0), (X_u, Y_u, N_u) = jet
    return (X_0 + X_u * u, Y_0 + Y_u * u, N_0 + N_u * u)


@dataclass(frozen=True)
class VesselModel:
    """3-DoF manoeuvring model parameters (SI units; steering angle in rad, throttle in %)."""

    m: float = 480.5            # kg, hull 238 + engine 110 + fuel 52.5 + operator 80
    I_z: float = 248.3          # kg m^2
    # strip theory geometry (added mass, eq. 3.8)
    a: float = 0.35             # m, submerged depth
    b: float = 0.55             # m, half width at the waterline (2b = 1.10 m)
    L: float = 3.35             # m
    rho: float = 1025.0         # kg/m^3
    k_mv: float = 0.0           # added-mass scaling in sway
    k_mr: float = 0.3           # added-mass scaling in yaw
    k_mu: float = 1.0           # added-mass scaling in surge (1 = the thesis's m/20)
    # surge drag F_d = d3 u^3 + d2 u^2 + d1 u (eq. 3.12)
    d3: float = 0.972
    d2: float = -26.2
    d1: float = 285.7
    X_u_lin: float = -146.4     # linear surge resistance for controller design
    # sway / yaw resistance coefficients Y_v = -(y1 |v| + y0), N_r = -(n1 |r| + n0) (table 3.7)
    y1: float = 300.0
    y0: float = 20.0
    n1: float = 1500.0
    n0: float = 130.0
    N_r_lin: float = -850.0     # linear yaw resistance for controller design (table 4.2)
    # turning terms outside the thesis model (0 = the thesis's decoupled model; sysid fits them)
    x_rr: float = 0.0           # N s^2, surge resistance of a turn: X = -x_rr r^2 (forward)
    n_u: float = 0.0            # N s, speed-proportional yaw damping: N = -n_u |u| r
    throttle_idle_pct: float = 0.0  # % of the jet's throttle range the idling engine gives at 0 % command
    # sway-yaw coupling outside the thesis's decoupled model (0 = decoupled; sysid fits them)
    y_ur: float = 0.0           # kg, centripetal sway force Y = -y_ur u r (rigid body: m - X_udot)
    n_uv: float = 0.0           # kg, hull moment N = -n_uv u v of a sideslipping hull (Munk moment > 0)
    # planing hump: extra resistance x_hump exp(-((|u| - u_hump) / w_hump)^2) (0 = the thesis's cubic)
    x_hump: float = 0.0         # N, height of the hump
    u_hump: float = 4.0         # m/s, speed of the hump's peak
    w_hump: float = 1.5         # m/s, half width of the hump
    # water jet (eqs. 3.13-3.17)
    h: float = 0.35             # m, jet submerged depth
    g: float = 9.82             # m/s^2
    d_nozzle: float = 0.08      # m
    u_rel: float = 8224.92      # Pa per % throttle
    k_ft: float = 0.39          # thrust scaling
    F_k: float = 18.7635        # N/%, linear thrust model
    thrust_model: str = "jet"   # "jet" (nonlinear, eq. 3.13) or "linear" (F_k u_tr, eq. 3.18)
    l_nozzle: float = 1.443     # m, nozzle behind the centre of mass
    steering_bias_deg: float = 0.0  # steering angle that runs straight (sysid fits it; real boat ~+2..3 deg)
    k_yaw: float = 1.0          # steering-to-yaw coupling scaling (sysid)
    k_sway: float = 1.0         # steering-to-sway coupling scaling (sysid)
    # reverse bucket (outside the thesis model; sysid fits it from runs with the reverse lever pulled)
    k_rev: float = 0.0          # share of the jet's momentum the lowered bucket turns forward; 0 = no bucket
                                # modelled (the thesis model: the reverse lever is ignored)
    k_rev_thr: float = 0.5      # jet throttle (%) per % of reverse lever (RiDE caps the engine astern)
    k_yaw_rev: float = 1.0      # steering-to-yaw coupling with the bucket down (the sign is the data's)
    steering_bias_rev_deg: float = 0.0  # steering angle that keeps the yaw at zero with the bucket down
    u_ss: float = 10.0          # m/s, design speed for the heading controller
    F_ss: float = 1052.0        # N, thrust at u_ss used by the heading design (table 4.2)

    # --- derived quantities -------------------------------------------------------------
    @property
    def X_udot(self) -> float:
        return -self.k_mu * self.m / 20.0

    @property
    def Y_vdot(self) -> float:
        return -self.L * math.pi * self.rho * self.a**2 / 2.0

    @property
    def N_rdot(self) -> float:
        return -(self.m * self.b**3 / 30.0 + self.L**3 * math.pi * self.rho * self.a**2 / 24.0)

    @property
    def m_u(self) -> float:
        """Effective surge mass m - X_udot."""
        return self.m - self.X_udot

    @property
    def m_v(self) -> float:
        return self.m - self.Y_vdot * self.k_mv

    @property
    def I_r(self) -> float:
        """Effective yaw inertia I_z - N_rdot k_mr."""
        return self.I_z - self.N_rdot * self.k_mr

    @property
    def M(self) -> Vector3:
        """The diagonal of M = M_RB + M_A: the thesis's strip-theory hull has no off-diagonal terms."""
        return (self.m_u, self.m_v, self.I_r)

    # --- force laws ---------------------------------------------------------------------
    def damping(self, u: float, v: float, r: float) -> Vector3:
        """D(nu) nu = [X, Y, N] (N, N, N m): the hull's resistance to moving at nu = (u, v, r).

        Every resistance law of the hull is written here once; ``surge_drag``, ``turn_drag``,
        ``sway_damping`` and ``yaw_damping`` read single terms out of it.

        Surge: the drag F_d(u) = (d3 |u|^2 + d2 |u| + d1) u (eq. 3.12), odd in u so that the model
        stays sane when reversing, plus the planing hump x_hump exp(-((|u| - u_hump) / w_hump)^2):
        a planing hull's resistance peaks before it gets on the plane (MARV holds 3.3 m/s on 30 %
        and 7 m/s on 29-34 % once over it, the same day), which no cubic that also reaches 15 m/s
        at full throttle can show. Turning adds x_rr r^2: a planing jet ski banks and skids through
        a turn and loses far more speed than the thesis's decoupled model allows (at 50 % lever it
        turns at 4.3 m/s where it runs straight at 34 %). The hump and the turn term are faded in
        over the first 1 m/s (the factor min(1, |u|) with the sign of u), so that the drag stays odd
        and smooth through rest and a turn never drives a stopped boat.

        Sway: (y1 |v| + y0) v, with Y_v = -(y1 |v| + y0). Table 3.7's "polynomial of |v| with the
        sign of v" is read as the damping coefficient evaluated at |v| (D(nu) nu, eq. 3.6). The
        other reading, a force (y1|v| + y0) sign(v), misses the published independent replay
        figures (RMS r 2.2 / 4.2 / 11.6 deg/s against 7.7 / 10.5 / 5.7 on accel_coast_1 / _3 /
        heading_test); this one reproduces them, and it also gives the thesis's linear
        N_r* ~ -850 (a fit through the origin on 0-0.6 rad/s gives -805, the other reading -1825).

        Yaw: (n1 |r| + n0 + n_u |u|) r, read as sway. The n_u term is the usual speed-scaled hull
        damping (N_r proportional to U); the logged turns need it: the same yaw moment turns the
        boat slower the faster it goes.
        """
        au = abs(u)
        X = (self.d3 * au * au + self.d2 * au + self.d1) * u
        if self.x_hump or self.x_rr:   # the terms beyond the thesis's cubic, faded in
            fade = clamp(u, -1.0, 1.0)
            if self.x_hump:
                x = (au - self.u_hump) / self.w_hump
                X += self.x_hump * math.exp(-x * x) * fade
            X += self.x_rr * r * r * fade
        return (X, (self.y1 * abs(v) + self.y0) * v, (self.n1 * abs(r) + self.n0 + self.n_u * au) * r)

    def damping_jacobian(self, u: float, v: float, r: float) -> tuple[Vector3, Vector3, Vector3]:
        """The partial derivatives of ``damping`` at nu = (u, v, r), as rows (dX, dY, dN) of
        (d/du, d/dv, d/dr): the same laws differentiated, for the EKF's linearisation.

        Where a law has a kink (|u| = 1 for the fade, and nu = 0 for the absolute values) this
        takes the one-sided derivative of the side that |.| and ``clamp`` pick.
        """
        au = abs(u)
        sign_u = math.copysign(1.0, u)
        X_u = 3.0 * self.d3 * au * au + 2.0 * self.d2 * au + self.d1
        X_r = 0.0
        if self.x_hump or self.x_rr:   # the faded terms: d(term fade) = d(term) fade + term d(fade)
            fade = clamp(u, -1.0, 1.0)
            fade_u = 1.0 if au < 1.0 else 0.0
            if self.x_hump:
                x = (au - self.u_hump) / self.w_hump
                hump = self.x_hump * math.exp(-x * x)
                X_u += hump * (-2.0 * x / self.w_hump * sign_u * fade + fade_u)
            X_u += self.x_rr * r * r * fade_u
            X_r = 2.0 * self.x_rr * r * fade
        Y_v = 2.0 * self.y1 * abs(v) + self.y0
        N_u = self.n_u * sign_u * r
        N_r = 2.0 * self.n1 * abs(r) + self.n0 + self.n_u * au
        return (X_u, 0.0, X_r), (0.0, Y_v, 0.0), (N_u, 0.0, N_r)

    def surge_drag(self, u: float) -> float:
        """Drag force F_d(u) (N) running straight: ``damping``'s X with no sway and no turn."""
        return self.damping(u, 0.0, 0.0)[0]

    def turn_drag(self, u: float, r: float) -> float:
        """Surge resistance (N) that turning at r adds (x_rr r^2 faded in with |u|, see ``damping``);
        exactly 0 for the thesis's decoupled model (x_rr = 0)."""
        return self.damping(u, 0.0, r)[0] - self.damping(u, 0.0, 0.0)[0]

    def sway_damping(self, v: float) -> float:
        """Sway resistance force (N) opposing v: ``damping``'s Y."""
        return self.damping(0.0, v, 0.0)[1]

    def yaw_damping(self, r: float, u: float = 0.0) -> float:
        """Yaw resistance moment (N m) opposing r at surge speed u: ``damping``'s N."""
        return self.damping(u, 0.0, r)[2]

    def coriolis(self, u: float, v: float, r: float) -> Vector3:
        """C(nu) nu = [X, Y, N] (N, N, N m): the centripetal sway force y_ur u r and the Munk moment n_uv u v.

        The thesis drops the Coriolis terms, so its boat turns without sideslip; the logged boat
        slips outward in every turn (v ~ -0.45 u r over 2-9 m/s) and keeps turning for a second
        after the nozzle is centred, which is what the centripetal term m u r (y_ur) and the
        destabilising moment of the sideslipping hull (n_uv, Fossen's Munk moment) give. Surge
        has none: what a turn costs in speed is ``turn_drag``.
        """
        return (0.0, self.y_ur * u * r, self.n_uv * u * v)

    @property
    def has_coriolis(self) -> bool:
        """Whether ``coriolis`` is ever non-zero: the thesis's decoupled hull has no such terms."""
        return bool(self.y_ur or self.n_uv)

    def effective_throttle(self, throttle_pct: float) -> float:
        """The jet's throttle (%) for a DbW command: the idle share plus the rest of the range.

        An idling jet still pushes: with 0 % commanded the logged boat holds 1.5-2 m/s for
        seconds where a thrust-free model stops in two. 0 % idle is the thesis model.
        """
        idle = self.throttle_idle_pct
        return idle + (1.0 - idle / 100.0) * clamp(throttle_pct, 0.0, 100.0)

    def thrust_coefficients(self, u_tr: float) -> tuple[float, float]:
        """(F_0, F_u) of the jet's thrust F_t = F_0 + F_u u at jet throttle u_tr (%) and inflow u.

        The jet (eq. 3.13) leaves the nozzle of area A at v2 = sqrt(2 u_rel u_tr / rho) and takes
        its water in at u: F_t = k_ft rho A v2 (v2 - u), affine in u. The linear model
        (eq. 3.18) is F_k u_tr whatever the speed.
        """
        if self.thrust_model == "linear":
            return self.F_k * u_tr, 0.0
        v2 = math.sqrt(self._jet_speed_sq_per_pct * u_tr)
        F_u = self._intake_per_jet_speed * v2
        return -F_u * v2, F_u

    # the jet's constants, worked out once per model (it is frozen) rather than in every step
    @cached_property
    def _jet_speed_sq_per_pct(self) -> float:
        """v2^2 per % of jet throttle: 2 u_rel / rho."""
        return 2.0 * self.u_rel / self.rho

    @cached_property
    def _intake_per_jet_speed(self) -> float:
        """F_u per m/s of v2: -k_ft rho A, A the nozzle's area."""
        return -self.rho * math.pi * (self.d_nozzle / 2.0) ** 2 * self.k_ft

    @cached_property
    def _steering_bias_rad(self) -> tuple[float, float]:
        """The straight-running nozzle angles (rad), ahead and with the bucket down."""
        return math.radians(self.steering_bias_deg), math.radians(self.steering_bias_rev_deg)

    def thrust(self, throttle_pct: float, u: float) -> float:
        """Jet thrust F_t (N) for throttle u_tr in % at surge speed u (jet inflow v1 = u)."""
        F_0, F_u = self.thrust_coefficients(self.effective_throttle(throttle_pct))
        return F_0 + F_u * u

    def reversing(self, reverse_pct: float) -> bool:
        """Whether the bucket is down: a modelled bucket (k_rev > 0) and the reverse lever pulled."""
        return self.k_rev > 0.0 and reverse_pct > 0.0

    def jet(self, throttle_pct: float, steering_rad: float, reverse_pct: float = 0.0) -> tuple[Vector3, Vector3]:
        """The jet's generalised force [X, Y, N] (eq. 3.19) as (tau_0, tau_u), tau = tau_0 + tau_u u.

        The force is affine in the inflow speed u, so a simulator that holds the inputs over a
        step works the square root and the nozzle's sine and cosine out once, not per stage.
        Steering is positive to port. The nozzle turns the jet by psi_n (the angle less the
        straight-running bias): X = cos(psi_n) F_t, Y = -sin(psi_n) F_t k_sway and the moment of
        the side force at the nozzle N = -sin(psi_n) F_t l_nozzle k_yaw.

        With the bucket down (``reversing``; the forward lever is then ignored, as the RiDE
        system gives the reverse lever priority) the pump runs at ``k_rev_thr`` x the reverse
        lever and the jet leaves at v2 with momentum flux F_0 = k_ft rho A v2^2. The bucket sends
        the share ``k_rev`` of it forward, while the water taken in at u still costs
        k_ft rho A v2 u (F_u), so X = -k_rev cos(psi_r) F_0 + F_u u: a boat running ahead brakes
        harder than one backing up. The nozzle still deflects the jet sideways before the bucket,
        with its own straight-running angle and yaw coupling. The linear thrust model has no
        intake term (F_u = 0): X = -k_rev cos(psi_r) F_k u_tr.
        """
        if self.reversing(reverse_pct):
            u_tr = self.effective_throttle(self.k_rev_thr * clamp(reverse_pct, 0.0, 100.0))
            F_0, F_u = self.thrust_coefficients(u_tr)
            psi_r = steering_rad - self._steering_bias_rad[1]
            c, s = math.cos(psi_r), math.sin(psi_r)
            y, n = -s * self.k_sway, -s * (self.k_yaw_rev * self.l_nozzle)
            return (-self.k_rev * c * F_0, y * F_0, n * F_0), (F_u, 0.0, 0.0)
        F_0, F_u = self.thrust_coefficients(self.effective_throttle(throttle_pct))
        psi_n = steering_rad - self._steering_bias_rad[0]
        c, s = math.cos(psi_n), math.sin(psi_n)
        y, n = -s * self.k_sway, -s * (self.k_yaw * self.l_nozzle)
        return (c * F_0, y * F_0, n * F_0), (c * F_u, y * F_u, n * F_u)

    def tau(self, throttle_pct: float, steering_rad: float, u: float, reverse_pct: float = 0.0) -> Vector3:
        """Generalised force [X, Y, N] (N, N, N m) of the jet at surge speed u (see ``jet``)."""
        return jet_tau(self.jet(throttle_pct, steering_rad, reverse_pct), u)

    # --- files --------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return asdict(self)

    def with_(self, **changes) -> "VesselModel":
        return replace(self, **changes)

    def thrust_scaled(self, scale: float) -> "VesselModel":
        """The same hull with its jet ``scale`` times as strong (k_ft and F_k, forward and astern):
        the day-to-day thrust change the fallback EKF learns as 1 + s_t."""
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(f"thrust scale must be > 0, got {scale!r}")
        return replace(self, k_ft=self.k_ft * scale, F_k=self.F_k * scale)

    @classmethod
    def from_dict(cls, data: dict) -> "VesselModel":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown model parameter(s): {', '.join(unknown)}")
        model = cls(**data)
        if not (isinstance(model.w_hump, (int, float)) and model.w_hump > 0):
            raise ValueError(f"w_hump must be a width > 0 m/s, got {model.w_hump!r}")
        return model


THESIS_MODEL = VesselModel()
