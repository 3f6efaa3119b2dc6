"""Frame encoding and decoding for the MARV DbW bus.

The project's own DBC (``marv_autopilot/wire/marv.dbc``) is the description; cantools reads it. The frames
sent or read many times a second (cmdSteering 33/34, heartbeats, log1NCU 965, the 1-byte states)
also have precompiled struct codecs, because the lockstep SITL runs at 100x real time and cantools
costs tens of microseconds per frame; tests check them against cantools bit for bit.
"""

from __future__ import annotations

import math
import struct
from functools import lru_cache
from pathlib import Path
from typing import Any

import can
import cantools

DBC_PATH = Path(__file__).with_name("marv.dbc")

def standard_frame(timestamp: float, frame_id: int, data: bytes) -> can.Message:
    """A data frame with an 11-bit id, as every DbW frame is.

    Positional arguments (python-can's documented order) because the SITL builds a few hundred
    of these per simulated second and keyword passing costs twice as much.
    """
    return can.Message(timestamp, frame_id, False, False, False, None, None, data)


# Frame ids (id = 32 * message number + node number).
CMD_STEERING_ACU = 33
CMD_STEERING_RCU = 34
STATUS_12V_AUTO = 35
STATUS_12V_AUTO_TEMP = 39
POWER_ACU = 583
POWER_PDU = 615
CONFIG_NCU = 641
START_SCENARIO = 647
STATE_SCENARIO = 673
RESET_SCENARIO = 679
BUZZER_ACU = 705
BUZZER_OCU = 711
SYSTEM_TIME = 737
LOG_DATA = 743
LOGGING_MARKER = 769
RADAR_CONTROL = 775
LOGGING_STATE = 801
EKF_STATUS = 833
INS_STATUS = 865
NOTIFICATION = 897
SCENARIO_CONFIG = 929
RADAR_STATE = 961
LOG1_PDU = 963
LOG1_TCU = 964
LOG1_NCU = 965
LOG2_PDU = 995
LOG2_TCU = 996
HEARTBEAT = {"ACU": 1281, "RCU": 1282, "PDU": 1283, "TCU": 1284, "NCU": 1285, "UCU": 1286, "OCU": 1287}
HEARTBEAT_UNIT = {v: k for k, v in HEARTBEAT.items()}
OCU_LOOP_TICK = 1319

NODE = {"ACU": 1, "RCU": 2, "PDU": 3, "TCU": 4, "NCU": 5, "UCU": 6, "OCU": 7}

NOTIFICATION_CHARS = 70
NOTIFICATION_FRAMES = 10
SCENARIO_TEXT_CHARS = 7


class CodecError(ValueError):
    """A frame that cannot be encoded or decoded, with the reason."""


@lru_cache(maxsize=4)
def load_database(path: str | Path = DBC_PATH) -> cantools.database.can.Database:
    """The DBC as cantools reads it (strict: overlapping or out-of-frame signals are refused)."""
    return cantools.database.load_file(str(path), strict=True)


def encode(frame_id: int, signals: dict[str, Any]) -> bytes:
    """Encode with cantools (range-checked); CodecError says why a value does not fit."""
    try:
        return bytes(load_database().get_message_by_frame_id(frame_id).encode(signals))
    except KeyError:
        raise CodecError(f"frame id {frame_id} is not in the MARV DBC") from None
    except Exception as exc:  # cantools raises EncodeError, ValueError, OverflowError, KeyError
        raise CodecError(f"cannot encode frame {frame_id}: {exc}") from None


def decode(frame_id: int, data: bytes) -> dict[str, Any]:
    """Decode with cantools; a wrong DLC or unknown id is a CodecError, never a crash."""
    try:
        message = load_database().get_message_by_frame_id(frame_id)
    except KeyError:
        raise CodecError(f"frame id {frame_id} is not in the MARV DBC") from None
    if len(data) != message.length:
        raise CodecError(f"{message.name} ({frame_id}) needs {message.length} bytes, got {len(data)}")
    try:
        return message.decode(bytes(data), decode_choices=False)
    except Exception as exc:
        raise CodecError(f"cannot decode {message.name} ({frame_id}): {exc}") from None


_STEERING = struct.Struct(">HHh")
_LOG1NCU = struct.Struct(">hhhh")


def _raw(value: float, scale: float, lo: int, hi: int, what: str) -> int:
    # cantools 45 turns a scaled value into raw with round() (to nearest, ties to even); so do we.
    if not math.isfinite(value):
        raise CodecError(f"{what} {value} is not finite")
    raw = round(value / scale)
    if not lo <= raw <= hi:
        raise CodecError(f"{what} {value} outside {lo * scale:g}..{hi * scale:g}")
    return raw


