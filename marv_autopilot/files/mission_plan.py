"""Mission plans as the files hold them: ``MissionPlan`` (mission, fence and rally points), the checks every
format shares, and what ``marv mission check`` reports of a plan.

Items are in MISSION_ITEM_INT semantics (``marv_autopilot.core.mission.items``): seq 0 of ``items`` is home,
global positions are degE7 integers in the ``*_INT`` frames, so that a file, an upload and a download all carry
the same items. Files use the float-degree frames (0, 3, 10) the ground stations write; ``file_item`` maps them
on the way in. One module per format (``marv_course``, ``qgc_wpl``, ``qgc_plan``), ``missions`` picks one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pymap3d

from marv_autopilot.core.mission.checks import Finding, check_distances, check_for_auto, check_skipped
from marv_autopilot.core.mission.items import (
    DO_CHANGE_SPEED, GLOBAL_FRAMES, INT_FRAME, NAV_WAYPOINT, MissionError, MissionItem, home_item, position_problem,
    validate_item, validate_mission,
)


# The thesis course's reference (Gothenburg); also the stand-in where a course's is unknown.
DEFAULT_REFERENCE = (57.6667, 11.8333)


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



def finite(value: object, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where}: {what} {value!r} is not a number")
    if not math.isfinite(value):
        raise MissionFileError(f"{where}: {what} is {value}, not a finite number")
    return float(value)


def check_latlon(lat: float, lon: float, where: str) -> None:
    problem = position_problem(lat, lon, null_island_ok=True)   # (0, 0) items: validate_item refuses them
    if problem:
        raise MissionFileError(f"{where}: {problem[1]}")


def check_reference(reference: tuple[float, float], where: str = "reference") -> tuple[float, float]:
    """The reference as floats, or MissionFileError if it is not a position."""
    if len(reference) != 2:
        raise MissionFileError(f"{where}: expected LAT,LON")
    lat = finite(reference[0], "latitude", where)
    lon = finite(reference[1], "longitude", where)
    check_latlon(lat, lon, where)
    return lat, lon


def validated(items: list[MissionItem], mission_type: int, where: list[str], source: str) -> list[MissionItem]:
    """Run the vehicle's own acceptance checks so a file that loads is a mission that uploads."""
    for item, loc in zip(items, where):
        err = validate_item(item, mission_type, check_command=False)
        if err:
            raise MissionFileError(f"{loc}: {err[1]}")
    err = validate_mission(items, mission_type)  # whole-mission checks (every unsupported item); names the items
    if err:
        raise MissionFileError(f"{source}: {err[1]}")
    return items


def to_x(value: float, frame: int) -> int:
    return round(value * 1e7) if frame in GLOBAL_FRAMES else round(value)


def from_x(value: int, frame: int) -> float:
    return value / 1e7 if frame in GLOBAL_FRAMES else float(value)


def file_item(seq: int, command: int, frame: int, params: list[float], autocontinue: int, current: int,
          mission_type: int, where: str) -> MissionItem:
    """An item from file values (float degrees in a file frame)."""
    if autocontinue not in (0, 1) or current not in (0, 1):
        raise MissionFileError(f"{where}: autocontinue and current must be 0 or 1, are {autocontinue} and {current}")
    frame = INT_FRAME.get(frame, frame)
    p5 = finite(params[4], "param5/latitude", where)
    p6 = finite(params[5], "param6/longitude", where)
    if frame in GLOBAL_FRAMES:
        check_latlon(p5, p6, where)
    elif max(abs(p5), abs(p6)) >= 2 ** 31:
        raise MissionFileError(f"{where}: param5/param6 ({p5:g}, {p6:g}) do not fit MISSION_ITEM_INT")
    return MissionItem(seq, command, frame, params[0], params[1], params[2], params[3],
                       to_x(p5, frame), to_x(p6, frame), params[6], autocontinue, current, mission_type)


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
