"""The INS solution as the navigator judges it: EKF_NAV and EKF_EULER at the centre of mass.

The INS reports at its IMU (``installation.MARV_IMU_POSITION``); guidance, the fallback and the
published state are at the CoG, so the lever arm is taken out here, once, for every tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from marv_autopilot.core.geo import LocalFrame, wrap_pi
from marv_autopilot.core.types import finite
from marv_autopilot.wire import sbgecom as sbg


def largest_std(*values: float) -> float:
    """The largest of the reported 1-sigma values; 0 (so the floors apply) if none is usable."""
    best = 0.0
    for v in values:
        if v > best and math.isfinite(v):
            best = v
    return best


@dataclass(slots=True)
class InsSample:
    """The INS solution at the CoG in local NED (``ins_sample``), once per control tick."""

    finite: bool
    t: float = math.nan          # arrival time of the EKF_NAV
    north: float = math.nan
    east: float = math.nan
    n_point: float = math.nan    # the INS's own position (at its IMU)
    e_point: float = math.nan
    psi: float = math.nan
    u: float = math.nan
    v: float = math.nan
    r: float = math.nan
    vel_n: float = math.nan      # NED velocity at the IMU
    vel_e: float = math.nan
    vel_std: float = 0.0
    pos_std: float = 0.0
    yaw_std: float = 0.0
    heading_valid: bool = False
    t_euler: float = math.nan    # arrival time of the EKF_EULER


NOT_FINITE = InsSample(False)   # a sample with a non-finite or impossible field (never changed)


def ins_sample(t_nav: float, nav: sbg.EkfNav, t_euler: float, eul: sbg.EkfEuler, frame: LocalFrame,
               ins_point: tuple[float, float], gyro_r: Callable[[], float]) -> InsSample:
    """The EKF_NAV and EKF_EULER received at ``t_nav`` and ``t_euler``, carried from the INS's IMU
    at ``ins_point`` to the CoG; ``gyro_r`` gives the yaw rate (asked only for a finite sample)."""
    vn, ve = nav.velocity[0], nav.velocity[1]
    lat, lon, yaw = nav.lat, nav.lon, eul.yaw
    if not (finite(lat, lon, vn, ve, yaw) and abs(lat) <= 90 and abs(lon) <= 180):
        return NOT_FINITE
    n_p, e_p = frame.to_ned(lat, lon)
    psi = wrap_pi(yaw)
    c, s = math.cos(psi), math.sin(psi)
    lx, ly = ins_point
    r = gyro_r()
    u_p, v_p = c * vn + s * ve, -s * vn + c * ve
    return InsSample(
        finite=True, t=t_nav, north=n_p - (c * lx - s * ly), east=e_p - (s * lx + c * ly),
        n_point=n_p, e_point=e_p, psi=psi, u=u_p + r * ly, v=v_p - r * lx, r=r, vel_n=vn, vel_e=ve,
        vel_std=largest_std(nav.velocity_std[0], nav.velocity_std[1]),
        pos_std=largest_std(nav.position_std[0], nav.position_std[1]), yaw_std=largest_std(eul.yaw_std),
        heading_valid=bool(eul.status & sbg.EKF_HEADING_VALID),   # and the yaw is finite (tested above)
        t_euler=t_euler)
