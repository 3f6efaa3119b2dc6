"""Mission files: QGroundControl ``.plan``, QGC WPL 110 text and the MARV course CSV.

Every format is parsed from text into a ``MissionPlan`` and formatted back to text by pure
functions; only ``load_mission`` / ``save_mission`` touch the file system. Items come out in
MISSION_ITEM_INT semantics (``marv_autopilot.mission``): seq 0 of ``items`` is home, global
positions are degE7 integers in the ``*_INT`` frames, so that a file, an upload and a download
all carry the same items. Files use the float-degree frames (0, 3, 10) the ground stations
write; the frames are mapped on the way in and out.

MARV course CSV (MARV-ROS ``*_export.csv``): no header, one waypoint a row,
``north_m, east_m, leg_speed_mps, acceptance_radius_m`` in local NED about a reference
position; the speed applies to the leg that *ends* at the waypoint. A course becomes a
DO_CHANGE_SPEED wherever the leg speed changes (always before the first waypoint), followed
by the NAV_WAYPOINT with the acceptance radius in param2. A DO item between two waypoints
runs once the first is reached, so it governs exactly the leg the CSV gives it to; emitting
it only on a change keeps the mission as short as a planner would draw it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import pymap3d

from marv_autopilot.mission import (
    DO_CHANGE_SPEED, DO_JUMP, FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION, FENCE_RETURN_POINT, FLOAT_FRAME, FRAME_GLOBAL, FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT, GLOBAL_FRAMES, INT_FRAME, NAV_WAYPOINT, RALLY_POINT, MissionError,
    MissionItem, MissionType, change_speed, command_name, home_item, position_problem, validate_item,
    validate_mission, waypoint,
)
from marv_autopilot.mission_checks import Finding, check_distances, check_for_auto, check_skipped
from marv_autopilot.storage import atomic_write_text

# The thesis course's reference (Gothenburg); also the stand-in where a course's is unknown.
DEFAULT_REFERENCE = (57.6667, 11.8333)

# Reference positions of the MARV-ROS courses whose origin is known (marv-ros-courses/README.md).
COURSE_REFERENCES: dict[str, tuple[float, float]] = {
    "test_export.csv": (57.6667, 11.8333),
    "test_ockero_export.csv": (57.725028, 11.649762),
    "sok_export.csv": (57.76027778, 16.68234722),
    "sok2_export.csv": (57.76027778, 16.68234722),
}

# Course offsets are local; anything farther is a unit or column mistake, not a course.
MAX_COURSE_OFFSET_M = 100_000.0
MAX_LEG_SPEED = 20.0
MAX_RADIUS = 1000.0


_PLAN_FIRMWARE = 3   # MAV_AUTOPILOT_ARDUPILOTMEGA: the identity the boat presents
_PLAN_VEHICLE = 11   # MAV_TYPE_SURFACE_BOAT
_WPL_EXTENSIONS = (".waypoints", ".txt", ".mission", ".wpl")


class MissionFileError(ValueError):
    """A mission file that cannot be read or written, with where and why."""


@dataclass
class MissionPlan:
    """A mission with its fence and rally points, as one file holds them.

    ``items[0]`` is home (ArduPilot convention) and always equals ``home``; ``reference`` is the
    origin of the local NED frame a course CSV is expressed in, when the plan came from or is
    meant for one.
    """

    home: tuple[float, float, float]
    items: list[MissionItem] = field(default_factory=list)
    fence: list[MissionItem] = field(default_factory=list)
    rally: list[MissionItem] = field(default_factory=list)
    reference: tuple[float, float] | None = None
    cruise_speed: float | None = None
    note: str = ""

    def __post_init__(self) -> None:
        home = home_item(*self.home)
        if not self.items:
            self.items = [home]
        elif (self.items[0].x, self.items[0].y) != (home.x, home.y):
            raise ValueError("items[0] must be the home position")

    def waypoints(self) -> list[MissionItem]:
        """The NAV_WAYPOINT items after home: the points the boat must reach."""
        return [it for it in self.items[1:] if it.command == NAV_WAYPOINT]


# --- shared checks ----------------------------------------------------------------------

def _finite(value: object, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where}: {what} {value!r} is not a number")
    if not math.isfinite(value):
        raise MissionFileError(f"{where}: {what} is {value}, not a finite number")
    return float(value)


def _check_latlon(lat: float, lon: float, where: str) -> None:
    problem = position_problem(lat, lon, null_island_ok=True)   # (0, 0) items: validate_item refuses them
    if problem:
        raise MissionFileError(f"{where}: {problem[1]}")


def check_reference(reference: tuple[float, float], where: str = "reference") -> tuple[float, float]:
    """The reference as floats, or MissionFileError if it is not a position."""
    if len(reference) != 2:
        raise MissionFileError(f"{where}: expected LAT,LON")
    lat = _finite(reference[0], "latitude", where)
    lon = _finite(reference[1], "longitude", where)
    _check_latlon(lat, lon, where)
    return lat, lon


def _validated(items: list[MissionItem], mission_type: int, where: list[str], source: str) -> list[MissionItem]:
    """Run the vehicle's own acceptance checks so a file that loads is a mission that uploads."""
    for item, loc in zip(items, where):
        err = validate_item(item, mission_type, check_command=False)
        if err:
            raise MissionFileError(f"{loc}: {err[1]}")
    err = validate_mission(items, mission_type)  # whole-mission checks (every unsupported item); names the items
    if err:
        raise MissionFileError(f"{source}: {err[1]}")
    return items


