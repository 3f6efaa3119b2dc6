"""The simulated SBG Ellipse: sbgECom bytes from the true simulated state, with scripted faults.

The autopilot meets the simulator here exactly where it meets the boat: a byte stream in the
INS's own protocol, parsed by the same driver. Rates follow MARV's configuration (EKF_NAV,
EKF_EULER, IMU_DATA at 50 Hz, STATUS at 1 Hz, UTC_TIME and GPS1_HDT with each GNSS epoch, and
GPS1_POS/GPS1_VEL only if ``raw_gnss``). The INS reports at its IMU, so lever arms apply.

Faults are strings ``kind@STARTs+DURATIONs`` (``garbage@10s`` may omit the duration):
- ``degrade``: solution mode 2 (AHRS), velocity and position invalid (HVP 100);
- ``heading_invalid``: heading flagged invalid, GPS1_HDT without a solution (HVP 011);
- ``gnss_outage``: no GNSS epochs; the INS keeps mode 4 and its "valid" bits while its velocity
  drifts (as the real one did), the GNSS "used" bits drop 3 s in;
- ``frozen``: the INS repeats its last frames byte for byte;
- ``garbage``: random bytes on the line (a burst, or throughout the interval).

Per call cost is kept low (precompiled structs, noise blocks, the fault state worked out
only when a fault starts or ends): the stack must run >= 100x.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from marv_autopilot.core.estimation.geodesy import NedToGeodetic, check_reference
from marv_autopilot.core.installation import MARV_GNSS1_POSITION, MARV_IMU_POSITION
from marv_autopilot.wire import sbgecom as sbg

FAULT_KINDS = ("degrade", "heading_invalid", "gnss_outage", "frozen", "garbage")
_FAULT_RE = re.compile(r"^([a-z_]+)@(\d+(?:\.\d+)?)s(?:\+(\d+(?:\.\d+)?)s)?$")
G = 9.80665
USED_HOLD_S = 3.0  # sbgECom "used" bits stay set this long after the aid was last used
_NO_DRIFT = (0.0, 0.0)

# the 50 Hz logs, packed straight into frames (``LogPacker``: byte for byte ``encode_log``)
_IMU, _EULER, _NAV = sbg.LogPacker(sbg.ImuData), sbg.LogPacker(sbg.EkfEuler), sbg.LogPacker(sbg.EkfNav)
EKF_NOMINAL = (sbg.MODE_NAV_POSITION | sbg.EKF_ATTITUDE_VALID | sbg.EKF_HEADING_VALID | sbg.EKF_VELOCITY_VALID
               | sbg.EKF_POSITION_VALID | sbg.EKF_VERT_REF_USED | sbg.EKF_GPS1_VEL_USED | sbg.EKF_GPS1_POS_USED
               | sbg.EKF_GPS1_HDT_USED | sbg.EKF_ALIGN_VALID)


@dataclass(frozen=True)
class Fault:
    kind: str
    start: float
    duration: float = 0.0

    @classmethod
    def parse(cls, text: str) -> "Fault":
        m = _FAULT_RE.match(text.strip())
        if not m:
            raise ValueError(f"INS fault {text!r}: expected KIND@STARTs+DURATIONs, e.g. degrade@60s+30s")
        kind, start, dur = m.group(1), float(m.group(2)), m.group(3)
        if kind not in FAULT_KINDS:
            raise ValueError(f"INS fault {text!r}: unknown kind {kind!r} (known: {', '.join(FAULT_KINDS)})")
        if dur is None and kind != "garbage":
            raise ValueError(f"INS fault {text!r}: {kind} needs a duration (+SECONDSs)")
        return cls(kind, start, float(dur or 0.0))

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


@dataclass(frozen=True)
class FaultState:
    """The scripted faults on at one time."""

    kinds: frozenset[str] = frozenset()
    outage_since: float | None = None   # start of the GNSS outage under way


class FaultSchedule:
    """``at(t)``: the faults on at ``t``, worked out again only once ``t`` is past a fault's start
    or end (the INS asks several times per frame; with no faults never again)."""

    def __init__(self, faults: tuple[Fault, ...]) -> None:
        self.faults = faults
        self._edges = sorted({f.start for f in faults} | {f.start + f.duration for f in faults})
        self._span = (-math.inf, math.inf) if not faults else (math.inf, -math.inf)   # valid over [lo, hi)
        self._state = FaultState()

    def at(self, t: float) -> FaultState:
        lo, hi = self._span
        if not lo <= t < hi:
            on = [f for f in self.faults if f.active(t)]
            outages = [f.start for f in on if f.kind == "gnss_outage"]
            self._state = FaultState(frozenset(f.kind for f in on), min(outages) if outages else None)
            self._span = (max((e for e in self._edges if e <= t), default=-math.inf),
                          min((e for e in self._edges if e > t), default=math.inf))
        return self._state


def parse_faults(spec: str | list[str] | tuple[str, ...] | None) -> list[Fault]:
    """Faults from ``"a@1s+2s,b@3s"`` or a list of such strings."""
    if not spec:
        return []
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    return [Fault.parse(s) for s in items if s.strip()]


class InsSimulator:
    """``step(t, true state) -> bytes`` due up to ``t``, as the INS would put them on the line."""

    EKF_HZ = 50
    EKF_PERIOD = 1 / EKF_HZ
    STATUS_PERIOD = 1.0
    NOISE_BLOCK = 512

    def __init__(self, seed: int, ref_lat: float, ref_lon: float, faults: str | list[str] | None = None,
                 gnss_hz: float = 5.0, raw_gnss: bool = False,
                 imu_position: tuple[float, float] = MARV_IMU_POSITION,
                 gnss_position: tuple[float, float] = MARV_GNSS1_POSITION,
                 pos_noise_m: float = 0.3, vel_noise_mps: float = 0.03, yaw_noise_rad: float = 0.002,
                 gyro_noise: float = 0.002, gyro_bias: float = 0.001, accel_noise: float = 0.05,
                 outage_drift_mps2: float = 0.15, garbage_bytes: int = 200) -> None:
        if not 0.5 <= gnss_hz <= 20:
            raise ValueError(f"gnss_hz {gnss_hz}: expected 0.5..20 Hz")
        check_reference(ref_lat, ref_lon)
        self.ref = (ref_lat, ref_lon)
        self._to_geodetic = NedToGeodetic(ref_lat, ref_lon)
        self.faults = tuple(parse_faults(faults))   # a tuple: a fault added later goes through add_fault
        self._schedule = FaultSchedule(self.faults)
        self.gnss_period = 1.0 / gnss_hz
        self.raw_gnss = raw_gnss
        self.imu_position = imu_position
        self.gnss_position = gnss_position
        self.sig = (pos_noise_m, vel_noise_mps, yaw_noise_rad, gyro_noise, accel_noise)
        self._yaw_std = max(yaw_noise_rad, 1e-4)   # the heading 1-sigma EKF_EULER reports
        self.gyro_bias = gyro_bias
        self.outage_drift = outage_drift_mps2
        self.garbage_bytes = garbage_bytes
        self.rng = np.random.default_rng(seed)
        self._noise: list[list[float]] = []
        self._k = 0
        self._pos_err = [0.0, 0.0]       # slowly wandering position error (Gauss-Markov)
        a = self.EKF_PERIOD / 60.0       # its step per EKF frame: 60 s correlation
        self._pos_walk = (a, pos_noise_m * math.sqrt(2 * a))
        self._drift_v = _NO_DRIFT        # velocity error growing through a GNSS outage
        self._drift_p = _NO_DRIFT
        self._ekf_count = 0              # EKF frame groups sent; the next is due at count / EKF_HZ
        self._next_ekf = 0.0
        self._next_status = 0.0
        self._next_gnss = 0.0
        self._next_due = 0.0             # the earliest of the three
        self._last_gnss = 0.0
        self._last_frames = b""
        self._garbage_done: set[Fault] = set()
        self._t = None
        self.epoch_unix = 1626795226.0   # 2021-07-20, the zcourse day; only the UTC log uses it

    # --- helpers ----------------------------------------------------------------------------
    def _draw(self) -> list[float]:
        # rows as Python floats: the same values, without numpy scalar arithmetic per frame
        if self._k >= len(self._noise):
            self._noise = self.rng.standard_normal((self.NOISE_BLOCK, 8)).tolist()
            self._k = 0
        row = self._noise[self._k]
        self._k += 1
        return row

    def add_fault(self, fault: Fault) -> None:
        """Script one more fault while running (a test degrading the INS at a moment it picks)."""
        self.faults = (*self.faults, fault)
        self._schedule = FaultSchedule(self.faults)

    # --- the step ---------------------------------------------------------------------------
    def due(self, t: float) -> bool:
        """Whether ``step(t, ...)`` would put anything on the line, so that a caller can skip
        working out the state it needs (a scripted fault always counts as due)."""
        return bool(self.faults) or self._next_due <= t + 1e-9

    def step(self, t: float, north: float, east: float, psi: float, u: float, v: float, r: float,
             u_dot: float = 0.0, v_dot: float = 0.0, r_dot: float = 0.0) -> bytes:
        """All frames due in (previous t, t], from the true CoG state at ``t``."""
        prev = self._t if self._t is not None else t - self.EKF_PERIOD
        self._t = t
        out = bytearray()
        frozen = False
        if self.faults:
            for f in self.faults:
                if f.kind == "garbage" and prev < f.start <= t and f not in self._garbage_done:
                    self._garbage_done.add(f)
                    out += self.rng.integers(0, 256, self.garbage_bytes, dtype=np.uint8).tobytes()
            on = self._schedule.at(t).kinds
            if "garbage" in on:
                out += self.rng.integers(0, 256, max(1, int(self.garbage_bytes * (t - prev))),
                                         dtype=np.uint8).tobytes()
            frozen = "frozen" in on
        if self._next_due > t + 1e-9:
            return bytes(out)   # nothing due this tick (every other one at 100 Hz)
        c, s = math.cos(psi), math.sin(psi)
        while self._next_ekf <= t + 1e-9:
            tk = self._next_ekf
            self._ekf_count += 1
            self._next_ekf = self._ekf_count / self.EKF_HZ
            if frozen and self._last_frames:
                out += self._last_frames
                continue
            dt_k = tk - t  # extrapolate the state to the frame time
            vn_true, ve_true = c * u - s * v, s * u + c * v
            frames = self._ekf_frames(tk, north + vn_true * dt_k, east + ve_true * dt_k, psi + r * dt_k,
                                      u, v, r, u_dot, v_dot)
            self._last_frames = frames
            out += frames
        if self._next_gnss <= t + 1e-9:
            tk = self._next_gnss
            self._next_gnss = round(tk + self.gnss_period, 9)
            while self._next_gnss <= t + 1e-9:
                self._next_gnss = round(self._next_gnss + self.gnss_period, 9)
            if not frozen and self._schedule.at(tk).outage_since is None:
                self._last_gnss = tk
                out += self._gnss_frames(tk, north, east, psi, u, v, r)
        if self._next_status <= t + 1e-9:
            tk = self._next_status
            self._next_status = round(tk + self.STATUS_PERIOD, 9)
            if not frozen:
                out += self._status_frame(tk)
        self._next_due = min(self._next_ekf, self._next_gnss, self._next_status)
        return bytes(out)

    def _status_word(self, t: float, faults: FaultState) -> int:
        w = EKF_NOMINAL
        if t - self._last_gnss > USED_HOLD_S:
            w &= ~(sbg.EKF_GPS1_VEL_USED | sbg.EKF_GPS1_POS_USED | sbg.EKF_GPS1_HDT_USED)
        since = faults.outage_since
        if since is not None and t - since > 60.0:  # error beyond the validity thresholds eventually
            w &= ~(sbg.EKF_VELOCITY_VALID | sbg.EKF_POSITION_VALID)
        if "degrade" in faults.kinds:
            w = (w & ~(sbg.EKF_MODE_MASK | sbg.EKF_VELOCITY_VALID | sbg.EKF_POSITION_VALID
                       | sbg.EKF_GPS1_POS_USED | sbg.EKF_GPS1_VEL_USED)) | sbg.MODE_AHRS
        if "heading_invalid" in faults.kinds:
            w &= ~(sbg.EKF_HEADING_VALID | sbg.EKF_GPS1_HDT_USED)
        return w

    def _ekf_frames(self, t: float, north: float, east: float, psi: float, u: float, v: float, r: float,
                    u_dot: float, v_dot: float) -> bytes:
        sp, sv, syaw, sg, sa = self.sig
        nz = self._draw()
        a, k = self._pos_walk   # Gauss-Markov position error
        pos_err = self._pos_err
        pos_err[0] += -a * pos_err[0] + k * nz[0]
        pos_err[1] += -a * pos_err[1] + k * nz[1]
        faults = self._schedule.at(t)
        since = faults.outage_since
        if since is None:
            self._drift_v = self._drift_p = _NO_DRIFT
        else:  # dead reckoning without GNSS: the velocity error grows, the position follows
            dt, (vn0, ve0), (pn0, pe0) = self.EKF_PERIOD, self._drift_v, self._drift_p
            self._drift_v = (vn0 + self.outage_drift * dt, ve0 + 0.5 * self.outage_drift * dt)
            self._drift_p = (pn0 + self._drift_v[0] * dt, pe0 + self._drift_v[1] * dt)
        drift_v, drift_p = self._drift_v, self._drift_p
        c, s = math.cos(psi), math.sin(psi)
        lx, ly = self.imu_position
        ub, vb = u - r * ly, v + r * lx
        vn = c * ub - s * vb + sv * nz[2] + drift_v[0]
        ve = s * ub + c * vb + sv * nz[3] + drift_v[1]
        n_imu = north + c * lx - s * ly + pos_err[0] + drift_p[0]
        e_imu = east + s * lx + c * ly + pos_err[1] + drift_p[1]
        lat, lon = self._to_geodetic(n_imu, e_imu)   # floats (NedToGeodetic's anchor is)
        status = self._status_word(t, faults)
        us = int(round(t * 1e6)) & 0xFFFFFFFF
        yaw = (psi + syaw * nz[4] + math.pi) % (2 * math.pi) - math.pi
        pstd = sp if since is None else sp + math.hypot(*self._drift_p)
        # IMU: specific force at the IMU (body, z down: -g when level) and body rates
        ax = u_dot - r * v - r * r * lx + sa * nz[5]
        ay = v_dot + r * u + sa * nz[6]
        gz = r + self.gyro_bias + sg * nz[7]
        # IMU_DATA, EKF_EULER, EKF_NAV: the fields of ImuData, EkfEuler and EkfNav in payload order
        return (_IMU.pack(us, 0x03FF, ax, ay, -G, 0.0, 0.0, gz, 30.0, ax, ay, -G, 0.0, 0.0, gz)
                + _EULER.pack(us, 0.0, 0.0, yaw, 0.003, 0.003, self._yaw_std, status)
                + _NAV.pack(us, vn, ve, 0.0, sv, sv, 2 * sv, lat, lon, 0.0, 38.0,
                            pstd, pstd, 2 * pstd, status))

    def _gnss_frames(self, t: float, north: float, east: float, psi: float, u: float, v: float, r: float) -> bytes:
        us = int(round(t * 1e6)) & 0xFFFFFFFF
        tow = int(round((self.epoch_unix + t - 315964800 + 18) * 1000)) % (7 * 86400 * 1000)
        heading_bad = "heading_invalid" in self._schedule.at(t).kinds
        nz = self._draw()
        hdt = sbg.Gps1Hdt(us, (1 if heading_bad else 0) | 0x40, tow,
                          math.degrees(psi + 0.003 * nz[0]) % 360.0, 0.2, 0.0, 0.5, 1.9)
        out = sbg.encode_log(hdt) + self._utc_frame(us, t, tow)
        if self.raw_gnss:
            c, s = math.cos(psi), math.sin(psi)
            lx, ly = self.gnss_position
            n_a = north + c * lx - s * ly + 0.5 * nz[1]
            e_a = east + s * lx + c * ly + 0.5 * nz[2]
            lat, lon = self._to_geodetic(n_a, e_a)
            ub, vb = u - r * ly, v + r * lx
            vn, ve = c * ub - s * vb + 0.05 * nz[3], s * ub + c * vb + 0.05 * nz[4]
            out += sbg.encode_log(sbg.Gps1Pos(us, 2 << 6, tow, float(lat), float(lon), 0.0, 38.0,
                                              (0.5, 0.5, 1.0), 14))
            out += sbg.encode_log(sbg.Gps1Vel(us, 2 << 6, tow, (vn, ve, 0.0), (0.05, 0.05, 0.1),
                                              math.degrees(math.atan2(ve, vn)) % 360.0, 0.5))
        return out

    def _utc_frame(self, us: int, t: float, tow: int) -> bytes:
        whole = self.epoch_unix + t
        sec = int(whole)
        days, rem = divmod(sec, 86400)
        year, month, day = _civil_from_days(days)
        return sbg.encode_log(sbg.UtcTime(us, 0x00A7, year, month, day, rem // 3600, (rem // 60) % 60, rem % 60,
                                          int((whole - sec) * 1e9), tow))

    def _status_frame(self, t: float) -> bytes:
        us = int(round(t * 1e6)) & 0xFFFFFFFF
        aiding = 0 if t - self._last_gnss > 1.0 else (sbg.AIDING_GPS1_HDT | sbg.AIDING_GPS1_UTC | (
            sbg.AIDING_GPS1_POS | sbg.AIDING_GPS1_VEL))
        return sbg.encode_log(sbg.Status(us, 0x007F, 0x00000063, aiding, int(t)))


def _civil_from_days(z: int) -> tuple[int, int, int]:
    """Gregorian (year, month, day) of a day count since 1970-01-01 (pure arithmetic, no clock)."""
    z += 719468
    era = z // 146097
    doe = z - era * 146097
    yoe = (doe - doe // 1460 + doe // 36524 - doe // 146096) // 365
    doy = doe - (365 * yoe + yoe // 4 - yoe // 100)
    mp = (5 * doy + 2) // 153
    d = doy - (153 * mp + 2) // 5 + 1
    m = mp + 3 if mp < 10 else mp - 9
    return yoe + era * 400 + (m <= 2), m, d
