"""Mission items as the MAVLink mission protocol carries them, and their validation.

Items keep MISSION_ITEM_INT semantics (x, y as integers: degE7 for global frames) so that an
upload downloads back bit for bit. Seq 0 of the MISSION type is home, as ArduPilot does.
No I/O here: the protocol lives in ``mavlink``, files in ``marv_autopilot.files.missions``,
persistence in ``marv_autopilot.files.mission_store``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass, replace


class MissionType(enum.IntEnum):
    MISSION = 0
    FENCE = 1
    RALLY = 2


# MAV_CMD numbers the vehicle executes (common.xml)
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TURNS = 18
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_DELAY = 93
CONDITION_DELAY = 112
CONDITION_DISTANCE = 114
CONDITION_YAW = 115
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_SET_HOME = 179
DO_SET_REVERSE = 194
FENCE_RETURN_POINT = 5000
FENCE_POLYGON_INCLUSION = 5001
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
RALLY_POINT = 5100

NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
                          NAV_DELAY})
CONDITION_COMMANDS = frozenset({CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW})
# what the boat executes in AUTO; a MISSION list stores any MAV_CMD, the rest is skipped in flight
MISSION_COMMANDS = NAV_COMMANDS | CONDITION_COMMANDS | {DO_JUMP, DO_CHANGE_SPEED, DO_SET_HOME, DO_SET_REVERSE}
FENCE_COMMANDS = frozenset({FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                            FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION})
RALLY_COMMANDS = frozenset({RALLY_POINT})
ALLOWED_COMMANDS = {MissionType.FENCE: FENCE_COMMANDS, MissionType.RALLY: RALLY_COMMANDS}
# commands whose x/y are a position the boat sails to or sets
POSITIONAL = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME, DO_SET_HOME}
                       | FENCE_COMMANDS | RALLY_COMMANDS)

# MAV_FRAME numbers
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                           FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT})
SUPPORTED_FRAMES = GLOBAL_FRAMES | {FRAME_MISSION}   # for the items the boat executes
MAV_FRAME_COUNT = 23   # MAV_FRAME 0..22 (common.xml): an item the boat only stores may carry any of them
# each float-degree frame (files, legacy MISSION_ITEM) and the degE7 frame a MissionItem holds instead
INT_FRAME = {FRAME_GLOBAL: FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT: FRAME_GLOBAL_RELATIVE_ALT_INT,
             FRAME_GLOBAL_TERRAIN_ALT: FRAME_GLOBAL_TERRAIN_ALT_INT}
FLOAT_FRAME = {v: k for k, v in INT_FRAME.items()}


class MissionError(enum.IntEnum):
    """MAV_MISSION_RESULT values used in MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MISSION_ITEM_INT. ``x``/``y`` are degE7 for global frames."""

    seq: int
    command: int
    frame: int = FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1
    current: int = 0
    mission_type: int = MissionType.MISSION

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "MissionItem":
        return cls(**d)


def waypoint(seq: int, lat: float, lon: float, radius: float = 0.0, hold_s: float = 0.0,
             alt: float = 0.0) -> MissionItem:
    return MissionItem(seq, NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT, param1=hold_s, param2=radius,
                       x=round(lat * 1e7), y=round(lon * 1e7), z=alt)


def change_speed(seq: int, speed: float) -> MissionItem:
    return MissionItem(seq, DO_CHANGE_SPEED, FRAME_MISSION, param1=1.0, param2=speed, param3=-1.0)


def home_item(lat: float, lon: float, alt: float = 0.0) -> MissionItem:
    return MissionItem(0, NAV_WAYPOINT, FRAME_GLOBAL, x=round(lat * 1e7), y=round(lon * 1e7), z=alt)


def position_problem(lat: float, lon: float, null_island_ok: bool = False) -> tuple[MissionError, str] | None:
    """Why (lat, lon) in degrees is no position, as the MISSION_ACK error of its coordinate and a reason.

    The one validity check of a coordinate: mission items and files, the guided go-to, home and
    the MAVLink commands all ask it. (0, 0) is what an unset position looks like, so it is refused
    unless ``null_island_ok`` (an item's home placeholder).
    """
    if not (isinstance(lat, (int, float)) and math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return MissionError.INVALID_PARAM5_X, f"latitude {lat:g} outside -90..90"
    if not (isinstance(lon, (int, float)) and math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return MissionError.INVALID_PARAM6_Y, f"longitude {lon:g} outside -180..180"
    if lat == 0 and lon == 0 and not null_island_ok:
        return MissionError.INVALID_PARAM5_X, "latitude 0, longitude 0 is an unset position"
    return None


def _mav_cmd(command: int):
    from pymavlink.dialects.v20 import common

    entry = common.enums["MAV_CMD"].get(command)
    return entry if entry is not None and entry.name.startswith("MAV_CMD_") else None


def command_name(command: int) -> str:
    """MAV_CMD_... as common.xml names it (pymavlink's enums), else the bare number."""
    entry = _mav_cmd(command)
    return entry.name if entry is not None else f"command {command}"


def is_command(command: int) -> bool:
    """Whether common.xml defines the command: a MISSION list stores any such item, as ArduPilot does."""
    return _mav_cmd(command) is not None


def skip_reason(item: MissionItem) -> str | None:
    """Why AUTO skips this MISSION item in flight (with a STATUSTEXT naming it), or None if the boat executes it."""
    if item.command not in MISSION_COMMANDS:
        return "not executed by this boat"
    if item.command == NAV_DELAY and item.param1 < 0:
        return "NAV_DELAY by time of day is not supported"
    if item.command == DO_SET_REVERSE and item.param1 == 1:
        return "reverse sailing is not supported (the jet steers astern unpredictably)"
    if item.command == DO_CHANGE_SPEED and item.param1 in (2, 3):
        return "a climb or descent speed means nothing to a boat"
    return None


def _named(items: list[MissionItem]) -> str:
    return ", ".join(f"item {item.seq} {command_name(item.command)}" + (f" ({item.command})" if is_command(item.command)
                                                                         else "") for item in items)


def unsupported_items(items: list[MissionItem], mission_type: int = MissionType.MISSION) -> str | None:
    """Every item the vehicle refuses to store, named at once by its seq and command, or None.

    A MISSION list keeps any MAV_CMD (what the boat cannot do is skipped in flight: ``skipped_items``);
    only a number common.xml does not define is refused there. FENCE and RALLY keep their own commands.
    """
    if mission_type == MissionType.MISSION:
        bad = [item for item in items if item.seq != 0 and not is_command(item.command)]
    elif mission_type in ALLOWED_COMMANDS:
        bad = [item for item in items if item.command not in ALLOWED_COMMANDS[MissionType(mission_type)]]
    else:
        return None   # validate_item says the type itself is not supported
    if not bad:
        return None
    return f"{'item' if len(bad) == 1 else f'{len(bad)} items'} not supported: {_named(bad)}"


def skipped_items(items: list[MissionItem]) -> str | None:
    """Every MISSION item AUTO will skip in flight, named at once by its seq and command (a warning), or None."""
    skipped = [item for item in items[1:] if is_command(item.command) and skip_reason(item)]
    if not skipped:
        return None
    return f"{'item' if len(skipped) == 1 else f'{len(skipped)} items'} skipped in flight: {_named(skipped)}"


def has_nav_item(items: list[MissionItem]) -> bool:
    """Whether AUTO has anything to sail: a NAV item after home."""
    return any(item.command in NAV_COMMANDS for item in items[1:])


def validate_item(item: MissionItem, mission_type: int = MissionType.MISSION,
                  check_command: bool = True) -> tuple[MissionError, str] | None:
    """The precise MISSION_ACK error and a reason, or None if the vehicle can store it.

    ``check_command=False`` leaves an unsupported command to ``validate_mission``, which names
    all of them at once (an upload checks each item on arrival, the list at the end). An item the
    boat only stores (a camera, servo or gimbal command) is checked for what makes any item
    malformed: an unknown frame, infinite parameters, a global position out of range; its
    parameters mean nothing to the boat and are kept as sent (NaN included).
    """
    params = (item.param1, item.param2, item.param3, item.param4)
    errors = (MissionError.INVALID_PARAM1, MissionError.INVALID_PARAM2,
              MissionError.INVALID_PARAM3, MissionError.INVALID_PARAM4)
    for value, err in zip(params, errors):
        if isinstance(value, float) and math.isinf(value):
            return err, f"item {item.seq}: infinite parameter"
    if math.isinf(item.z):
        return MissionError.INVALID_PARAM7, f"item {item.seq}: z is not finite"
    if mission_type not in (0, 1, 2):
        return MissionError.UNSUPPORTED, f"mission type {mission_type} not supported"
    is_home = mission_type == MissionType.MISSION and item.seq == 0
    if mission_type == MissionType.MISSION:
        stored_only = not is_home and item.command not in MISSION_COMMANDS
        known = is_home or is_command(item.command)
    else:
        stored_only, known = False, item.command in ALLOWED_COMMANDS[MissionType(mission_type)]
    if not known:   # its parameters mean nothing to this vehicle
        if not check_command:
            return None
        return MissionError.UNSUPPORTED, f"item {item.seq}: {command_name(item.command)} ({item.command}) not supported"
    if not 0 <= item.frame < MAV_FRAME_COUNT or not stored_only and item.frame not in SUPPORTED_FRAMES:
        return MissionError.UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported"
    if stored_only:
        if item.frame in GLOBAL_FRAMES and (item.x or item.y):   # a position it carries must be one
            problem = position_problem(item.x / 1e7, item.y / 1e7)
            if problem:
                return problem[0], f"item {item.seq}: {problem[1]}"
        return None
    if math.isnan(item.z):
        return MissionError.INVALID_PARAM7, f"item {item.seq}: z is not finite"
    positional = is_home or item.command in POSITIONAL
    if positional:
        if item.frame not in GLOBAL_FRAMES:
            return MissionError.UNSUPPORTED_FRAME, f"item {item.seq}: position needs a global frame"
        problem = position_problem(item.x / 1e7, item.y / 1e7, null_island_ok=is_home)
        if problem:
            return problem[0], f"item {item.seq}: {problem[1]}"
    # QGC sends NaN for "unchanged" in NAV items' param3/param4 (e.g. yaw); elsewhere NaN is invalid
    nan_ok = (errors[2], errors[3]) if item.command in NAV_COMMANDS else ()
    for value, err in zip(params, errors):
        if math.isnan(value) and err not in nan_ok:
            return err, f"item {item.seq}: parameter is NaN"
    if item.command == NAV_WAYPOINT and not is_home:
        if item.param1 < 0 or item.param1 > 3600:
            return MissionError.INVALID_PARAM1, f"item {item.seq}: hold time {item.param1} s out of range"
        if item.param2 < 0 or item.param2 > 1000:
            return MissionError.INVALID_PARAM2, f"item {item.seq}: acceptance radius {item.param2} m out of range"
    if item.command == DO_CHANGE_SPEED and not (-2 <= item.param2 <= 20):
        return MissionError.INVALID_PARAM2, f"item {item.seq}: speed {item.param2} m/s out of range"
    if item.command == DO_CHANGE_SPEED and not (-1 <= item.param3 <= 100):
        return MissionError.INVALID_PARAM3, f"item {item.seq}: throttle {item.param3} % out of range"
    if item.command == NAV_LOITER_TURNS and not 0 < item.param1 <= 255:
        return MissionError.INVALID_PARAM1, f"item {item.seq}: {item.param1} turns out of range"
    if item.command == CONDITION_YAW and not 0 <= item.param1 <= 360:
        return MissionError.INVALID_PARAM1, f"item {item.seq}: heading {item.param1} deg out of range"
    if item.command == DO_JUMP and not (item.param1 >= 0 and item.param2 >= -1):
        return MissionError.INVALID_PARAM1, f"item {item.seq}: jump target {item.param1} invalid"
    if item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION) and not item.param1 > 0:
        return MissionError.INVALID_PARAM1, f"item {item.seq}: circle radius must be positive"
    if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION) and not item.param1 >= 3:
        return MissionError.INVALID_PARAM1, f"item {item.seq}: polygon needs at least 3 vertices"
    return None


def validate_mission(items: list[MissionItem], mission_type: int = MissionType.MISSION) -> tuple[MissionError, str] | None:
    """Item-wise validation plus whole-mission checks (sequence, jump targets, every unsupported item)."""
    for i, item in enumerate(items):
        if item.seq != i:
            return MissionError.INVALID_SEQUENCE, f"item {i} has seq {item.seq}"
    unsupported = unsupported_items(items, mission_type)
    if unsupported:
        return MissionError.UNSUPPORTED, unsupported
    for i, item in enumerate(items):
        err = validate_item(item, mission_type)
        if err:
            return err
        if item.command == DO_JUMP and mission_type == MissionType.MISSION and int(item.param1) >= len(items):
            return MissionError.INVALID_PARAM1, f"item {i}: jump to {int(item.param1)} beyond the mission"
    return None
