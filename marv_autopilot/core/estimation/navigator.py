"""Navigation state for the vehicle: the INS when it can be trusted, the fallback EKF when not.

Trust is not the solution mode alone. In the real logs the INS kept NAV_POSITION through a
GNSS outage while its velocity drifted away, so the INS is trusted only while: fresh and not
frozen, solution mode >= EST_INS_MODE, heading/velocity/position all flagged valid, aided by
GNSS within EST_AID_TMO, physically plausible, and consistent with the model-predicted EKF
(low-passed normalised position innovation below EST_INNOV_MAX), and no faster than the model
can have made the boat go under the commanded throttle (``trust.SpeedBound``). Distrust is
immediate; trust comes back only after EST_RECOVER_S of consistent data, longer after a relapse
(``trust.TrustLatch``), and nothing faster than that bound is published. At every switch the published state slides from the old source
to the new one over EST_BLEND_S, so guidance sees no jump in position or heading. While the INS
is trusted the fallback steps at SHADOW_HZ at most: it only shadows it then.

Feed it ``handle(log, t)`` for each parsed sbgECom log, ``command(t, cmd)`` for the command sent
to the DbW units, and call ``update(t)`` once per control tick. Pure and clock-driven.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

from marv_autopilot.core.estimation.ekf import EkfNoise, FallbackEkf
from marv_autopilot.core.estimation.geodesy import NedToGeodetic, check_reference, geodetic_to_ned
from marv_autopilot.core.estimation.ins_sample import InsSample, ins_sample, largest_std
from marv_autopilot.core.estimation.trust import (InnovationLowPass, SpeedBound, TrustLatch, distance_to_fix,
                                                  velocity_gap)
from marv_autopilot.core.geo import LocalFrame, wrap_pi
from marv_autopilot.core.installation import MARV_GNSS1_POSITION, MARV_IMU_POSITION
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore, ParamView
from marv_autopilot.core.types import ActuatorCommand, NavSource, NavState
from marv_autopilot.wire import sbgecom as sbg

SHADOW_HZ = 5
"""Fallback EKF step rate (at most) while the INS is trusted. It then only shadows the INS
(fed by it, compared with it), and half the EST_EKF_HZ default is enough; its prediction still runs in
<= 50 ms Euler steps, the screen still tests every INS sample, and it is back at EST_EKF_HZ
from the first step after the INS is distrusted, with the published state sliding over as before."""

EULER_STEP_S = 0.05
"""The fallback's prediction runs in Euler steps of at most this (an EKF step spans up to 200 ms)."""

TOO_FAST = "INS faster than the model allows"

# MAVLink GPS_FIX_TYPE by sbgECom position type (NO_SOLUTION .. FIXED)
_FIX_TYPE = (1, 3, 3, 4, 4, 4, 5, 6, 4, 4, 3)


@dataclass
class EstimatorStatus:
    """What EKF_STATUS_REPORT / SYS_STATUS / GPS_RAW_INT and CAN ekfStatus/insStatus report."""

    source: NavSource = NavSource.NONE
    solution_mode: int = -1          # CAN ekfStatus; -1 before the first EKF_NAV (the OCU shows -1)
    hvp: int = -1                    # CAN insStatus, 0..111
    ins_status_word: int = 0
    ins_trusted: bool = False
    ins_reason: str = "no INS data"  # why the INS is not trusted ("" when it is)
    gnss_aided: bool = False
    ekf_initialised: bool = False
    pos_sigma_m: float = math.inf
    vel_sigma_mps: float = math.inf
    heading_sigma_rad: float = math.inf
    velocity_ratio: float = 0.0      # innovation test ratios, < 1 passes (ArduPilot convention)
    pos_horiz_ratio: float = 0.0
    compass_ratio: float = 0.0
    innovation: float = 0.0          # the low-passed normalised INS innovation
    speed_bound_mps: float = math.inf  # the fastest the model can have made the boat go (with the margin)
    gnss_fix_type: int = 0           # MAVLink GPS_FIX_TYPE
    gnss_num_sv: int = 0
    utc: sbg.UtcTime | None = None
    changed: str | None = None       # STATUSTEXT for a switch made in the last update, else None
    switches: list[tuple[float, str, str]] = field(default_factory=list)  # (t, source, reason)


