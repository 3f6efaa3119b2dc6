"""The fallback navigation filter: an EKF on filterpy, predicted with the shared vessel model.

State x = [north, east, psi, u, v, r, b_r, s_t, b_v, b_a, k_b, u_m]: pose in local NED about the
reference, body velocity over ground and yaw rate at the centre of mass, the gyro z bias, a
relative correction of the model's jet thrust, the sway drift angle (v = b_v u running
straight ahead), the accelerometer x bias, the sway drift coefficient (v = k_b u r in a steady turn)
and the model's own surge u_m.
These are what make dead reckoning hold: while GNSS is there they soak up what the model and
the IMU get wrong (thrust law, accelerometer zero, the drift angle the logs show), so that when
GNSS goes the prediction keeps the speed and the slip the boat really ran.

Surge has two chains. With an IMU, u follows the accelerometer (kinematics: it carries every
throttle step, turn and climb over the planing hump as the boat ran them, where the model of
throttle alone cannot tell which side of the hump the hull is on); u_m follows the model alone
(thrust scaled by 1 + s_t, drag), and ``update_model_speed`` ties the two loosely (u - u_m = 0,
1-sigma EST_MODEL_U). While GNSS pins u, the accelerometer bias b_a is learnt from the IMU chain
and the thrust scale s_t from the model's: blended into one acceleration they were one sum, and
the split the filter happened to learn (b_a at -0.2..-0.45 m/s^2 on days whose accelerometer
reads within 0.15 of the truth) broke at the first throttle change of an outage. Through an
outage the tie keeps the IMU's speed from wandering off on its bias.

Pure: every call takes the time step or the measurement; nothing here reads a clock.

filterpy's ExtendedKalmanFilter holds the state (x, P, F); the prediction and the gated
update are written out here on it. filterpy's own ``update`` would form S again, invert it with
scipy and deep-copy the measurement on every call (about 60 us), which at four updates per step
was the largest single cost of the whole-stack SITL; the update below is the same update on the
S the gate already formed, with the 2x2 inverse in closed form, and the scalar heading and gyro
updates (every step) work on columns of P without forming H.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.model import VesselModel, jet_tau
from marv_autopilot.core.params import definition
from marv_autopilot.core.types import ActuatorCommand

N, E, PSI, U, V, R, BR, ST, BV, BA, KB, UM = range(12)
DIM_X = 12
GRAVITY = 9.80665
RESET_AFTER = 10  # consecutive rejections of one measurement kind before the filter resets to it
DEAD_RECKONING_S = 1.0  # s without an accepted position or velocity fix: the fallback is dead reckoning
# Where the prediction's Jacobian A can be non-zero (row, column), in the order predict() lists them
_JACOBIAN = ((N, PSI), (N, U), (N, V), (E, PSI), (E, U), (E, V), (PSI, R), (U, U), (U, R), (U, ST), (U, BA), (U, V),
             (V, U), (V, V), (V, R), (V, BV), (V, KB), (R, U), (R, R), (UM, UM), (UM, R), (UM, ST))
_JACOBIAN_FLAT = tuple(i * DIM_X + j for i, j in _JACOBIAN)
_JACOBIAN_EYE = tuple(1.0 if i == j else 0.0 for i, j in _JACOBIAN)
_DIAGONAL = tuple(range(0, DIM_X * DIM_X, DIM_X + 1))   # flat indices of the diagonal


# Each EkfNoise field and the parameter it is; the parameter table holds the units and defaults
NOISE_PARAMS = {
    "q_pos": "EST_Q_POS",          # m/sqrt(s)
    "q_psi": "EST_Q_PSI",          # rad/sqrt(s)
    "q_u": "EST_Q_U",              # m/s/sqrt(s)
    "q_v": "EST_Q_V",              # m/s/sqrt(s)
    "q_r": "EST_Q_R",              # rad/s/sqrt(s)
    "q_br": "EST_Q_BR",            # rad/s/sqrt(s), gyro z bias walk
    "q_thrust": "EST_Q_THRUST",    # relative jet thrust correction walk
    "q_bv": "EST_Q_BV",            # rad/sqrt(s), sway drift angle walk
    "gyro_sigma": "EST_R_GYRO",    # rad/s
    "q_ba": "EST_Q_BA",            # m/s^2/sqrt(s), accelerometer bias walk
    "accel_weight": "EST_ACC_W",   # share of the IMU (vs the thrust/drag model) in the surge prediction
    "gate_sigma": "EST_GATE",      # Mahalanobis distance beyond which a measurement is rejected
    "q_kb": "EST_Q_KB",            # s/rad/sqrt(s), sway drift coefficient walk
    "sway_tc": "EST_SWAY_TC",      # s, time over which sway settles to the drift law
    "kb_prior": "EST_SWAY_K",      # s/rad, drift coefficient before anything is learnt
    "speed_dr": "EST_DR_SPEED",    # m/s, 1-sigma speed error of the model while dead reckoning
    "model_u": "EST_MODEL_U",      # m/s, 1-sigma of the tie between the IMU's surge and the model's
}


@dataclass(frozen=True, slots=True, kw_only=True)
class EkfNoise:
    """Process noise spectral densities (per sqrt(s)) and measurement floors: the EST_* parameters
    named in NOISE_PARAMS, built from a parameter mapping (``from_params``), never by position."""

    q_pos: float
    q_psi: float
    q_u: float
    q_v: float
    q_r: float
    q_br: float
    q_thrust: float
    q_bv: float
    gyro_sigma: float
    q_ba: float
    accel_weight: float
    gate_sigma: float
    q_kb: float
    sway_tc: float
    kb_prior: float
    speed_dr: float
    model_u: float

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> "EkfNoise":
        return cls(**{name: params[param] for name, param in NOISE_PARAMS.items()})

    @classmethod
    def defaults(cls) -> "EkfNoise":
        """The noise the parameter table's defaults give."""
        return cls(**{name: definition(param).default for name, param in NOISE_PARAMS.items()})


