"""Identity: the ArduPilot Rover boat profile that QGC, MAVSDK and MAVProxy fly with full features.

HEARTBEAT type 11 SURFACE_BOAT, autopilot 3 ARDUPILOTMEGA, compid 1, Rover custom-mode numbers.
AUTOPILOT_VERSION claims only what this implementation does, and names MARV's own vendor,
product, version and git hash so the real software is identifiable despite the ArduPilot field.
"""

from __future__ import annotations

import subprocess
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import marv_autopilot
from marv_autopilot.core.modes import ModeNumber
from mavlink.dialect import mav

MODE_NAMES: dict[int, str] = {int(m): m.name for m in ModeNumber}
GUIDED_FLAG_MODES = frozenset({ModeNumber.AUTO, ModeNumber.GUIDED, ModeNumber.LOITER, ModeNumber.RTL,
                               ModeNumber.SMART_RTL, ModeNumber.FOLLOW, ModeNumber.CIRCLE, ModeNumber.DOCK})
MANUAL_FLAG_MODES = frozenset({ModeNumber.MANUAL, ModeNumber.ACRO, ModeNumber.STEERING, ModeNumber.INITIALISING})
# standard modes (MAVLink standard_modes): the rest are NON_STANDARD
STANDARD_MODE = {ModeNumber.LOITER: 1, ModeNumber.RTL: 5, ModeNumber.AUTO: 6}

CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)

ROVER_VERSION = (4, 5, 7)       # the Rover release whose conventions this vehicle follows
MARV_VENDOR_ID = 0x4D41         # "MA": MARV's own ids, not a USB-registered vendor
MARV_PRODUCT_ID = 0x5256        # "RV"


def _git_hash() -> str:
    """The running checkout's commit, or zeros when not run from git (an installed wheel)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=2)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def _version_number(major: int, minor: int, patch: int, kind: int) -> int:
    return (major << 24) | (minor << 16) | (patch << 8) | kind


@dataclass
class Identity:
    """Who the vehicle says it is; sysid follows SYSID_THISMAV."""

    sysid: int = 1
    compid: int = mav.MAV_COMP_ID_AUTOPILOT1
    vendor_id: int = MARV_VENDOR_ID
    product_id: int = MARV_PRODUCT_ID
    version: str = marv_autopilot.__version__
    git_hash: str = field(default_factory=_git_hash)
    uid: int = field(default_factory=uuid.getnode)

    @property
    def banner(self) -> str:
        short = self.git_hash[:8] or "unknown"
        return f"{marv_autopilot.PRODUCT_NAME} {self.version} ({short})"


def base_mode(mode: int, armed: bool) -> int:
    """base_mode flags as ArduPilot Rover sets them (without its STICK_MIXING variant)."""
    flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mode in GUIDED_FLAG_MODES:
        flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
    if mode in MANUAL_FLAG_MODES:
        flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if armed and mode != ModeNumber.INITIALISING:
        flags |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def system_status(mode: int, failsafe: bool) -> int:
    """CRITICAL under any failsafe, CALIBRATING while initialising, STANDBY in HOLD, else ACTIVE."""
    if failsafe:
        return mav.MAV_STATE_CRITICAL
    if mode == ModeNumber.INITIALISING:
        return mav.MAV_STATE_CALIBRATING
    if mode == ModeNumber.HOLD:
        return mav.MAV_STATE_STANDBY
    return mav.MAV_STATE_ACTIVE


def heartbeat(mode: int, armed: bool, failsafe: bool) -> Any:
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode(mode, armed), mode,
        system_status(mode, failsafe), 3)


def _own_version(version: str) -> int:
    parts = [int(p) if p.isdigit() else 0 for p in (version.split(".") + ["0", "0"])[:3]]
    return _version_number(*parts, mav.FIRMWARE_VERSION_TYPE_DEV)


def autopilot_version(identity: Identity) -> Any:
    """AUTOPILOT_VERSION: Rover release number for QGC's decoding, our own ids and hash beside it."""
    hash8 = list(identity.git_hash[:8].encode().ljust(8, b"\0"))
    return mav.MAVLink_autopilot_version_message(
        CAPABILITIES,
        _version_number(*ROVER_VERSION, mav.FIRMWARE_VERSION_TYPE_OFFICIAL),
        _own_version(identity.version), 0, 0,
        hash8, [0] * 8, [0] * 8,
        identity.vendor_id, identity.product_id, identity.uid & 0xFFFFFFFFFFFFFFFF, [0] * 18)


def selectable_modes(implemented: list[int]) -> list[int]:
    """The modes offered in AVAILABLE_MODES: the vehicle's, INITIALISING last (not selectable)."""
    return [m for m in implemented if m != ModeNumber.INITIALISING] + [ModeNumber.INITIALISING]


def available_modes(modes: list[int]) -> list[Any]:
    """One AVAILABLE_MODES per mode, mode_index from 1, as the standard-modes service wants."""
    out = []
    for i, m in enumerate(modes, 1):
        props = mav.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE if m == ModeNumber.INITIALISING else 0
        out.append(mav.MAVLink_available_modes_message(len(modes), i, STANDARD_MODE.get(m, 0), m, props,
                                                      MODE_NAMES[m].encode()))
    return out


def current_mode(mode: int) -> Any:
    return mav.MAVLink_current_mode_message(STANDARD_MODE.get(mode, 0), mode, mode)