def encode_steering(aps_pct: float, rps_pct: float, angle_deg: float) -> bytes:
    """cmdSteering 33/34 payload: APS and RPS 0..100 % and angle (+ port) in 0.01 units."""
    return _STEERING.pack(_raw(aps_pct, 0.01, 0, 10000, "APS %"), _raw(rps_pct, 0.01, 0, 10000, "RPS %"),
                          _raw(angle_deg, 0.01, -32768, 32767, "angle deg"))


def decode_steering(data: bytes) -> tuple[float, float, float]:
    """(APS %, RPS %, angle deg) from a 6-byte cmdSteering payload."""
    if len(data) != 6:
        raise CodecError(f"cmdSteering needs 6 bytes, got {len(data)}")
    aps, rps, angle = _STEERING.unpack(bytes(data))
    return aps * 0.01, rps * 0.01, angle * 0.01


def encode_log1ncu(angle_deg: float, angle_ref_deg: float) -> bytes:
    """log1NCU 965: measured and commanded angle; the two velocity fields are always 0 on the boat."""
    return _LOG1NCU.pack(_raw(angle_deg, 0.01, -32768, 32767, "angle deg"),
                         _raw(angle_ref_deg, 0.01, -32768, 32767, "angle ref deg"), 0, 0)


def decode_log1ncu(data: bytes) -> tuple[float, float]:
    if len(data) != 8:
        raise CodecError(f"log1NCU needs 8 bytes, got {len(data)}")
    angle, ref, _, _ = _LOG1NCU.unpack(bytes(data))
    return angle * 0.01, ref * 0.01


def encode_u8(value: int) -> bytes:
    """A 1-byte unsigned state (35, 39, 583, 615, 647, 673, 679, 705, 711, 743, 775, 801, 865)."""
    if not 0 <= value <= 255:
        raise CodecError(f"value {value} does not fit an unsigned byte")
    return bytes((value,))


def encode_s8(value: int) -> bytes:
    """A 1-byte signed state (769 marker, 833 EKF status, 961 radar)."""
    if not -128 <= value <= 127:
        raise CodecError(f"value {value} does not fit a signed byte")
    return struct.pack(">b", value)


def encode_system_time(seconds_since_midnight: int) -> bytes:
    return struct.pack(">I", seconds_since_midnight % 86400)


def encode_config_ncu(config_type: int, value: int) -> bytes:
    """configNCU 641: type 0 max current, 1 full-step resolution, 2 max acceleration; uint32 value."""
    if config_type not in (0, 1, 2):
        raise CodecError(f"configNCU type {config_type} is not 0, 1 or 2")
    if not 0 <= value <= 0xFFFFFFFF:
        raise CodecError(f"configNCU value {value} does not fit 32 bits")
    return struct.pack(">BI", config_type, value)


def _ascii(text: str) -> bytes:
    return text.encode("ascii", errors="replace")


def scenario_config_frame(scenario_id: int, location: int, text: str) -> bytes:
    """scenarioConfig 929: byte 0 = location << 4 | scenario id, then up to 7 ASCII characters.

    The real ACU silently drops strings of 8 characters or more; here that is a CodecError so
    the caller decides.
    """
    if not 0 <= scenario_id <= 15 or not 0 <= location <= 15:
        raise CodecError(f"scenarioConfig location {location} / scenario {scenario_id} outside 0..15")
    raw = _ascii(text)
    if len(raw) > SCENARIO_TEXT_CHARS:
        raise CodecError(f"scenarioConfig text {text!r} is longer than {SCENARIO_TEXT_CHARS} characters")
    return bytes((location << 4 | scenario_id,)) + raw.ljust(SCENARIO_TEXT_CHARS, b"\0")


def notification_frames(text: str) -> list[bytes]:
    """notificationMessage 897: text padded with spaces to 70 characters in ten 7-character frames."""
    raw = _ascii(text)[:NOTIFICATION_CHARS].ljust(NOTIFICATION_CHARS, b" ")
    return [bytes((i,)) + raw[7 * i:7 * i + 7] for i in range(NOTIFICATION_FRAMES)]


def format_notification(text: str, width: int = 10) -> str:
    """STATUSTEXT -> OCU popup text: upper case, words wrapped to short '#'-separated lines.

    The OCU breaks lines at '#' and its own texts keep lines to about nine characters
    ("REQUEST#TIMED OUT#..."), so words are wrapped at ``width`` and cut if longer.
    """
    lines: list[str] = []
    for word in text.upper().replace("#", " ").split():
        word = word[:width]
        if lines and len(lines[-1]) + 1 + len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    out = ""
    for line in lines:
        if len(out) + len(line) + 1 > NOTIFICATION_CHARS:
            break
        out += line + "#"
    return out
