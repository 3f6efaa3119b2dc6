"""FOLLOW's lead on MAVLink: GLOBAL_POSITION_INT and FOLLOW_TARGET of other systems, decoded.

Any system on any link may be the lead (a rescue boat's base-station unit, another autopilot,
QGroundControl streaming its own position as FOLLOW_TARGET); the vehicle's ``LeadTracker`` decides
whose reports count (FOLL_SYSID). This module only turns each message into a ``LeadReport``: units
to m, m/s, rad and s, unknown fields to None (GLOBAL_POSITION_INT's hdg 65535, a time_boot_ms of 0,
FOLLOW_TARGET's fields its est_capabilities do not claim). Nothing is ever answered.
"""

from __future__ import annotations

import math
from typing import Any

from marv_autopilot.core.follow import LeadReport
from marv_autopilot.core.interfaces import MavlinkVehicle
from mavlink.core import Out, Sender

HDG_UNKNOWN = 65535
# FOLLOW_TARGET est_capabilities bits
POS, VEL, ATT_RATES = 1, 2, 8


def from_global_position_int(msg: Any, sysid: int) -> LeadReport:
    heading = None if msg.hdg == HDG_UNKNOWN else math.radians(msg.hdg / 100.0)
    stamp = msg.time_boot_ms / 1000.0 if msg.time_boot_ms else None
    return LeadReport(sysid, "GLOBAL_POSITION_INT", msg.lat / 1e7, msg.lon / 1e7, msg.vx / 100.0, msg.vy / 100.0,
                      heading, None, stamp)


def from_follow_target(msg: Any, sysid: int) -> LeadReport | None:
    caps = msg.est_capabilities
    if not caps & POS:
        return None
    vel_n, vel_e = (float(msg.vel[0]), float(msg.vel[1])) if caps & VEL else (None, None)
    heading = yaw_rate = None
    if caps & ATT_RATES:
        w, x, y, z = (float(q) for q in msg.attitude_q)
        if w or x or y or z:
            heading = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        yaw_rate = float(msg.rates[2])
    stamp = msg.timestamp / 1000.0 if msg.timestamp else None
    return LeadReport(sysid, "FOLLOW_TARGET", msg.lat / 1e7, msg.lon / 1e7, vel_n, vel_e, heading, yaw_rate, stamp)


class LeadInput:
    """The GLOBAL_POSITION_INT / FOLLOW_TARGET handler: each report handed to the vehicle."""

    def __init__(self, vehicle: MavlinkVehicle) -> None:
        self.vehicle = vehicle

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        if msg.get_type() == "GLOBAL_POSITION_INT":
            report = from_global_position_int(msg, sender.sysid)
        else:
            report = from_follow_target(msg, sender.sysid)
        if report is not None:
            self.vehicle.lead_report(report)   # stamped with the vehicle's own clock
        return []

    def tick(self, t: float) -> list[Out]:
        return []
