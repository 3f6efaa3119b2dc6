"""Shore-side manual control: MANUAL_CONTROL and RC_CHANNELS_OVERRIDE in, RC_CHANNELS out.

As ArduPilot, only the configured ground station (SYSID_MYGCS) may drive the boat; its sticks
become a ``PilotInput`` (``marv_autopilot.manual_input`` holds the mapping and the time-out)
stamped with the vehicle's time, and the vehicle decides whether they act (a piloted mode,
armed). Neither message has a reply. RC_CHANNELS reports the sticks in use as pulse widths on
channels 1 (steering) and 3 (throttle), and no channels when none are fresh.
"""

from __future__ import annotations

from typing import Any, Callable

from marv_autopilot.core.interfaces import MavlinkVehicle
from marv_autopilot.core.manual_input import STEER_CHANNEL, THROTTLE_CHANNEL, from_manual_control, from_rc_override
from marv_autopilot.core.params import ParamStore
from mavlink.core import Out, Sender
from mavlink.dialect import mav

UNUSED = 65535
RSSI_UNKNOWN = 255
CHANNELS = 18


class ManualControlService:
    """Feeds the vehicle the sticks of SYSID_MYGCS; ``clock`` is the vehicle's time."""

    def __init__(self, vehicle: MavlinkVehicle, params: ParamStore, sysid: int, clock: Callable[[], float]) -> None:
        self.vehicle = vehicle
        self.params = params
        self.sysid = sysid
        self.clock = clock
        self.refused = 0   # messages whose values were no sticks

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        if sender.sysid != self.params.get_int("SYSID_MYGCS"):
            return []
        kind = msg.get_type()
        now = self.clock()
        if kind == "MANUAL_CONTROL":
            if msg.target not in (0, self.sysid):
                return []
            pilot = from_manual_control(msg.y, msg.z, now)
        else:
            pilot = from_rc_override(msg.chan1_raw, msg.chan3_raw, now, self.vehicle.pilot.last)
        if pilot is None:
            self.refused += 1
        else:
            self.vehicle.pilot_input(pilot)
        return []

    def tick(self, t: float) -> list[Out]:
        return []


def rc_channels(vehicle: MavlinkVehicle, t: float) -> Any:
    """RC_CHANNELS: the fresh sticks on channels 1 and 3, else no channels at all."""
    raw = [UNUSED] * CHANNELS
    sticks = vehicle.pilot_sticks
    count = 0
    if sticks is not None:
        raw[STEER_CHANNEL - 1] = sticks.pwm(sticks.steering)
        raw[THROTTLE_CHANNEL - 1] = sticks.pwm(sticks.throttle)
        count = THROTTLE_CHANNEL
    return mav.MAVLink_rc_channels_message(int(t * 1000) & 0xFFFFFFFF, count, *raw, RSSI_UNKNOWN)
