"""Score the navigator on a logged sea-trial segment, with an optional masked GNSS outage.

The logged INS solution is ground truth. Outside the masked window its position and velocity
stand in for raw GNSS fixes (GPS1_POS/GPS1_VEL at ``gnss_hz``) and its EKF_NAV goes to the
navigator with the logged flags, as the boat would see it. Inside the window no position or
velocity arrives at all: only EKF_EULER heading, the IMU and the commands, so the fallback runs on
heading, model and commands alone. Pure: takes a loaded Segment, returns numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from marv_autopilot.core.estimation.navigator import Navigator
from marv_autopilot.core.installation import MARV_IMU_POSITION
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.types import ActuatorCommand, NavSource
from marv_autopilot.files.segments import REVERSE_DEADBAND_PCT, Segment
from marv_autopilot.wire import sbgecom as sbg


THROTTLE_HOLD_S = 1.0
"""The logged throttle is held over gaps up to this; past it the command that drove the engine is
unknown (the 2021-07/09 bags do not log the operator's lever) and the navigator is told so."""


@dataclass(frozen=True)
class Outage:
    start: float
    duration: float

    @classmethod
    def parse(cls, text: str) -> "Outage":
        """``START:DURATION`` in seconds, e.g. ``40:30``."""
        try:
            start_s, dur_s = text.split(":")
            start, duration = float(start_s), float(dur_s)
        except ValueError:
            raise ValueError(f"outage {text!r}: expected START:DURATION in seconds, e.g. 40:30") from None
        if not (math.isfinite(start) and math.isfinite(duration)) or start < 0 or duration <= 0:
            raise ValueError(f"outage {text!r}: start must be >= 0 and duration > 0")
        return cls(start, duration)

    @property
    def end(self) -> float:
        return self.start + self.duration


def _status_word(mode: float, hvp: float, pos_used: float, vel_used: float) -> int:
    """The EKF solution status word the logged flags stand for."""
    if not math.isfinite(mode):
        return 0
    word = int(mode) & sbg.EKF_MODE_MASK
    if math.isfinite(hvp):
        h = int(hvp)
        word |= sbg.EKF_ATTITUDE_VALID if mode >= 1 else 0
        word |= sbg.EKF_HEADING_VALID if h // 100 else 0
        word |= sbg.EKF_VELOCITY_VALID if (h // 10) % 10 else 0
        word |= sbg.EKF_POSITION_VALID if h % 10 else 0
    word |= sbg.EKF_GPS1_POS_USED if pos_used == 1 else 0
    word |= sbg.EKF_GPS1_VEL_USED if vel_used == 1 else 0
    return word


def _col(seg: Segment, name: str) -> np.ndarray:
    return seg[name] if name in seg else np.full(len(seg.t), np.nan)


def run_segment(seg: Segment, params, model: VesselModel, outage: Outage | None = None,
                gnss_hz: float = 5.0) -> dict:
    """Replay ``seg`` through a Navigator and compare with the logged INS solution."""
    frame = seg.meta.get("local_frame", {})
    lat = _col(seg, "lat")
    lon = _col(seg, "lon")
    finite = np.isfinite(lat) & np.isfinite(lon)
    if not finite.any():
        raise ValueError(f"{seg.name}: no INS position in the segment")
    ref = (frame.get("origin_lat", float(lat[finite][0])), frame.get("origin_lon", float(lon[finite][0])))
    if outage is not None and outage.start >= seg.duration_s:
        raise ValueError(f"{seg.name}: outage starts at {outage.start:g} s, after the segment ends "
                         f"({seg.duration_s:.1f} s)")
    # the logged solution is at the reference point (its velocity and the IMU's specific force agree
    # only with the IMU's 1.13 m lever arm ahead of it); the fixes stood in from it are there too
    nav = Navigator(params, model, ref[0], ref[1], ins_point=(0.0, 0.0), gnss_point=(0.0, 0.0),
                    imu_point=MARV_IMU_POSITION)
    t = seg.t
    tn, te, _ = pymap3d.geodetic2ned(lat, lon, 0.0, ref[0], ref[1], 0.0)
    yaw, r, ax, ay = _col(seg, "yaw"), _col(seg, "r"), _col(seg, "ax"), _col(seg, "ay")
    vn, ve = _col(seg, "vel_n"), _col(seg, "vel_e")
    van, vae, yacc = _col(seg, "vel_acc_n"), _col(seg, "vel_acc_e"), _col(seg, "yaw_acc")
    roll, pitch = _col(seg, "roll"), _col(seg, "pitch")
    mode, hvp = _col(seg, "ekf_solution_mode"), _col(seg, "hvp_status")
    pos_used, vel_used = _col(seg, "gps1_pos_used"), _col(seg, "gps1_vel_used")
    thr, rev, steer = _col(seg, "throttle_cmd"), _col(seg, "reverse_lever"), _col(seg, "steering_angle")

    out = {k: np.full(len(t), np.nan)
           for k in ("n", "e", "psi", "u", "v", "sog", "sigma", "bound", "ekf_n", "ekf_e", "ekf_psi")}
    next_gnss = 0.0
    last_cmd = ActuatorCommand()
    thr_t = -math.inf
    for i, ti in enumerate(t):
        ti = float(ti)
        masked = outage is not None and outage.start <= ti < outage.end
        us = int(round(ti * 1e6)) & 0xFFFFFFFF
        last_cmd = ActuatorCommand(
            throttle_pct=float(thr[i]) if math.isfinite(thr[i]) else last_cmd.throttle_pct,
            steering_deg=float(steer[i]) if math.isfinite(steer[i]) else last_cmd.steering_deg,
            reverse_pct=float(rev[i]) if math.isfinite(rev[i]) and rev[i] > REVERSE_DEADBAND_PCT else 0.0)
        if math.isfinite(thr[i]):
            thr_t = ti
        # a throttle gap this short is the log's (held), a longer one the operator's lever unlogged
        nav.command(ti, last_cmd, drives=ti - thr_t <= THROTTLE_HOLD_S)
        status = _status_word(mode[i], hvp[i], pos_used[i], vel_used[i])
        if math.isfinite(r[i]):
            nav.handle(sbg.ImuData(us, 0x03FF, (float(ax[i]), float(ay[i]), -9.81), (0.0, 0.0, float(r[i])), 20.0,
                                   (float(ax[i]), float(ay[i]), -9.81), (0.0, 0.0, float(r[i]))), ti)
        if math.isfinite(yaw[i]):
            nav.handle(sbg.EkfEuler(us, float(np.nan_to_num(roll[i])), float(np.nan_to_num(pitch[i])), float(yaw[i]),
                                    0.01, 0.01, float(yacc[i]) if math.isfinite(yacc[i]) else 0.01, status), ti)
        if not masked and finite[i] and math.isfinite(vn[i]):
            nav.handle(sbg.EkfNav(us, (float(vn[i]), float(ve[i]), 0.0),
                                  (float(np.nan_to_num(van[i], nan=0.1)), float(np.nan_to_num(vae[i], nan=0.1)), 0.1),
                                  float(lat[i]), float(lon[i]), 0.0, 0.0, (0.0, 0.0, 0.0), status), ti)
            if ti >= next_gnss and (status & sbg.EKF_GPS1_POS_USED):
                next_gnss = ti + 1.0 / gnss_hz
                tow = int(ti * 1000) % (7 * 86400 * 1000)
                nav.handle(sbg.Gps1Pos(us, 2 << 6, tow, float(lat[i]), float(lon[i]), 0.0, 0.0, (0.5, 0.5, 1.0), 12), ti)
                nav.handle(sbg.Gps1Vel(us, 2 << 6, tow, (float(vn[i]), float(ve[i]), 0.0), (0.1, 0.1, 0.2),
                                       math.degrees(math.atan2(ve[i], vn[i])) % 360.0, 1.0), ti)
        state = nav.update(ti)
        if state is not None:
            out["n"][i], out["e"][i], out["psi"][i], out["sog"][i] = state.north, state.east, state.psi, state.sog
            out["u"][i], out["v"][i] = state.u, state.v
            out["sigma"][i] = state.pos_sigma_m
            out["bound"][i] = nav.status.speed_bound_mps
        if nav.ekf.initialised:
            out["ekf_n"][i], out["ekf_e"][i], out["ekf_psi"][i] = nav.fallback_state(ti)[:3]

    result = _score(seg, t, tn, te, yaw, out, nav, outage)
    result["why_na"] = why_not_available(seg, result, outage)
    return result


def why_not_available(seg: Segment, result: dict, outage: Outage | None) -> dict[str, str]:
    """Why each figure of ``result`` that is None could not be worked out, one reason a field."""
    def present(*names: str) -> bool:
        return all(n in seg and np.isfinite(np.asarray(seg[n], float)).any() for n in names)

    if not present("vel_n", "vel_e"):
        published = ("the log has no INS velocity (vel_n, vel_e): the estimator replays the INS's own "
                     "messages, which a signal log (the autopilot's output) does not hold")
    elif not present("yaw"):
        published = "the log has no INS heading (yaw)"
    else:
        published = "the estimator published no state over the segment"
    if published.startswith("the log"):
        fallback = published
    elif not (present("ekf_solution_mode", "gps1_pos_used") and np.any(np.asarray(seg["gps1_pos_used"]) == 1)):
        fallback = ("the log never flags GNSS in use (gps1_pos_used): no stand-in GNSS fixes, so the "
                    "fallback estimator is never compared with the INS")
    else:
        fallback = "the fallback estimator never initialised"
    reasons = {k: published for k in ("published_position_rms_m", "published_position_max_m",
                                      "published_heading_rms_deg", "max_speed_mps")}
    reasons.update({k: fallback for k in ("position_rms_m", "position_max_m", "heading_rms_deg", "ekf_biases")})
    reasons["speed_over_bound_max_mps"] = (published if published.startswith("the log") else
                                           "the log never gives the throttle that drove the engine (throttle_cmd)")
    if outage is not None:
        end = min(outage.end, float(seg.t[-1]))
        reasons["tracking_before_outage_max_m"] = fallback if outage.start > seg.t[0] else "the outage starts the log"
        for key in ("drift_surge_m", "drift_sway_m"):
            reasons[key] = published
        for key, dt in (("drift_at_10s_m", 10.0), ("drift_at_30s_m", 30.0), ("drift_end_m", end - outage.start),
                        ("sigma_at_10s_m", 10.0), ("sigma_at_30s_m", 30.0)):
            if outage.duration < dt:
                reasons[key] = f"the outage lasts only {outage.duration:g} s"
            elif outage.start + dt > end + 1e-6:
                reasons[key] = f"the log ends {end - outage.start:.1f} s into the outage"
            else:
                reasons[key] = published
        for key in ("outage_max_m", "outage_heading_rms_deg", "outage_mean_speed_mps"):
            reasons[key] = published
    return {k: why for k, why in reasons.items() if k in result and result[k] is None}


def _score(seg: Segment, t, tn, te, yaw, out, nav: Navigator, outage: Outage | None) -> dict:
    pos_err = np.hypot(out["n"] - tn, out["e"] - te)
    hdg_err = np.degrees(np.abs((out["psi"] - yaw + np.pi) % (2 * np.pi) - np.pi))
    ekf_err = np.hypot(out["ekf_n"] - tn, out["ekf_e"] - te)
    ekf_hdg = np.degrees(np.abs((out["ekf_psi"] - yaw + np.pi) % (2 * np.pi) - np.pi))
    outside = np.ones(len(t), bool) if outage is None else ~((t >= outage.start) & (t < outage.end))
    track = outside & np.isfinite(ekf_err)

    def rms(a):
        a = a[np.isfinite(a)]
        return float(np.sqrt(np.mean(a**2))) if len(a) else None

    def amax(a):
        a = a[np.isfinite(a)]
        return float(np.max(a)) if len(a) else None

    result = {
        "segment": seg.name,
        "duration_s": round(seg.duration_s, 2),
        # the fallback EKF's own tracking error where GNSS stands in (the published state is the
        # INS itself there, so it would score zero)
        "position_rms_m": rms(ekf_err[track]),
        "position_max_m": amax(ekf_err[track]),
        "heading_rms_deg": rms(ekf_hdg[track]),
        "published_position_rms_m": rms(pos_err),
        "published_position_max_m": amax(pos_err),
        "published_heading_rms_deg": rms(hdg_err),
        "switches": [[round(ts, 3), src] for ts, src, _why in nav.status.switches],
        # source changes after the first: a healthy run has none, one INS event one to the fallback
        "source_switches": max(0, len(nav.status.switches) - 1),
        "max_speed_mps": amax(out["sog"]),
        # the published speed less the model's bound on it (<= 0: never faster than the boat can go)
        "speed_over_bound_max_mps": amax(out["sog"] - out["bound"]),
        "ekf_biases": {"gyro_rad_s": float(nav.ekf.x[6]), "thrust_scale": nav.ekf.thrust_scale()[0],
                       "sway_drift_angle_rad": float(nav.ekf.x[8]), "accel_x_m_s2": float(nav.ekf.x[9]),
                       "sway_drift_s_rad": float(nav.ekf.x[10])}
        if nav.ekf.initialised else None,
    }
    if outage is not None:
        end = min(outage.end, float(t[-1]))
        inside = (t >= outage.start) & (t < outage.end)
        sog = np.hypot(np.gradient(tn, t), np.gradient(te, t))

        inside_idx = np.flatnonzero(inside)

        def at(dt: float, series=pos_err):
            """``series`` (default: the error) at the last sample no later than start + dt, inside the window."""
            if not len(inside_idx) or outage.start + dt > end + 1e-6:
                return None
            i = int(np.searchsorted(t, outage.start + dt + 1e-6)) - 1
            i = min(i, int(inside_idx[-1]))
            return float(series[i]) if math.isfinite(series[i]) else None

        result["outage"] = [outage.start, outage.duration]
        # the fallback's tracking error up to the outage: what it starts dead reckoning from
        result["tracking_before_outage_max_m"] = amax(ekf_err[track & (t < outage.start)])
        result["drift_at_10s_m"] = at(10.0)
        result["drift_at_30s_m"] = at(30.0)
        result["drift_end_m"] = at(end - outage.start)
        # what the fallback claims meanwhile (its published 1-sigma), to set against the drift
        result["sigma_at_10s_m"] = at(10.0, out["sigma"])
        result["sigma_at_30s_m"] = at(30.0, out["sigma"])
        result["drift_surge_m"], result["drift_sway_m"] = _drift_split(seg, t, yaw, out, inside & (t <= outage.start + 30.0))
        result["outage_max_m"] = amax(pos_err[inside])
        result["outage_heading_rms_deg"] = rms(hdg_err[inside])
        result["outage_mean_speed_mps"] = float(np.nanmean(sog[inside])) if inside.any() else None
        result["source_during_outage"] = sorted({NavSource(s).name for s in _sources(nav, outage)})
    return result


def _drift_split(seg: Segment, t, yaw, out, span) -> tuple[float | None, float | None]:
    """The drift over ``span`` (at most the first 30 s of the outage) that the published surge
    and sway errors carried, each integrated in the body frame (m, signed: + ahead, + starboard),
    to tell a speed error from a slip. Running straight the two add up to the drift less the
    heading's share; where the boat turns through much of the window (slow reversing) they are
    sums in a turning frame and need not. None where the log gives no INS velocity."""
    vn, ve = _col(seg, "vel_n"), _col(seg, "vel_e")
    c, s = np.cos(yaw), np.sin(yaw)
    du, dv = out["u"] - (c * vn + s * ve), out["v"] - (-s * vn + c * ve)
    idx = np.flatnonzero(span)
    if len(idx) < 2:
        return None, None
    dt = np.diff(t[idx])
    split = []
    for err in (du[idx], dv[idx]):
        step = 0.5 * (err[1:] + err[:-1]) * dt   # trapezoids, over the samples with a logged velocity
        split.append(float(np.sum(step[np.isfinite(step)])) if np.isfinite(step).any() else None)
    return split[0], split[1]


def _sources(nav: Navigator, outage: Outage) -> set[int]:
    """Sources in force at some time inside the window, from the switch history."""
    current = NavSource.NONE
    seen: set[int] = set()
    for ts, name, _ in nav.status.switches:
        if ts <= outage.start:
            current = NavSource[name]
        elif ts < outage.end:
            seen.add(current)
            current = NavSource[name]
    seen.add(current)
    return seen