def _to_x(value: float, frame: int) -> int:
    return round(value * 1e7) if frame in GLOBAL_FRAMES else round(value)


def _from_x(value: int, frame: int) -> float:
    return value / 1e7 if frame in GLOBAL_FRAMES else float(value)


def _item(seq: int, command: int, frame: int, params: list[float], autocontinue: int, current: int,
          mission_type: int, where: str) -> MissionItem:
    """An item from file values (float degrees in a file frame)."""
    if autocontinue not in (0, 1) or current not in (0, 1):
        raise MissionFileError(f"{where}: autocontinue and current must be 0 or 1, are {autocontinue} and {current}")
    frame = INT_FRAME.get(frame, frame)
    p5 = _finite(params[4], "param5/latitude", where)
    p6 = _finite(params[5], "param6/longitude", where)
    if frame in GLOBAL_FRAMES:
        _check_latlon(p5, p6, where)
    elif max(abs(p5), abs(p6)) >= 2 ** 31:
        raise MissionFileError(f"{where}: param5/param6 ({p5:g}, {p6:g}) do not fit MISSION_ITEM_INT")
    return MissionItem(seq, command, frame, params[0], params[1], params[2], params[3],
                       _to_x(p5, frame), _to_x(p6, frame), params[6], autocontinue, current, mission_type)


# --- MARV course CSV ---------------------------------------------------------------------

