"""The lead boat on MAVLink: what its GNSS base-station unit publishes, and the radio the SITL hears it on.

The lead is a MAVLink system of its own (``--lead-sysid``, 2 by default): a HEARTBEAT once a
second as a surface boat, and at each fix a GLOBAL_POSITION_INT with its velocity and heading
(what ArduPilot's FOLLOW and QGroundControl's "Stream GCS Position" send) and, if asked, a
FOLLOW_TARGET with the yaw rate and a position variance. Both carry the fix's own time (ms since
the unit started) so that the follower can tell the report's age. ``HeardLink`` is the vehicle's
side of the simulated radio: bytes the SITL hands in are parsed as if they had come over a
telemetry radio, through the same ``Link`` parsing and statistics as every other link.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from mavlink.dialect import mav
from mavlink.links import Link, Peer, _new_parser
from mavlink.telemetry import _cdeg

LEAD_SYSID = 2
LEAD_COMPID = mav.MAV_COMP_ID_AUTOPILOT1
FT_CAPABILITIES = 0b1011   # FOLLOW_TARGET est_capabilities: position, velocity, attitude and rates


def lead_heartbeat() -> Any:
    """The unit's HEARTBEAT: a surface boat whose autopilot is no autopilot (a base station)."""
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mav.MAV_STATE_ACTIVE, 3)


def lead_position(time_ms: int, lat: float, lon: float, vel_n: float, vel_e: float, heading: float) -> Any:
    """GLOBAL_POSITION_INT of one fix: degE7, cm/s, heading in cdeg (at sea level: alt 0)."""
    return mav.MAVLink_global_position_int_message(
        int(time_ms) & 0xFFFFFFFF, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 0,
        int(round(vel_n * 100)), int(round(vel_e * 100)), 0, _cdeg(heading))


def lead_follow_target(time_ms: int, lat: float, lon: float, vel_n: float, vel_e: float, heading: float,
                       yaw_rate: float, sigma_m: float) -> Any:
    """FOLLOW_TARGET of one fix: velocity, attitude quaternion (yaw only), yaw rate, position variance."""
    half = 0.5 * heading
    variance = sigma_m * sigma_m
    return mav.MAVLink_follow_target_message(
        int(time_ms), FT_CAPABILITIES, int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0,
        [vel_n, vel_e, 0.0], [0.0, 0.0, 0.0], [math.cos(half), 0.0, 0.0, math.sin(half)],
        [0.0, 0.0, yaw_rate], [variance, variance, 0.0], 0)


class LeadEncoder:
    """Frames the lead's messages as MAVLink 2 bytes from its own system id, one sequence for all."""

    def __init__(self, sysid: int = LEAD_SYSID, compid: int = LEAD_COMPID) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"lead system id {sysid!r}: must be 1..255")
        self._mav = mav.MAVLink(None, sysid, compid)

    def frame(self, msg: Any) -> bytes:
        data = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return data


class HeardLink(Link):
    """A link whose bytes come from inside the process (the SITL's simulated radio), not a socket.

    What the vehicle would send back on it goes nowhere: the base-station unit only talks.
    """

    def __init__(self, sysid: int, compid: int, url: str = "sim:lead-radio") -> None:
        """``sysid``/``compid``: the vehicle's (what it would answer with); no signing: the unit signs nothing."""
        super().__init__(url, sysid, compid)
        self._radio = Peer(self, "lead-radio", _new_parser())
        self._waiting: deque[bytes] = deque()

    def hear(self, data: bytes) -> None:
        """Bytes that have just come over the radio; ``receive`` parses them."""
        self._waiting.append(data)

    def receive(self) -> list[tuple[Peer, Any]]:
        out: list[tuple[Peer, Any]] = []
        while self._waiting:
            out.extend(self._parse(self._radio, self._waiting.popleft(), 0.0))
        return out

    def _write(self, peer: Peer, data: bytes) -> bool:
        return True

    def close(self) -> None:
        self._waiting.clear()

