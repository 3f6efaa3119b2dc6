"""SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED in GUIDED as ArduPilot Rover reads them, and the
POSITION_TARGET_GLOBAL_INT that reports the target.

After GCS_MAVLink_Rover's handle_set_position_target_*: only in GUIDED (else ignored, as there
is no reply); each group of the type_mask is ignored if any of its bits is set; a target that
does not ignore acceleration is refused with ArduPilot's STATUSTEXT. Then, in this order: a
position (global; LOCAL_NED from the local origin; LOCAL_OFFSET_NED from the boat; BODY_NED and
BODY_OFFSET_NED from the boat, turned by its heading) is a go-to and nothing else is read;
velocity alone is heading atan2(vy, vx) at its length; velocity with a yaw rate is that turn rate
at that speed; velocity with a yaw is that heading at that speed; yaw alone or yaw rate alone
is at zero speed. With a yaw or yaw rate, a negative vx means astern (which a jet ski under
guidance does not do: it stops). Body frames turn velocity and yaw by the boat's heading.
"""

from __future__ import annotations

import math
from typing import Any

from marv_autopilot.core.geo import from_axes
from marv_autopilot.core.interfaces import MavlinkVehicle
from marv_autopilot.core.mission.items import GLOBAL_FRAMES, position_problem
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.modes.guided import Target
from marv_autopilot.core.types import finite
from mavlink.core import Out, Sender, reply, statustext
from mavlink.dialect import mav

POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
YAW_IGNORE = mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE
YAW_RATE_IGNORE = mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
LOCAL_NED, LOCAL_OFFSET_NED = mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED
BODY_NED, BODY_OFFSET_NED = mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED
LOCAL_FRAMES = frozenset({LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED})
BODY_FRAMES = frozenset({BODY_NED, BODY_OFFSET_NED})


class GuidedTargets:
    """The SET_POSITION_TARGET_* handler; ``handle`` never replies but for the ACC_IGNORE text."""

    def __init__(self, vehicle: MavlinkVehicle) -> None:
        self.vehicle = vehicle

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        v = self.vehicle
        if int(v.mode) != ModeNumber.GUIDED or v.nav is None or v.plan.frame is None:
            return []
        kind = msg.get_type()
        frame = msg.coordinate_frame
        if kind == "SET_POSITION_TARGET_GLOBAL_INT" and frame not in GLOBAL_FRAMES:
            return []
        if kind == "SET_POSITION_TARGET_LOCAL_NED" and frame not in LOCAL_FRAMES:
            return []
        mask = msg.type_mask
        pos_ignore, vel_ignore = bool(mask & POS_IGNORE), bool(mask & VEL_IGNORE)
        yaw_ignore, rate_ignore = bool(mask & YAW_IGNORE), bool(mask & YAW_RATE_IGNORE)
        if not mask & ACC_IGNORE:
            return [reply(s, sender) for s in statustext(f"Ignoring {kind}; set ACC_IGNORE in mask")]
        psi = v.nav.psi
        body = frame in BODY_FRAMES
        if not pos_ignore:
            target = self._position(msg, kind, frame, psi)
            if target is not None:
                v.goto(*target)
            return []
        heading, speed = 0.0, 0.0
        if not vel_ignore:
            if not finite(msg.vx, msg.vy):
                return []
            speed = math.hypot(msg.vx, msg.vy)
            heading = math.atan2(msg.vy, msg.vx) + (psi if body else 0.0)
        if not yaw_ignore:
            if not finite(msg.yaw):
                return []
            heading = msg.yaw + (psi if body else 0.0)
        if not vel_ignore and (not yaw_ignore or not rate_ignore) and msg.vx < 0:
            speed = -speed
        if not vel_ignore and yaw_ignore and not rate_ignore:
            v.guided_velocity(heading, speed, turn_rate=msg.yaw_rate)
        elif not vel_ignore:
            v.guided_velocity(heading, speed)
        elif not yaw_ignore and rate_ignore:
            v.guided_velocity(heading, 0.0)
        elif yaw_ignore and not rate_ignore:
            v.guided_velocity(psi, 0.0, turn_rate=msg.yaw_rate)
        return []

    def _position(self, msg: Any, kind: str, frame: int, psi: float) -> tuple[float, float] | None:
        """The target's latitude and longitude, or None if it is no place."""
        v = self.vehicle
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
            return (lat, lon) if position_problem(lat, lon) is None else None
        if not finite(msg.x, msg.y):
            return None
        if frame == LOCAL_NED:
            return v.plan.frame.to_geodetic(msg.x, msg.y)
        north, east = msg.x, msg.y
        if frame in BODY_FRAMES:
            north, east = from_axes(msg.x, msg.y, psi)
        here = v.plan.frame.to_ned(v.nav.lat, v.nav.lon)
        return v.plan.frame.to_geodetic(here[0] + north, here[1] + east)

    def tick(self, t: float) -> list[Out]:
        return []


def position_target_global_int(vehicle: MavlinkVehicle, t: float) -> Any | None:
    """What GUIDED steers for: the go-to point, or the heading and speed (or turn rate); None outside GUIDED."""
    if int(vehicle.mode) != ModeNumber.GUIDED or vehicle.plan.frame is None:
        return None
    guided = vehicle.modes[ModeNumber.GUIDED]
    boot_ms = int(t * 1000) & 0xFFFFFFFF
    ignore_all = POS_IGNORE | VEL_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE
    if guided.kind == Target.POSITION:
        if guided.target is None:
            return None
        lat, lon = vehicle.plan.frame.to_geodetic(*guided.target)
        return mav.MAVLink_position_target_global_int_message(
            boot_ms, mav.MAV_FRAME_GLOBAL_INT, ignore_all & ~POS_IGNORE, round(lat * 1e7), round(lon * 1e7),
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    speed = max(guided.target_speed, 0.0)
    mask = ignore_all & ~VEL_IGNORE & ~(YAW_IGNORE if guided.kind == Target.HEADING else YAW_RATE_IGNORE)
    return mav.MAVLink_position_target_global_int_message(
        boot_ms, mav.MAV_FRAME_GLOBAL_INT, mask, 0, 0, 0.0, speed * math.cos(guided.heading),
        speed * math.sin(guided.heading), 0.0, 0.0, 0.0, 0.0, guided.heading, guided.turn_rate)