def parse_course_csv(text: str, reference: tuple[float, float], source: str = "<course>") -> MissionPlan:
    """A MARV course about ``reference`` as a plan whose home is the reference (the boat starts there)."""
    lat0, lon0 = check_reference(reference, f"{source}: reference")
    items = [home_item(lat0, lon0)]
    where = [f"{source}: reference"]
    speed = None
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        loc = f"{source}:{lineno}"
        fields = [f.strip() for f in line.split(",")]
        if len(fields) == 5 and fields[4] == "":
            fields = fields[:4]
        if len(fields) != 4:
            raise MissionFileError(f"{loc}: expected 4 fields 'north_m, east_m, leg_speed_mps, "
                                   f"acceptance_radius_m', got {len(fields)}")
        values = []
        for name, value in zip(("north", "east", "leg speed", "acceptance radius"), fields):
            try:
                number = float(value)
            except ValueError:
                raise MissionFileError(f"{loc}: {name} {value!r} is not a number") from None
            values.append(_finite(number, name, loc))
        north, east, leg_speed, radius = values
        if max(abs(north), abs(east)) > MAX_COURSE_OFFSET_M:
            raise MissionFileError(f"{loc}: offset ({north:g}, {east:g}) m is more than "
                                   f"{MAX_COURSE_OFFSET_M:g} m from the reference")
        if not 0.0 < leg_speed <= MAX_LEG_SPEED:
            raise MissionFileError(f"{loc}: leg speed {leg_speed:g} m/s outside (0, {MAX_LEG_SPEED:g}]")
        if not 0.0 < radius <= MAX_RADIUS:
            raise MissionFileError(f"{loc}: acceptance radius {radius:g} m outside (0, {MAX_RADIUS:g}]")
        if leg_speed != speed:
            items.append(change_speed(len(items), leg_speed))
            where.append(loc)
            speed = leg_speed
        lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, lat0, lon0, 0.0)
        items.append(waypoint(len(items), float(lat), float(lon), radius=radius))
        where.append(loc)
    if len(items) == 1:
        raise MissionFileError(f"{source}: no waypoints")
    _validated(items, MissionType.MISSION, where, source)
    return MissionPlan((lat0, lon0, 0.0), items, reference=(lat0, lon0))


def format_course_csv(plan: MissionPlan, reference: tuple[float, float] | None = None) -> str:
    """The plan's waypoints as a MARV course about ``reference`` (default: the plan's reference, else home).

    Refuses what a course cannot say (other commands, fences, rally points, a waypoint without
    a speed or radius) instead of dropping it.
    """
    ref = reference or plan.reference or plan.home[:2]
    lat0, lon0 = check_reference(ref)
    if (lat0, lon0) == (0.0, 0.0):
        raise MissionFileError("a course CSV needs a reference position (--ref LAT,LON)")
    if plan.fence or plan.rally:
        raise MissionFileError("a course CSV holds no fence or rally points; write a .plan instead")
    speed = plan.cruise_speed if plan.cruise_speed and plan.cruise_speed > 0 else None
    rows = []
    for item in plan.items[1:]:
        if item.command == DO_CHANGE_SPEED:
            if item.param2 > 0:
                speed = item.param2
            continue
        if item.command != NAV_WAYPOINT or item.param1 != 0:
            raise MissionFileError(f"item {item.seq}: {command_name(item.command)} ({item.command})"
                                   f"{' with a hold time' if item.command == NAV_WAYPOINT else ''}"
                                   " cannot be written as a MARV course")
        if speed is None:
            raise MissionFileError(f"item {item.seq}: no leg speed; add a DO_CHANGE_SPEED before it")
        if not item.param2 > 0:
            raise MissionFileError(f"item {item.seq}: no acceptance radius (param2 = 0); give one with --radius R")
        north, east, _ = pymap3d.geodetic2ned(item.lat, item.lon, 0.0, lat0, lon0, 0.0)
        rows.append(f"{float(north):.3f},{float(east):.3f},{speed:g},{item.param2:g}")
    if not rows:
        raise MissionFileError("the mission has no waypoints")
    return "\n".join(rows) + "\n"


# --- QGC WPL 110 / 100 -------------------------------------------------------------------

# QGC WPL 100 action codes, as pymavlink maps them
_WPL100_COMMANDS = {2: 22, 3: 20, 4: 21, 24: 22, 25: NAV_WAYPOINT, 26: 21, 27: 17}