@dataclass(slots=True)
class _Stamped:
    t: float
    log: object


class Navigator:
    """The estimator selection: ``handle`` logs, ``command`` inputs, ``update(t) -> NavState``."""

    def __init__(self, params: Mapping[str, float], model: VesselModel, ref_lat: float, ref_lon: float,
                 ins_point: tuple[float, float] = MARV_IMU_POSITION,
                 gnss_point: tuple[float, float] = MARV_GNSS1_POSITION,
                 imu_point: tuple[float, float] | None = None) -> None:
        self.params = params
        # some 30 values are read per control tick: from a store, through its live view
        self._p: Mapping[str, float] = params.view() if isinstance(params, ParamStore) else params
        self.model = model
        self.ins_point = ins_point
        self.gnss_point = gnss_point
        # where the accelerometers sit: at the point the INS reports from, unless the INS is set to
        # report elsewhere (the sea-trial logs give the solution at the reference point, 1.13 m aft
        # of the IMU, and the surge specific force then carries r^2 of that lever)
        self.imu_point = ins_point if imu_point is None else imu_point
        self.set_reference(ref_lat, ref_lon)
        self._noise_cache: tuple[int | None, EkfNoise] | None = None   # (the view's version, the noise)
        self.ekf = FallbackEkf(model, self._noise())
        self.status = EstimatorStatus()
        self._events: list[str] = []
        self._t = 0.0
        self._t_ekf: float | None = None
        self._cmd = ActuatorCommand()
        self._nav: _Stamped | None = None
        self._euler: _Stamped | None = None
        self._imu: _Stamped | None = None
        self._hdt: _Stamped | None = None
        self._gps_pos: _Stamped | None = None
        self._gps_vel: _Stamped | None = None
        self._fresh: set[str] = set()      # kinds arrived since the last EKF step
        self._euler_ts_used = -1
        self._nav_ts_changed_t = -math.inf  # last time the EKF_NAV device timestamp advanced
        self._aided_t = -math.inf
        self._latch = TrustLatch()
        self._innov = InnovationLowPass()
        self._bound = SpeedBound(model)
        self._too_fast = False   # the INS was faster than the bound in the event under way
        self._blend: tuple[float, float, float, float] | None = None  # (t0, dn, de, dpsi)
        self._last: NavState | None = None
        self._sigma_t: float | None = None
        self._fix: tuple[float, float, float] | None = None   # this step's raw GNSS fix (north, east, sigma)
        self._gnss_anchored = False   # the fallback's position was last updated by raw GNSS
        self._gyro_step: tuple[float, float] | None = None   # (t, r) of the IMU sample the last EKF step used

    # --- inputs -----------------------------------------------------------------------------
    def set_reference(self, lat: float, lon: float) -> None:
        """New origin of the local NED frame; the published north/east jump with it, by design."""
        check_reference(lat, lon)
        old = getattr(self, "ref", None)
        self.ref = (float(lat), float(lon))
        self._frame = LocalFrame(*self.ref)
        self._to_geodetic = NedToGeodetic(lat, lon)
        ekf = getattr(self, "ekf", None)
        self._screen_basis: tuple = (None, None)   # the EKF state _screen extrapolates (x, P, values)
        if old and ekf is not None and ekf.initialised:
            dn, de = geodetic_to_ned(old[0], old[1], lat, lon)
            ekf.kf.x[0, 0] += dn
            ekf.kf.x[1, 0] += de
            self._last = None
            self._blend = None

    def command(self, t: float, cmd: ActuatorCommand, drives: bool = True) -> None:
        """The throttle/steering sent to the DbW units: the model's input for prediction.
        ``drives``: whether it is what drives the engine (12 V Auto on); while the operator's
        lever does, the speed bound knows nothing and starts again from the INS afterwards."""
        self._cmd = cmd
        self._t = max(self._t, t)
        if not drives:
            self._bound.forget()

    def handle(self, log: object, t: float | None = None) -> None:
        """Take one parsed log; ``t`` is its arrival time (default: the latest time seen)."""
        t = self._t if t is None else t
        self._t = max(self._t, t)
        st = _Stamped(t, log)
        if isinstance(log, sbg.EkfNav):
            if self._nav is None or log.time_us != self._nav.log.time_us:
                self._nav_ts_changed_t = t
            self._nav = st
            if log.status & sbg.EKF_GNSS_AIDING:
                self._aided_t = t
            status = self.status
            if log.status != status.ins_status_word or status.hvp < 0:   # the word rarely changes
                status.solution_mode = sbg.solution_mode(log.status)
                status.hvp = sbg.hvp(log.status)
                status.ins_status_word = log.status
            self._fresh.add("nav")
        elif isinstance(log, sbg.EkfEuler):
            self._euler = st
            self._fresh.add("euler")
        elif isinstance(log, sbg.ImuData):
            self._imu = st
            self._fresh.add("imu")
        elif isinstance(log, sbg.Gps1Hdt):
            self._hdt = st
            self._fresh.add("hdt")
        elif isinstance(log, sbg.Gps1Pos):
            self._gps_pos = st
            self.status.gnss_num_sv = log.num_sv
            self._fresh.add("gps_pos")
        elif isinstance(log, sbg.Gps1Vel):
            self._gps_vel = st
            self._fresh.add("gps_vel")
        elif isinstance(log, sbg.UtcTime):
            self.status.utc = log

    def drain_events(self) -> list[str]:
        """STATUSTEXT lines for every switch since the last call."""
        events, self._events = self._events, []
        return events

    # --- the step ---------------------------------------------------------------------------
    def update(self, t: float) -> NavState | None:
        self._t = max(self._t, t)
        self.status.changed = None
        self.ekf.noise = self._noise()   # live parameter changes apply at the next step
        cmd = self._cmd
        self._bound.step(t, cmd.throttle_pct, cmd.reverse_pct > 0, self._p["EST_BOUND_K"])
        self.status.speed_bound_mps = self._bound.limit(self._p["EST_BOUND_MRG"])
        ins = self._ins_state(t)
        self._screen(t, ins)
        self._step_ekf(t, ins)
        reason = self._ins_reason(t, ins)
        self._select(t, ins, reason)
        if self.status.ins_trusted:
            self._bound.anchor(t, math.hypot(ins.vel_n, ins.vel_e))
        self._report(t)
        out = self._publish(t, ins)
        self._last = out
        return out

    # --- INS as the boat sees it ------------------------------------------------------------
    def _ins_state(self, t: float) -> InsSample | None:
        """The INS solution at the CoG in local NED, or None if there is no usable sample."""
        if self._nav is None or self._euler is None:
            return None
        return ins_sample(self._nav.t, self._nav.log, self._euler.t, self._euler.log, self._frame,
                          self.ins_point, self._gyro_r)

    def _gyro_r(self) -> float:
        if self._imu is not None and math.isfinite(self._imu.log.gyro[2]):
            return float(self._imu.log.gyro[2])
        return float(self.ekf.x[5]) if self.ekf.initialised else 0.0

    def _ins_reason(self, t: float, ins: InsSample | None) -> str:
        """Why the INS is not to be trusted right now ("" if it is)."""
        p = self._p
        if self._nav is None:
            return "no INS data"
        if ins is None:
            return "no INS attitude"
        if not ins.finite:
            return "INS data not finite"
        stale = p["EST_STALE_S"]
        if t - self._nav.t > stale or t - ins.t_euler > stale:
            return "INS data stale"
        if t - self._nav_ts_changed_t > stale:
            return "INS output frozen"
        # handle() keeps the status's mode and HVP those of the latest EKF_NAV (self._nav)
        mode = self.status.solution_mode
        if mode < p["EST_INS_MODE"]:
            return f"INS solution mode {mode}"
        hvp = self.status.hvp
        if hvp != 111 or not ins.heading_valid:
            return f"INS HVP {hvp}"
        if t - self._aided_t > p["EST_AID_TMO"]:
            return "INS without GNSS aiding"
        speed = math.hypot(ins.vel_n, ins.vel_e)
        if speed > p["EST_SPEED_MAX"]:
            return "INS speed implausible"
        if speed > self.status.speed_bound_mps:
            return TOO_FAST
        if self._innov.value > p["EST_INNOV_MAX"]:
            return "INS innovation check failed"
        return ""

    # --- fallback EKF -----------------------------------------------------------------------
    def _noise(self) -> EkfNoise:
        """The EKF's noise from the parameters: built again after a change (from a plain mapping,
        which cannot tell of one, at every step)."""
        version = self._p.version if isinstance(self._p, ParamView) else None
        cached = self._noise_cache
        if cached is None or version is None or cached[0] != version:
            cached = self._noise_cache = (version, EkfNoise.from_params(self._p))
        return cached[1]

    def _step_ekf(self, t: float, ins: InsSample | None) -> None:
        p = self._p
        ekf = self.ekf
        if not ekf.initialised:
            if ins and ins.finite and "nav" in self._fresh and self._ins_reason(t, ins) == "":
                ekf.initialise(ins.north, ins.east, ins.psi, ins.u, ins.v, ins.r,
                               pos_sigma=max(ins.pos_std, p["EST_R_POS_MIN"]),
                               psi_sigma=max(ins.yaw_std, math.radians(p["EST_R_HDG_MIN"])))
                self._t_ekf = t
                self._fresh.clear()
            return
        hz = p["EST_EKF_HZ"]
        if self.status.ins_trusted:
            hz = min(hz, SHADOW_HZ)
        period = 1.0 / hz
        if t - self._t_ekf < period - 1e-9:
            return
        dt = t - self._t_ekf
        imu = imu_y = None
        if (p["EST_USE_ACCEL"] and self._imu is not None and self._euler is not None
                and t - self._imu.t <= p["EST_STALE_S"] and math.isfinite(self._imu.log.accel[0])
                and math.isfinite(self._euler.log.pitch)):
            imu = (float(self._imu.log.accel[0]), float(self._euler.log.pitch))
            imu_y = self._lateral(self._imu, self._euler.log.roll)
        ekf.predict(dt, self._cmd, imu, self.imu_point[0], max_step=EULER_STEP_S, imu_y=imu_y)
        if imu is not None:
            ekf.update_model_speed()
        self._t_ekf = t
        fresh, self._fresh = self._fresh, set()

        if "imu" in fresh and math.isfinite(self._imu.log.gyro[2]):
            ekf.update_gyro(self._imu.log.gyro[2])
        hdg_min = math.radians(p["EST_R_HDG_MIN"])
        compass = None
        euler_new = "euler" in fresh and self._euler.log.time_us != self._euler_ts_used
        if ins and ins.finite and ins.heading_valid and euler_new:
            self._euler_ts_used = self._euler.log.time_us  # a frozen INS repeats its stamp
            compass = ekf.update_heading(ins.psi, max(ins.yaw_std, hdg_min))
        elif "hdt" in fresh and self._hdt.log.valid and math.isfinite(self._hdt.log.heading_deg):
            h = self._hdt.log
            compass = ekf.update_heading(wrap_pi(math.radians(h.heading_deg)), max(math.radians(largest_std(h.heading_acc_deg)), hdg_min))
        if compass:
            self.status.compass_ratio = compass.distance / (ekf.noise.gate_sigma)

        raw_gnss = bool(p["EST_USE_GNSS"]) and ("gps_pos" in fresh or "gps_vel" in fresh)
        pos_i = vel_i = None
        self._fix = None
        if raw_gnss:
            pos_i, vel_i = self._update_from_gnss(t, fresh)
        if ins and ins.finite and "nav" in fresh:
            # the INS feeds the fallback only while trusted and no raw GNSS is there; otherwise it
            # is only compared with it (that comparison is the innovation check)
            feed = self.status.ins_trusted and not raw_gnss
            lag = t - ins.t
            if feed and self._gnss_anchored:   # the INS takes over from raw GNSS: start the
                # fallback's position from it, since the offset so far is the fallback's own lag
                ekf.kf.x[0, 0], ekf.kf.x[1, 0] = ins.north + ins.vel_n * lag, ins.east + ins.vel_e * lag
            self._gnss_anchored = raw_gnss or (self._gnss_anchored and not feed)
            # a trusted INS is the fallback's reference, not an outlier to gate against the model:
            # gated, the 1.5 m/s leeway of 12 m/s wind was refused until the position ran off
            gate = self._innov.value > p["EST_INNOV_MAX"]   # unless the screen has just found it wild
            pi = ekf.innovation_position(ins.n_point + ins.vel_n * lag, ins.e_point + ins.vel_e * lag,
                                         max(ins.pos_std, p["EST_R_POS_MIN"]), self.ins_point, apply=feed, gate=gate)
            vi = ekf.innovation_velocity(ins.vel_n, ins.vel_e, max(ins.vel_std, p["EST_R_VEL_MIN"]),
                                         self.ins_point, apply=feed, gate=gate)
            # The evidence: a raw GNSS fix, where there is one, against the INS directly; else the
            # fallback, fed by the INS until now or dead reckoning with its honest (growing)
            # covariance: an INS back from an event must agree with it, not merely go quiet (the
            # evidence fading to nothing had SITL waves flap every 3 s). Position only: the velocity innovation against the fallback is
            # the model's error over one step, not the INS's (every false alarm on the sea-trial
            # logs and in SITL waves was one, and the fallback's own lag at 15 m/s the rest); a
            # velocity that runs away is the speed bound's, and moves the position off the GNSS's.
            if self._fix is not None:
                d = distance_to_fix(ins, lag, self._fix, self.gnss_point, max(ins.pos_std, p["EST_R_POS_MIN"]))
            elif self._gnss_anchored and not feed and t - self._gps_pos.t <= p["EST_AID_TMO"]:
                d = None   # between two fixes: the last one's verdict stands
            else:
                d = pi.distance / math.sqrt(2)
            if d is not None:
                self._innov.add(t, d, 3.0 * p["EST_GATE"], p["EST_INNOV_TC"])
            if feed:
                pos_i, vel_i = pi, vi
        if pos_i:
            self.status.pos_horiz_ratio = pos_i.distance / (ekf.noise.gate_sigma * math.sqrt(2))
        if vel_i:
            self.status.velocity_ratio = vel_i.distance / (ekf.noise.gate_sigma * math.sqrt(2))

    def _lateral(self, imu: _Stamped, roll: float) -> tuple[float, float, float] | None:
        """(f_y, roll, r_dot) for the fallback's sway, r_dot the gyro's change since the sample
        the last EKF step used (the mean over the step); None without a finite lateral axis."""
        f_y, r = float(imu.log.accel[1]), float(imu.log.gyro[2])
        if not (math.isfinite(f_y) and math.isfinite(roll) and math.isfinite(r)):
            return None
        last = self._gyro_step
        if last is None or imu.t > last[0]:
            self._gyro_step = (imu.t, r)
        if last is None or imu.t <= last[0]:
            return f_y, float(roll), 0.0
        return f_y, float(roll), (r - last[1]) / (imu.t - last[0])

    def _update_from_gnss(self, t: float, fresh: set[str]):
        p, ekf = self._p, self.ekf
        pos_i = vel_i = None
        vel = self._gps_vel.log if self._gps_vel else None
        if "gps_pos" in fresh and self._gps_pos.log.valid:
            g: sbg.Gps1Pos = self._gps_pos.log
            if all(math.isfinite(x) for x in (g.lat, g.lon)) and abs(g.lat) <= 90 and abs(g.lon) <= 180:
                n, e = self._frame.to_ned(g.lat, g.lon)
                lag = t - self._gps_pos.t
                if vel is not None and vel.valid:
                    n, e = n + vel.velocity[0] * lag, e + vel.velocity[1] * lag
                sigma = max(largest_std(*g.position_acc[:2]), p["EST_R_POS_MIN"])
                pos_i = ekf.innovation_position(n, e, sigma, self.gnss_point)
                self._fix = (n, e, sigma)   # the antenna at t: what the INS is judged against
                self.status.gnss_fix_type = _FIX_TYPE[min(g.position_type, len(_FIX_TYPE) - 1)]
        if "gps_vel" in fresh and vel is not None and vel.valid and all(math.isfinite(x) for x in vel.velocity[:2]):
            vel_i = ekf.innovation_velocity(vel.velocity[0], vel.velocity[1],
                                            max(largest_std(*vel.velocity_acc[:2]), p["EST_R_VEL_MIN"]),
                                            self.gnss_point)
        return pos_i, vel_i

    def _screen(self, t: float, ins: InsSample | None) -> None:
        """Every INS sample, not only at EKF steps: a jump far outside the fallback's covariance
        is caught before it is published (a cheap scalar test on the extrapolated fallback)."""
        ekf = self.ekf
        if not (ekf.initialised and ins and ins.finite and "nav" in self._fresh and self.status.ins_trusted):
            return
        kf = ekf.kf
        cached = self._screen_basis
        if cached[0] is not kf.x or cached[1] is not kf.P:   # the EKF has stepped (it replaces x and P)
            x = kf.x[:6, 0].tolist()
            c, s = math.cos(x[2]), math.sin(x[2])
            cached = self._screen_basis = (kf.x, kf.P, x[0], x[1], c * x[3] - s * x[4], s * x[3] + c * x[4],
                                           float(kf.P[0, 0] + kf.P[1, 1]))
        _, _, north, east, vn, ve, pos_var = cached
        dt = t - self._t_ekf
        lag = t - ins.t
        dn = ins.north + ins.vel_n * lag - (north + vn * dt)
        de = ins.east + ins.vel_e * lag - (east + ve * dt)
        sigma2 = pos_var + 2.0 * max(ins.pos_std, self._p["EST_R_POS_MIN"]) ** 2
        wild = 3.0 * self._p["EST_GATE"]
        if math.hypot(dn, de) / math.sqrt(sigma2) >= wild:
            self._innov.trip(t, wild)

    # --- selection --------------------------------------------------------------------------
    def _select(self, t: float, ins: InsSample | None, reason: str) -> None:
        st, p = self.status, self._p
        prev_source = st.source
        consistent = self._innov.value <= p["EST_INNOV_OK"]
        if reason == TOO_FAST:
            self._too_fast = True
        elif self._too_fast and consistent and not reason:
            # faster than the boat can go, the INS had a velocity error no flag shows: it is
            # consistent again only once its velocity agrees with the fallback's (model or GNSS)
            consistent = (self.ekf.initialised
                          and velocity_gap(ins, *self.fallback_state(t)[2:5]) <= p["EST_BOUND_MRG"])
        if self._latch.step(t, reason, consistent, p["EST_RECOVER_S"], first=st.source == NavSource.NONE):
            self._too_fast = False
            if self.ekf.initialised:  # restart the fallback from the INS it will shadow
                self.ekf.initialise(ins.north, ins.east, ins.psi, ins.u, ins.v, ins.r,
                                    pos_sigma=max(ins.pos_std, p["EST_R_POS_MIN"]),
                                    psi_sigma=max(ins.yaw_std, math.radians(p["EST_R_HDG_MIN"])))
                self._innov.reset()
        st.ins_trusted = self._latch.trusted
        st.ins_reason = reason
        if st.ins_trusted:
            source = NavSource.INS
        elif self.ekf.initialised:
            source = NavSource.EKF
        else:
            source = NavSource.NONE
        if source != prev_source:
            st.source = source
            why = "INS trusted" if source == NavSource.INS else reason
            text = f"Nav: {source.name} ({why})" if source != NavSource.NONE else f"Nav: lost ({why})"
            st.changed = text[:50]
            st.switches.append((t, source.name, why))
            self._events.append(st.changed)
            self._start_blend(t, source, ins)

    def _start_blend(self, t: float, source: NavSource, ins: InsSample | None) -> None:
        last = self._last
        if last is None or source == NavSource.NONE or self._p["EST_BLEND_S"] <= 0:
            self._blend = None
            return
        n, e, psi = self._raw(source, ins)
        self._blend = (t, last.north - n, last.east - e, wrap_pi(last.psi - psi))

    def _raw(self, source: NavSource, ins: InsSample | None) -> tuple[float, float, float]:
        if source == NavSource.INS:
            return ins.north, ins.east, ins.psi
        n, e, psi, _, _, _ = self.fallback_state(self._t)
        return n, e, psi

    def fallback_state(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The fallback's (north, east, psi, u, v, r) carried from its last step to ``t``: the
        EKF steps at EST_EKF_HZ, the published state must move at the caller's rate."""
        n, e, psi, u, v, r = self.ekf.x[:6].tolist()
        dt = t - self._t_ekf if self._t_ekf is not None else 0.0
        c, s = math.cos(psi), math.sin(psi)
        return n + (c * u - s * v) * dt, e + (s * u + c * v) * dt, wrap_pi(psi + r * dt), u, v, r

    def _report(self, t: float) -> None:
        st, ekf = self.status, self.ekf
        st.ekf_initialised = ekf.initialised
        st.innovation = self._innov.value
        timeout = self._p["EST_AID_TMO"]
        ins_aided = t - self._aided_t <= timeout
        raw_fix = self._gps_pos is not None and t - self._gps_pos.t <= timeout
        st.gnss_aided = ins_aided or raw_fix
        if not raw_fix:
            st.gnss_fix_type = 3 if (self._nav and ins_aided) else (1 if self._nav else 0)
        if ekf.initialised and self._t_ekf != self._sigma_t:  # eigenvalues only when the EKF moved
            self._sigma_t = self._t_ekf
            st.pos_sigma_m, st.vel_sigma_mps, st.heading_sigma_rad = ekf.pos_sigma, ekf.vel_sigma, ekf.psi_sigma

    # --- output -----------------------------------------------------------------------------
    def _publish(self, t: float, ins: InsSample | None) -> NavState | None:
        st = self.status
        p = self._p
        if st.source == NavSource.NONE:
            return None
        if st.source == NavSource.INS:
            n, e, psi, u, v, r = ins.north, ins.east, ins.psi, ins.u, ins.v, ins.r
            c, s = math.cos(psi), math.sin(psi)
            vel_n, vel_e = c * u - s * v, s * u + c * v
            pos_sigma = max(ins.pos_std, p["EST_R_POS_MIN"])
            hdg_sigma = max(ins.yaw_std, math.radians(p["EST_R_HDG_MIN"]))
            trusted = True
        else:
            n, e, psi, u, v, r = self.fallback_state(t)
            c, s = math.cos(psi), math.sin(psi)
            vel_n, vel_e = c * u - s * v, s * u + c * v
            pos_sigma, hdg_sigma = st.pos_sigma_m, st.heading_sigma_rad
            trusted = pos_sigma <= p["EST_EKF_POS_MAX"]
        if self._blend is not None:
            t0, dn, de, dpsi = self._blend
            k = 1.0 - (t - t0) / p["EST_BLEND_S"]
            if k <= 0:
                self._blend = None
            else:
                n, e, psi = n + k * dn, e + k * de, wrap_pi(psi + k * dpsi)
        over = math.hypot(u, v) / st.speed_bound_mps
        if over > 1.0:   # never faster than the boat can go: the fallback shadowed the INS until now
            u, v, vel_n, vel_e = u / over, v / over, vel_n / over, vel_e / over
        lat, lon = self._to_geodetic(n, e)   # floats: n and e are, and so is NedToGeodetic's anchor
        return NavState(t=t, north=n, east=e, psi=psi, u=u, v=v, r=r, lat=lat, lon=lon, vel_n=vel_n, vel_e=vel_e,
                        source=st.source, trusted=trusted, pos_sigma_m=pos_sigma, heading_sigma_rad=hdg_sigma)