@dataclass(slots=True)
class Innovation:
    """What one measurement update saw: normalised distance and whether it was applied."""

    kind: str
    distance: float   # sqrt of the normalised innovation squared
    dim: int
    accepted: bool


class FallbackEkf:
    """Model-predicted EKF; ``predict`` with the commands, ``update_*`` with what was measured."""

    def __init__(self, model: VesselModel, noise: EkfNoise | None = None) -> None:
        self.model = model
        self.noise = noise if noise is not None else EkfNoise.defaults()
        self.kf = ExtendedKalmanFilter(dim_x=DIM_X, dim_z=2)
        self.initialised = False
        self.cmd = ActuatorCommand()
        self._rejected: dict[str, int] = {}
        # F = I + A dt of the prediction's step, refilled in place at the Jacobian's entries (the
        # rest stays I) through a flat view: element stores, where a new array per step and a
        # fancy-indexed assignment cost more than the F P F' product itself
        self._F = np.eye(DIM_X)
        # the measurement matrices, refilled per update where they depend on the state
        self._h_position = np.zeros((2, DIM_X))
        self._h_position[0, N] = self._h_position[1, E] = 1.0
        self._h_velocity = np.zeros((2, DIM_X))
        self._q2: tuple[EkfNoise | None, list[float], list[float]] = (None, [0.0] * DIM_X, [0.0] * DIM_X)
        self._inertia: tuple = (None,)
        self.unaided_s = math.inf  # time since the last accepted position or velocity update

    # --- state ------------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        return self.kf.x[:, 0]

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def initialise(self, north: float, east: float, psi: float, u: float, v: float, r: float,
                   pos_sigma: float = 1.0, psi_sigma: float = 0.02, vel_sigma: float = 0.3,
                   keep_biases: bool = True) -> None:
        """Start (or restart) from a trusted state; biases are kept so a restart keeps what was learnt."""
        learnt = slice(BR, KB + 1)   # the model's surge starts again from the trusted one
        if keep_biases and self.initialised:
            biases = self.x[learnt].copy()
        else:
            biases = np.zeros(KB + 1 - BR)
            biases[KB - BR] = self.noise.kb_prior
        self.kf.x = np.array([[north, east, wrap_pi(psi), u, v, r, *biases, u]]).T
        P = np.diag([pos_sigma**2, pos_sigma**2, psi_sigma**2, vel_sigma**2, vel_sigma**2, 0.05**2,
                     0.01**2, 0.05**2, 0.05**2, 0.1**2, 0.2**2, vel_sigma**2])
        if keep_biases and self.initialised:
            P[learnt, learnt] = self.kf.P[learnt, learnt]
        self.kf.P = P
        self.initialised = True
        self.unaided_s = 0.0

    # --- prediction -------------------------------------------------------------------------
    def predict(self, dt: float, cmd: ActuatorCommand, imu: tuple[float, float] | None = None,
                imu_x: float = 0.0, max_step: float = math.inf,
                imu_y: tuple[float, float, float] | None = None) -> None:
        """Propagate by ``dt`` with the model under ``cmd``, in Euler steps of at most ``max_step``
        (the last one takes what is left; by default one step, for a dt of at most a few 10 ms).
        What the command and the model fix is worked out once for all the steps, and the state
        goes from step to step as plain floats: the same numbers as one call per step.

        Surge and yaw follow the model's own force laws (thrust, drag with its planing hump, turn
        drag, speed-scaled yaw damping), the thrust scaled by the learnt 1 + s_t. Sway follows
        no hull law: it relaxes over ``sway_tc`` to the learnt drift law v = (k_b r + b_v) u, plus
        the jet's side force. The straight-running part b_v is an angle, not a constant sway: the
        logs crab in proportion to the speed (2022-08-30: -0.15 m/s at 1 m/s, -1.2 at 10; a
        constant learnt at 10 m/s then drove a 1-3 m/s stretch of an outage 0.6 m/s sideways,
        18 m in 30 s). Both model sets get sway wrong (the thesis
        model's steady sway misses the logs by 0.6-1 m/s RMS, the fitted one has almost no sway
        damping and no side force, so that the centripetal term -m u r once drove it to 10 m/s);
        the drift law fits every logged segment to 0.25-0.35 m/s with one coefficient.
        Going astern (u < 0) the drift law, a hull's lift running ahead, gives way to the turn about
        the stern, v = l_nozzle r at the reference point: reversing slowly with the bucket down the
        boat swings about its stern (v = 1.5 r fits dev_2022_reverse to 0.43 m/s RMS, the drift law
        0.53 with k_b -1.7), which no law proportional to u gives at u ~ 0; and b_v, k_b are not
        learnt from it (the drift angle the run's straight reversing taught, +0.37, said -0.1 m/s
        through the turn after it, where the boat swayed +0.85).

        ``imu`` = (surge specific force f_x in m/s^2, pitch in rad) from an IMU ``imu_x`` m ahead of
        the CoG. The surge acceleration is then a blend of the model's and the IMU's,
        u_dot = f_x - g sin(theta) + r v + r^2 l_x - b_a, weighted by ``accel_weight``. Without an
        IMU the model has all of the say. The model's own surge u_m always follows the model. The
        Jacobian is the model's own: its resistance laws differentiated (``damping_jacobian``)
        and the jet's tau_u.

        ``imu_y`` = (lateral specific force f_y in m/s^2, roll in rad, yaw acceleration r_dot in
        rad/s^2 over the step), with ``imu``: the sway then takes the IMU's lateral acceleration
        v_dot = f_y + g sin(phi) cos(theta) - r u - r_dot l_x in place of the jet's side force,
        still relaxed over ``sway_tc`` to the drift law. The accelerometer carries the turn's
        entry and exit as the boat ran them, which matters beyond the slip: the surge integrates
        r times every sway error (0.1 m/s at r = 0.5 rad/s is 0.05 m/s^2); the law holds the
        steady part, where the lateral accelerometer alone (its zero within 0.06 m/s^2, the
        roll's error) drifts off. The thesis model's side force pushed the sway the wrong way in
        a turn (nozzle to port, the logs sway to starboard: 0.5-0.6 m/s short through the turn of
        dev_0720_heading_test_auto).
        """
        if not self.initialised or dt <= 0:
            return
        self.cmd = cmd
        kf = self.kf
        x = kf.x[:, 0].tolist()   # plain floats: the same values, without numpy scalar arithmetic
        P = kf.P
        m, noise = self.model, self.noise
        reverse = cmd.reverse_pct
        throttle = 0.0 if reverse > 0 else cmd.throttle_pct     # a model with no bucket: the jet idles
        steering = math.radians(cmd.steering_deg)
        inv_mu, inv_mv, inv_ir = self._inverse_inertia(m)
        jet = m.jet(throttle, steering, reverse)   # the command is held over all the steps
        inv_tc = 1.0 / noise.sway_tc
        stern = m.l_nozzle   # going astern the hull turns about its stern: v = l_nozzle r
        q2 = self._process_noise(reverse > 0)
        F = self._F
        F_flat = _flat(F)
        _, (jet_X_u, jet_Y_u, jet_N_u) = jet   # d tau / du
        while True:
            step = min(dt, max_step)
            psi, u, v, r, st, bv, kb, um = x[PSI], x[U], x[V], x[R], x[ST], x[BV], x[KB], x[UM]
            c, s = math.cos(psi), math.sin(psi)
            X, Y, Nm = jet_tau(jet, u)
            gain = 1.0 + st
            drag, _, damp = m.damping(u, 0.0, r)   # surge drag with the turn's, yaw damping
            (drag_u, _, drag_r), _, (damp_u, _, damp_r) = m.damping_jacobian(u, 0.0, r)
            au = (X * gain - drag) * inv_mu
            # the sway law and its derivatives in u, r, b_v and k_b
            if u < 0.0:
                law, law_u, law_r, law_bv, law_kb = stern * r, 0.0, stern, 0.0, 0.0
            else:
                law, law_u, law_r, law_bv, law_kb = (kb * r + bv) * u, kb * r + bv, kb * u, u, u * r
            av = Y * inv_mv + (law - v) * inv_tc
            ar = (Nm - damp) * inv_ir
            Xm = jet_tau(jet, um)[0]
            drag_m = m.damping(um, 0.0, r)[0]
            (drag_m_u, _, drag_m_r), _, _ = m.damping_jacobian(um, 0.0, r)
            am = (Xm * gain - drag_m) * inv_mu
            # the Jacobian's non-zero entries, in the order of _JACOBIAN (the rest of A is zero)
            a_uu = (jet_X_u * gain - drag_u) * inv_mu
            a_ur = -drag_r * inv_mu
            a_ust = X * inv_mu
            a_uba = a_uv = 0.0
            a_vu = jet_Y_u * inv_mv
            a_vr = 0.0
            if imu is not None:
                w = noise.accel_weight
                f_x, pitch = imu
                au = (1.0 - w) * au + w * (f_x - GRAVITY * math.sin(pitch) + r * v + r * r * imu_x - x[BA])
                a_uu *= 1.0 - w
                a_ust *= 1.0 - w
                a_uba = -w
                a_uv = w * r
                a_ur = (1.0 - w) * a_ur + w * (v + 2.0 * r * imu_x)
                if imu_y is not None:
                    f_y, roll, r_dot = imu_y
                    av = (f_y + GRAVITY * math.sin(roll) * math.cos(pitch) - r * u - r_dot * imu_x
                          + (law - v) * inv_tc)
                    a_vu, a_vr = -r, -u
            jacobian = (-u * s - v * c, c, -s, u * c - v * s, s, c, 1.0, a_uu, a_ur, a_ust, a_uba, a_uv,
                        a_vu + law_u * inv_tc, -inv_tc, a_vr + law_r * inv_tc, law_bv * inv_tc,
                        law_kb * inv_tc, (jet_N_u - damp_u) * inv_ir, -damp_r * inv_ir,
                        (jet_X_u * gain - drag_m_u) * inv_mu, -drag_m_r * inv_mu, Xm * inv_mu)
            # F = I + A dt, entry by entry as numpy would form it (identity element + A_ij dt)
            for k, i, a in zip(_JACOBIAN_FLAT, _JACOBIAN_EYE, jacobian):
                F_flat[k] = i + a * step
            # x + xdot dt (xdot is zero beyond the body rates: the biases only walk)
            x = [x[N] + (u * c - v * s) * step, x[E] + (u * s + v * c) * step, wrap_pi(psi + r * step),
                 u + au * step, v + av * step, r + ar * step, *x[BR:UM], um + am * step]
            P = np.dot(np.dot(F, P), F.T)
            P_flat = _flat(P)   # element by element as an array sum would: P_ii + q2_i dt
            for k, q in zip(_DIAGONAL, q2):
                P_flat[k] += q * step   # + Q, diagonal
            # dead reckoning: the model's speed error is not white but holds for seconds at a time, a
            # constant unknown velocity of 1-sigma speed_dr in NED, whose position variance
            # (speed_dr t)^2 grows by 2 t speed_dr^2 dt (without it the claimed sigma was half the
            # sea-trial drift). Position only: no other state or measurement sees it, so the estimate
            # is the same, only its covariance is honest; and the failsafe acts on that covariance.
            self.unaided_s += step
            if self.unaided_s > DEAD_RECKONING_S:
                grow = 2.0 * (self.unaided_s - DEAD_RECKONING_S) * noise.speed_dr**2 * step
                P_flat[_DIAGONAL[N]] += grow
                P_flat[_DIAGONAL[E]] += grow
            dt -= step
            if not dt > 1e-9:
                break
        kf.F = F.copy()   # the last step's, as an array of its own
        kf.x = np.array(x)[:, None]
        kf.P = P

    def _inverse_inertia(self, m: VesselModel) -> tuple[float, float, float]:
        """1 / (m_u, m_v, I_r) of ``m``: the model's masses are properties summed on every read."""
        cached = self._inertia
        if cached[0] is not m:
            cached = self._inertia = (m, 1.0 / m.m_u, 1.0 / m.m_v, 1.0 / m.I_r)
        return cached[1:]

    def _process_noise(self, reversing: bool) -> list[float]:
        """Squared process noise densities, rebuilt only when the noise settings change."""
        noise, ahead, astern = self._q2
        if noise != self.noise:
            n = noise = self.noise
            ahead = np.array([n.q_pos, n.q_pos, n.q_psi, n.q_u, n.q_v, n.q_r, n.q_br, n.q_thrust, n.q_bv,
                              n.q_ba, n.q_kb, n.q_u]) ** 2
            astern = ahead.copy()
            astern[U] = astern[UM] = (n.q_u * 5.0) ** 2  # the bucket is the least known part of any model (or absent)
            self._q2 = (noise, ahead.tolist(), astern.tolist())
        return astern if reversing else ahead

    # --- measurements -----------------------------------------------------------------------
    def _update(self, kind: str, y: np.ndarray, H: np.ndarray, r2: float,
                gate: bool = True, reset: tuple[int, ...] = ()) -> Innovation:
        """Gated update with the innovation ``y`` (z - h(x)) of two components of variance ``r2``
        each, independent (R = r2 I). A measurement rejected RESET_AFTER times in a row means the
        filter, not the sensor, has gone wrong (after a long outage): the ``reset`` states are then
        given the innovation as variance and the measurement is taken."""
        kf = self.kf
        dot = np.dot   # cheaper than @ on these small arrays
        PHT = dot(kf.P, H.T)
        SI = _inverse(dot(H, PHT), r2)
        if SI is None:
            return Innovation(kind, math.inf, len(y), False)
        d2 = float(dot(dot(y, SI), y))
        dist = math.sqrt(max(d2, 0.0))
        # chi-square-like gate scaled with the dimension: gate_sigma per degree of freedom
        if gate and dist > self.noise.gate_sigma * math.sqrt(len(y)):
            count = self._rejected.get(kind, 0) + 1
            self._rejected[kind] = count
            if not reset or count < RESET_AFTER:
                return Innovation(kind, dist, len(y), False)
            kf.P = kf.P.copy()   # a new P for a changed one, as everywhere here (the navigator relies on it)
            for j in reset:
                kf.P[j, j] += float(np.max(np.abs(y))) ** 2
            PHT = dot(kf.P, H.T)
            SI = _inverse(dot(H, PHT), r2)
            if SI is None:
                return Innovation(kind, dist, len(y), False)
        self._rejected[kind] = 0
        # K = P H' S^-1, x += K y; with this optimal K filterpy's Joseph form (I-KH) P (I-KH)' + K R K'
        # is exactly P - K (P H')', and the symmetrising below keeps the round-off in check
        K = dot(PHT, SI)
        x = kf.x + dot(K, y)[:, None]
        x[PSI, 0] = wrap_pi(float(x[PSI, 0]))
        P = kf.P - dot(K, PHT.T)
        kf.x = x
        kf.P = 0.5 * (P + P.T)
        return Innovation(kind, dist, len(y), True)

    def innovation_position(self, north: float, east: float, sigma: float, lever: tuple[float, float] = (0.0, 0.0),
                            apply: bool = True, gate: bool = True) -> Innovation:
        """Horizontal position of a point at body offset ``lever`` (x fwd, y stbd) from the CoG."""
        north0, east0, psi = self.kf.x[:PSI + 1, 0].tolist()
        c, s = math.cos(psi), math.sin(psi)
        lx, ly = lever
        # y = z - h(x) on floats (the same differences as on arrays, and two arrays fewer)
        y = np.array([north - (north0 + c * lx - s * ly), east - (east0 + s * lx + c * ly)])
        H = self._h_position   # only its heading column changes; _update and _test keep no reference
        H[0, PSI], H[1, PSI] = -s * lx - c * ly, c * lx - s * ly
        if not apply:
            return self._test("position", y, H, sigma**2)
        return self._aided(self._update("position", y, H, sigma**2, gate=gate, reset=(N, E)))

    def innovation_velocity(self, vel_n: float, vel_e: float, sigma: float, lever: tuple[float, float] = (0.0, 0.0),
                            apply: bool = True, gate: bool = True) -> Innovation:
        """NED ground velocity of the point at ``lever`` (rigid body: v_p = v + r x l)."""
        psi, u, v, r = self.kf.x[PSI:R + 1, 0].tolist()
        c, s = math.cos(psi), math.sin(psi)
        lx, ly = lever
        ub, vb = u - r * ly, v + r * lx
        y = np.array([vel_n - (c * ub - s * vb), vel_e - (s * ub + c * vb)])   # z - h(x), as for the position
        H = self._h_velocity   # columns psi, u, v, r change (see innovation_position)
        H[:, PSI:R + 1] = ((-s * ub - c * vb, c, -s, -c * ly - s * lx), (c * ub - s * vb, s, c, -s * ly + c * lx))
        if not apply:
            return self._test("velocity", y, H, sigma**2)
        return self._aided(self._update("velocity", y, H, sigma**2, gate=gate, reset=(U, V)))

    def _aided(self, innovation: Innovation) -> Innovation:
        if innovation.accepted:
            self.unaided_s = 0.0
        return innovation

    def update_heading(self, psi: float, sigma: float) -> Innovation:
        return self._update_sum("heading", wrap_pi(psi - float(self.x[PSI])), (PSI,), sigma**2, reset=PSI)

    def update_gyro(self, r_measured: float) -> Innovation:
        x = self.x
        return self._update_sum("gyro", r_measured - float(x[R] + x[BR]), (R, BR), self.noise.gyro_sigma**2,
                                gate=False)  # the one sensor always there

    def update_model_speed(self) -> Innovation:
        """The tie u - u_m = 0 between the kinematic surge and the model's (see the module
        docstring), once per step in which the IMU drove u. Never gated: it is no sensor."""
        kf = self.kf
        P = kf.P
        PHT = P[:, U] - P[:, UM]
        s = float(PHT[U] - PHT[UM]) + self.noise.model_u**2
        if not (s > 0.0 and math.isfinite(s)):
            return Innovation("model_speed", math.inf, 1, False)
        y = float(kf.x[UM, 0] - kf.x[U, 0])
        K = PHT / s
        x = kf.x + (K * y)[:, None]
        x[PSI, 0] = wrap_pi(float(x[PSI, 0]))
        P = P - K[:, None] * PHT
        kf.x = x
        kf.P = 0.5 * (P + P.T)
        return Innovation("model_speed", abs(y) / math.sqrt(s), 1, True)

    def _update_sum(self, kind: str, y: float, cols: tuple[int, ...], r2: float, gate: bool = True,
                    reset: int | None = None) -> Innovation:
        """``_update`` for a scalar measurement of a sum of states (H a row of ones at ``cols``):
        the same gate and update on columns of P, without forming H. These two run every EKF step."""
        kf = self.kf
        P = kf.P
        PHT, s = _column_sum(P, cols)
        s += r2
        if not (s > 0.0 and math.isfinite(s)):
            return Innovation(kind, math.inf, 1, False)
        dist = abs(y) / math.sqrt(s)
        if gate and dist > self.noise.gate_sigma:
            count = self._rejected.get(kind, 0) + 1
            self._rejected[kind] = count
            if reset is None or count < RESET_AFTER:
                return Innovation(kind, dist, 1, False)
            P = kf.P = P.copy()   # a new P for a changed one (see _update)
            P[reset, reset] += y * y
            PHT, s = _column_sum(P, cols)
            s += r2
        self._rejected[kind] = 0
        K = PHT / s
        x = kf.x + (K * y)[:, None]
        x[PSI, 0] = wrap_pi(float(x[PSI, 0]))
        P = P - K[:, None] * PHT   # np.outer(K, PHT), without its wrapper
        kf.x = x
        kf.P = 0.5 * (P + P.T)
        return Innovation(kind, dist, 1, True)

    def _test(self, kind: str, y: np.ndarray, H: np.ndarray, r2: float) -> Innovation:
        SI = _inverse(np.dot(np.dot(H, self.kf.P), H.T), r2)
        dist = math.inf if SI is None else math.sqrt(max(float(np.dot(np.dot(y, SI), y)), 0.0))
        return Innovation(kind, dist, len(y), False)

    # --- reporting --------------------------------------------------------------------------
    @property
    def pos_sigma(self) -> float:
        """Horizontal 1-sigma (m): root of the larger eigenvalue of the position covariance."""
        return math.sqrt(max(_largest_eigenvalue(self.kf.P, N), 0.0))

    @property
    def psi_sigma(self) -> float:
        return math.sqrt(max(float(self.kf.P[PSI, PSI]), 0.0))

    @property
    def vel_sigma(self) -> float:
        return math.sqrt(max(_largest_eigenvalue(self.kf.P, U), 0.0))

    def thrust_scale(self) -> tuple[float, float]:
        """(1 + s_t, its variance): the factor on the model's jet thrust the filter has learnt
        while GNSS was there, for a controller that adapts its model to it. (1, inf) before the
        filter has started: nothing is known then."""
        if not self.initialised:
            return 1.0, math.inf
        return 1.0 + float(self.kf.x[ST, 0]), float(self.kf.P[ST, ST])