def _int_field(value: str, name: str, where: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise MissionFileError(f"{where}: {name} {value!r} is not an integer") from None


def _float_field(value: str, name: str, where: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise MissionFileError(f"{where}: {name} {value!r} is not a number") from None


def parse_wpl(text: str, source: str = "<waypoints>") -> MissionPlan:
    """A QGC WPL 110 (or legacy 100) file; row 0 is home, as ArduPilot and Mission Planner write it."""
    lines = text.splitlines()
    start = next((i for i, raw in enumerate(lines) if raw.strip() and not raw.startswith("#")), None)
    header = lines[start].strip() if start is not None else ""
    if header not in ("QGC WPL 110", "QGC WPL 100"):
        raise MissionFileError(f"{source}:{(start or 0) + 1}: expected 'QGC WPL 110' header, got {header[:40]!r}")
    v100 = header.endswith("100")
    items: list[MissionItem] = []
    where: list[str] = []
    home = None
    for lineno in range(start + 2, len(lines) + 1):
        line = lines[lineno - 1].strip()
        if not line or line.startswith("#"):
            continue
        loc = f"{source}:{lineno}"
        f = line.split()
        if len(f) != (13 if v100 else 12):
            raise MissionFileError(f"{loc}: expected {13 if v100 else 12} fields, got {len(f)}")
        if v100:  # seq frame action p3 p4 p1 p2 current lon lat alt - autocontinue
            seq, frame, command = (_int_field(f[i], n, loc) for i, n in ((0, "index"), (1, "frame"), (2, "action")))
            current, autocontinue = _int_field(f[7], "current", loc), _int_field(f[12], "autocontinue", loc)
            p3, p4, p1, p2, lon, lat, alt = (_float_field(f[i], n, loc) for i, n in (
                (3, "param3"), (4, "param4"), (5, "param1"), (6, "param2"), (8, "longitude"), (9, "latitude"),
                (10, "altitude")))
            if command not in _WPL100_COMMANDS:
                raise MissionFileError(f"{loc}: unknown QGC WPL 100 action {command}")
            command = _WPL100_COMMANDS[command]
        else:  # index current frame command p1 p2 p3 p4 lat lon alt autocontinue
            seq, current, frame, command = (_int_field(f[i], n, loc) for i, n in (
                (0, "index"), (1, "current"), (2, "frame"), (3, "command")))
            p1, p2, p3, p4, lat, lon, alt = (_float_field(f[i], n, loc) for i, n in (
                (4, "param1"), (5, "param2"), (6, "param3"), (7, "param4"), (8, "latitude"), (9, "longitude"),
                (10, "altitude")))
            autocontinue = _int_field(f[11], "autocontinue", loc)
        if seq != len(items):
            raise MissionFileError(f"{loc}: index {seq} out of sequence, expected {len(items)}")
        if home is None:
            lat, lon, alt = (_finite(v, n, loc) for v, n in ((lat, "latitude"), (lon, "longitude"), (alt, "altitude")))
            _check_latlon(lat, lon, loc)
            home = (lat, lon, alt)
            items.append(home_item(*home))
        else:
            items.append(_item(seq, command, frame, [p1, p2, p3, p4, lat, lon, alt], autocontinue, current,
                               MissionType.MISSION, loc))
        where.append(loc)
    if home is None:
        raise MissionFileError(f"{source}: no home row (row 0)")
    _validated(items, MissionType.MISSION, where, source)
    return MissionPlan(home, items)


def _num(value: float) -> str:
    return repr(float(value))


def format_wpl(plan: MissionPlan) -> str:
    """QGC WPL 110 as MAVProxy's ``wp load`` and Mission Planner read it (tab separated, row 0 home)."""
    if plan.fence or plan.rally:
        raise MissionFileError("QGC WPL holds no fence or rally points; write a .plan instead")
    lines = ["QGC WPL 110"]
    for item in plan.items:
        frame = FLOAT_FRAME.get(item.frame, item.frame)
        lat, lon = _from_x(item.x, item.frame), _from_x(item.y, item.frame)
        pos = (f"{lat:.7f}", f"{lon:.7f}") if item.frame in GLOBAL_FRAMES else (_num(lat), _num(lon))
        lines.append("\t".join([str(item.seq), str(item.current), str(frame), str(item.command),
                                *(_num(p) for p in (item.param1, item.param2, item.param3, item.param4)),
                                *pos, _num(item.z), str(item.autocontinue)]))
    return "\n".join(lines) + "\n"


# --- QGroundControl .plan ----------------------------------------------------------------

def _get(d: object, key: str, kind: type | tuple[type, ...], where: str, default: object = ...) -> object:
    if not isinstance(d, dict):
        raise MissionFileError(f"{where}: expected a JSON object")
    if key not in d:
        if default is ...:
            raise MissionFileError(f"{where}: missing '{key}'")
        return default
    value = d[key]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
        raise MissionFileError(f"{where}.{key}: unexpected value {value!r}")
    return value


def _coord(value: object, n: int, where: str) -> list[float]:
    """[lat, lon(, alt)] from JSON (null altitude means 0)."""
    if not isinstance(value, list) or len(value) not in (n, 2):
        raise MissionFileError(f"{where}: expected [lat, lon{', alt' if n == 3 else ''}]")
    values = [0.0 if (i == 2 and v is None) else _finite(v, ("latitude", "longitude", "altitude")[i], where)
              for i, v in enumerate(value)]
    _check_latlon(values[0], values[1], where)
    return values + [0.0] * (n - len(values))


def parse_plan(text: str, source: str = "<plan>") -> MissionPlan:
    """A QGroundControl plan (mission version 2, geoFence, rallyPoints); QGC's nulls become NaN."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{source}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    except RecursionError:
        raise MissionFileError(f"{source}: JSON nested too deeply") from None
    if _get(doc, "fileType", str, source) != "Plan":
        raise MissionFileError(f"{source}: fileType is not 'Plan'")
    mission = _get(doc, "mission", dict, source)
    if _get(mission, "version", int, f"{source}: mission") != 2:
        raise MissionFileError(f"{source}: mission version {mission['version']} not supported (2 is)")
    home = _coord(_get(mission, "plannedHomePosition", list, f"{source}: mission"), 3,
                  f"{source}: mission.plannedHomePosition")
    items = [home_item(*home)]
    where = [f"{source}: mission.plannedHomePosition"]
    raw_items = _get(mission, "items", list, f"{source}: mission")
    jump_ids: dict[int, int] = {}
    for raw in raw_items:   # named by the seq each gets (home is 0), the numbering the vehicle reports
        loc = f"{source}: item {len(items)}"
        kind = _get(raw, "type", str, loc)
        if kind != "SimpleItem":
            name = raw.get("complexItemType", kind)
            raise MissionFileError(f"{loc}: {name} items are not supported; use simple waypoints")
        params = _get(raw, "params", list, loc)
        if len(params) != 7:
            raise MissionFileError(f"{loc}: params must have 7 values, has {len(params)}")
        values = []
        for k, p in enumerate(params):
            if p is None:
                values.append(math.nan)
            elif isinstance(p, bool) or not isinstance(p, (int, float)):
                raise MissionFileError(f"{loc}: param{k + 1} {p!r} is not a number")
            else:
                values.append(float(p))
        command = _get(raw, "command", int, loc)
        frame = _get(raw, "frame", int, loc)
        autocontinue = int(_get(raw, "autoContinue", (bool, int), loc, True))
        jump_id = _get(raw, "doJumpId", int, loc, len(items))
        jump_ids[jump_id] = len(items)
        items.append(_item(len(items), command, frame, values, autocontinue, 0, MissionType.MISSION, loc))
        where.append(source)   # validate_item's reasons begin "item N:" already
    for n, item in enumerate(items):  # QGC's DO_JUMP names the doJumpId, the vehicle wants the seq
        if item.command == DO_JUMP and n > 0:
            target = item.param1
            if not (math.isfinite(target) and int(target) in jump_ids):
                raise MissionFileError(f"{source}: item {n}: DO_JUMP to doJumpId {target:g}, which no item has")
            items[n] = replace(item, param1=float(jump_ids[int(target)]))
    _validated(items, MissionType.MISSION, where, source)

    fence, fence_where = _parse_fence(doc.get("geoFence"), source)
    rally, rally_where = _parse_rally(doc.get("rallyPoints"), source)
    _validated(fence, MissionType.FENCE, fence_where, source)
    _validated(rally, MissionType.RALLY, rally_where, source)

    cruise = mission.get("cruiseSpeed")
    cruise = (float(cruise) if isinstance(cruise, (int, float)) and not isinstance(cruise, bool)
              and math.isfinite(cruise) and cruise > 0 else None)
    marv = doc.get("marv") if isinstance(doc.get("marv"), dict) else {}
    reference = None
    if marv.get("reference") is not None:
        reference = tuple(_coord(marv["reference"], 2, f"{source}: marv.reference"))
    note = marv.get("note") if isinstance(marv.get("note"), str) else ""
    return MissionPlan(tuple(home), items, fence, rally, reference, cruise, note)


def _parse_fence(geofence: object, source: str) -> tuple[list[MissionItem], list[str]]:
    items: list[MissionItem] = []
    where: list[str] = []
    if geofence is None:
        return items, where
    loc = f"{source}: geoFence"

    def add(command: int, p1: float, lat: float, lon: float, at: str) -> None:
        items.append(MissionItem(len(items), command, FRAME_GLOBAL_INT, param1=p1, x=round(lat * 1e7),
                                 y=round(lon * 1e7), mission_type=MissionType.FENCE))
        where.append(at)

    for i, poly in enumerate(_get(geofence, "polygons", list, loc, [])):
        at = f"{loc}.polygons[{i}]"
        inclusion = _get(poly, "inclusion", bool, at, True)
        vertices = _get(poly, "polygon", list, at)
        if len(vertices) < 3:
            raise MissionFileError(f"{at}: a polygon needs at least 3 vertices, has {len(vertices)}")
        for k, vertex in enumerate(vertices):
            lat, lon, _ = _coord(vertex, 3, f"{at}.polygon[{k}]")
            add(FENCE_POLYGON_INCLUSION if inclusion else FENCE_POLYGON_EXCLUSION, float(len(vertices)), lat, lon, at)
    for i, circ in enumerate(_get(geofence, "circles", list, loc, [])):
        at = f"{loc}.circles[{i}]"
        inclusion = _get(circ, "inclusion", bool, at, True)
        circle = _get(circ, "circle", dict, at)
        lat, lon, _ = _coord(_get(circle, "center", list, at), 3, f"{at}.circle.center")
        radius = _finite(_get(circle, "radius", (int, float), f"{at}.circle"), "radius", f"{at}.circle")
        add(FENCE_CIRCLE_INCLUSION if inclusion else FENCE_CIRCLE_EXCLUSION, radius, lat, lon, at)
    if geofence.get("breachReturn") is not None:
        lat, lon, alt = _coord(geofence["breachReturn"], 3, f"{loc}.breachReturn")
        add(FENCE_RETURN_POINT, 0.0, lat, lon, f"{loc}.breachReturn")
        items[-1] = replace(items[-1], z=alt)
    return items, where


def _parse_rally(rally: object, source: str) -> tuple[list[MissionItem], list[str]]:
    items: list[MissionItem] = []
    where: list[str] = []
    if rally is None:
        return items, where
    for i, point in enumerate(_get(rally, "points", list, f"{source}: rallyPoints", [])):
        at = f"{source}: rallyPoints.points[{i}]"
        lat, lon, alt = _coord(point, 3, at)
        items.append(MissionItem(i, RALLY_POINT, FRAME_GLOBAL_RELATIVE_ALT_INT, x=round(lat * 1e7),
                                 y=round(lon * 1e7), z=alt, mission_type=MissionType.RALLY))
        where.append(at)
    return items, where


def _json_num(value: float) -> float | None:
    return None if math.isnan(value) else value


def format_plan(plan: MissionPlan) -> str:
    """The plan as QGroundControl writes it (home as plannedHomePosition, not as an item)."""
    items = []
    for item in plan.items[1:]:
        frame = FLOAT_FRAME.get(item.frame, item.frame)
        params = [item.param1, item.param2, item.param3, item.param4,
                  _from_x(item.x, item.frame), _from_x(item.y, item.frame), item.z]
        items.append({
            "AMSLAltAboveTerrain": None,
            "Altitude": item.z,
            "AltitudeMode": 2 if frame == FRAME_GLOBAL else 1,
            "autoContinue": bool(item.autocontinue),
            "command": item.command,
            "doJumpId": item.seq,
            "frame": frame,
            "params": [_json_num(p) for p in params],
            "type": "SimpleItem",
        })
    lat, lon, alt = plan.home
    doc: dict = {
        "fileType": "Plan",
        "geoFence": _format_fence(plan.fence),
        "groundStation": "MARV Autopilot",
        "mission": {
            "cruiseSpeed": plan.cruise_speed if plan.cruise_speed else _first_speed(plan),
            "firmwareType": _PLAN_FIRMWARE,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 1,
            "items": items,
            "plannedHomePosition": [lat, lon, alt],
            "vehicleType": _PLAN_VEHICLE,
            "version": 2,
        },
        "rallyPoints": {"points": [[it.lat, it.lon, it.z] for it in plan.rally], "version": 2},
        "version": 1,
    }
    if plan.reference is not None or plan.note:
        doc["marv"] = {"reference": list(plan.reference) if plan.reference else None, "note": plan.note}
    return json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n"


def _first_speed(plan: MissionPlan) -> float:
    """QGC wants a cruise speed; the first leg's is the honest one when the plan gives none."""
    speeds = [it.param2 for it in plan.items if it.command == DO_CHANGE_SPEED and it.param2 > 0]
    return speeds[0] if speeds else 5.0


def _format_fence(fence: list[MissionItem]) -> dict:
    polygons, circles, breach = [], [], None
    i = 0
    while i < len(fence):
        item = fence[i]
        if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = int(item.param1)
            vertices = fence[i:i + n]
            if len(vertices) != n or any(v.command != item.command for v in vertices):
                raise MissionFileError(f"fence item {item.seq}: polygon of {n} vertices is incomplete")
            polygons.append({"inclusion": item.command == FENCE_POLYGON_INCLUSION,
                             "polygon": [[v.lat, v.lon] for v in vertices], "version": 1})
            i += n
            continue
        if item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            circles.append({"circle": {"center": [item.lat, item.lon], "radius": item.param1},
                            "inclusion": item.command == FENCE_CIRCLE_INCLUSION, "version": 1})
        elif item.command == FENCE_RETURN_POINT:
            breach = [item.lat, item.lon, item.z]
        else:
            raise MissionFileError(f"fence item {item.seq}: command {item.command} is not a fence item")
        i += 1
    fence_doc: dict = {"circles": circles, "polygons": polygons, "version": 2}
    if breach:
        fence_doc["breachReturn"] = breach
    return fence_doc


def check_plan(plan: MissionPlan, warn_m: float, max_m: float) -> list[Finding]:
    """What the vehicle would warn about or refuse in the plan's mission: nothing to sail, legs too long."""
    empty = check_for_auto(plan.items)
    found = [Finding(0, MissionError.DENIED, empty, refuse=True)] if empty else []
    return found + check_skipped(plan.items) + check_distances(plan.items, plan.home[:2], warn_m, max_m)


def describe(plan: MissionPlan) -> dict:
    """What a person checks before a run: counts, speeds, radii, and the length and time of the course."""
    speed = plan.cruise_speed
    length = duration = 0.0
    prev = plan.home[:2]
    speeds, radii = set(), set()
    timed = True
    for item in plan.items[1:]:
        if item.command == DO_CHANGE_SPEED and item.param2 > 0:
            speed = item.param2
            speeds.add(speed)
        elif item.command == NAV_WAYPOINT:
            north, east, _ = pymap3d.geodetic2ned(item.lat, item.lon, 0.0, prev[0], prev[1], 0.0)
            leg = math.hypot(float(north), float(east))
            length += leg
            if speed:
                duration += leg / speed
            else:
                timed = False
            radii.add(item.param2)
            prev = (item.lat, item.lon)
    return {
        "home": list(plan.home),
        "reference": list(plan.reference) if plan.reference else None,
        "note": plan.note,
        "items": len(plan.items),
        "waypoints": len(plan.waypoints()),
        "speed_changes": sum(1 for it in plan.items if it.command == DO_CHANGE_SPEED),
        "speeds_mps": sorted(speeds),
        "radii_m": sorted(radii),
        "length_m": round(length, 1),
        "time_at_leg_speeds_s": round(duration, 1) if timed else None,
        "fence_items": len(plan.fence),
        "rally_points": len(plan.rally),
    }


# --- files ------------------------------------------------------------------------------

def detect_format(text: str, name: str = "") -> str:
    """'plan', 'wpl' or 'csv': by content first, then by the file name's extension."""
    stripped = text.lstrip()
    if stripped.startswith("{"):
        return "plan"
    first = next((ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")), "")
    if first.startswith("QGC WPL"):
        return "wpl"
    suffix = Path(name).suffix.lower()
    if suffix == ".plan":
        return "plan"
    if suffix in _WPL_EXTENSIONS:
        return "wpl"
    return "csv"


def parse_mission(text: str, name: str = "<mission>", reference: tuple[float, float] | None = None) -> MissionPlan:
    """Any of the three formats; a course CSV needs ``reference`` unless its name is a known course."""
    kind = detect_format(text, name)
    if kind == "plan":
        return parse_plan(text, name)
    if kind == "wpl":
        return parse_wpl(text, name)
    reference = reference or COURSE_REFERENCES.get(Path(name).name)
    if reference is None:
        raise MissionFileError(f"{name}: a MARV course CSV is relative to a reference position; "
                               "give it (--ref LAT,LON)")
    plan = parse_course_csv(text, reference, name)
    plan.note = f"MARV course {Path(name).name} about {plan.reference[0]} N, {plan.reference[1]} E"
    return plan


def format_mission(plan: MissionPlan, name: str, reference: tuple[float, float] | None = None) -> str:
    """Text for ``name``'s format, chosen by its extension (.plan, .csv, else QGC WPL 110)."""
    suffix = Path(name).suffix.lower()
    if suffix == ".plan":
        return format_plan(plan)
    if suffix == ".csv":
        return format_course_csv(plan, reference)
    if suffix in _WPL_EXTENSIONS:
        return format_wpl(plan)
    raise MissionFileError(f"{name}: unknown mission file type (use .plan, .waypoints or .csv)")


def load_mission(path: str | Path, reference: tuple[float, float] | None = None) -> MissionPlan:
    """Read a mission file of any supported format; MissionFileError says what and where if it is bad."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise MissionFileError(f"{path}: not a text file") from None
    except OSError as exc:
        raise MissionFileError(f"{path}: {exc.strerror}") from None
    return parse_mission(text, str(path), reference)


def save_mission(plan: MissionPlan, path: str | Path, reference: tuple[float, float] | None = None) -> None:
    """Write ``plan`` atomically in the format of ``path``'s extension."""
    atomic_write_text(Path(path), format_mission(plan, str(path), reference))
