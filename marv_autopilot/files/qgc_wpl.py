"""QGC WPL 110 (and legacy 100) text files, as ArduPilot, Mission Planner and MAVProxy write them."""

from __future__ import annotations

from marv_autopilot.core.mission.items import (
    FLOAT_FRAME, GLOBAL_FRAMES, NAV_WAYPOINT, MissionItem, MissionType, home_item,
)
from marv_autopilot.files.mission_plan import (
    MissionFileError, MissionPlan, check_latlon, file_item, finite, from_x, validated,
)


WPL_EXTENSIONS = (".waypoints", ".txt", ".mission", ".wpl")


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
            lat, lon, alt = (finite(v, n, loc) for v, n in ((lat, "latitude"), (lon, "longitude"), (alt, "altitude")))
            check_latlon(lat, lon, loc)
            home = (lat, lon, alt)
            items.append(home_item(*home))
        else:
            items.append(file_item(seq, command, frame, [p1, p2, p3, p4, lat, lon, alt], autocontinue, current,
                               MissionType.MISSION, loc))
        where.append(loc)
    if home is None:
        raise MissionFileError(f"{source}: no home row (row 0)")
    validated(items, MissionType.MISSION, where, source)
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
        lat, lon = from_x(item.x, item.frame), from_x(item.y, item.frame)
        pos = (f"{lat:.7f}", f"{lon:.7f}") if item.frame in GLOBAL_FRAMES else (_num(lat), _num(lon))
        lines.append("\t".join([str(item.seq), str(item.current), str(frame), str(item.command),
                                *(_num(p) for p in (item.param1, item.param2, item.param3, item.param4)),
                                *pos, _num(item.z), str(item.autocontinue)]))
    return "\n".join(lines) + "\n"