def _flat(a: np.ndarray) -> memoryview:
    """A flat view of the float64 elements of C-contiguous ``a``: storing one there is a plain
    store, where numpy's item assignment costs several times as much."""
    return memoryview(a).cast("B").cast("d")


def _column_sum(P: np.ndarray, cols: tuple[int, ...]) -> tuple[np.ndarray, float]:
    """P H' and H P H' for H a row of ones at ``cols`` (one or two of them): a column of P, or
    the sum of two, added element by element exactly as a sum over the columns would."""
    if len(cols) == 1:
        PHT = P[:, cols[0]]
        return PHT, float(PHT[cols[0]])
    if len(cols) != 2:
        raise ValueError(f"a sum of {len(cols)} states is not a supported measurement")
    PHT = P[:, cols[0]] + P[:, cols[1]]
    return PHT, float(PHT[cols[0]]) + float(PHT[cols[1]])


def _inverse(HPHT: np.ndarray, r2: float) -> np.ndarray | None:
    """Inverse of the 2x2 innovation covariance S = H P H' + r2 I in closed form; None if it is
    singular or not finite (the measurement is then refused, not applied)."""
    a, b, c, d = HPHT.ravel().tolist()
    # + R on floats, element by element as the array sum would (the 0.0 turns a -0.0 into 0.0 there too)
    a, b, c, d = a + r2, b + 0.0, c + 0.0, d + r2
    det = a * d - b * c
    if det == 0.0 or not math.isfinite(det):
        return None
    return np.array([[d / det, -b / det], [-c / det, a / det]])


def _largest_eigenvalue(P: np.ndarray, i: int) -> float:
    """Larger eigenvalue of the symmetric 2x2 block P[i:i+2, i:i+2], in closed form."""
    a, b, d = float(P[i, i]), 0.5 * float(P[i, i + 1] + P[i + 1, i]), float(P[i + 1, i + 1])
    return 0.5 * (a + d) + math.hypot(0.5 * (a - d), b)
