"""The MARV course CSV (MARV-ROS ``*_export.csv``).

MARV course CSV (MARV-ROS ``*_export.csv``): no header, one waypoint a row,
``north_m, east_m, leg_speed_mps, acceptance_radius_m`` in local NED about a reference
position; the speed applies to the leg that *ends* at the waypoint. A course becomes a
DO_CHANGE_SPEED wherever the leg speed changes (always before the first waypoint), followed
by the NAV_WAYPOINT with the acceptance radius in param2. A DO item between two waypoints
runs once the first is reached, so it governs exactly the leg the CSV gives it to; emitting
it only on a change keeps the mission as short as a planner would draw it.
"""

from __future__ import annotations

import pymap3d

from marv_autopilot.core.mission.items import (
    DO_CHANGE_SPEED, NAV_WAYPOINT, MissionType, change_speed, command_name, home_item, waypoint,
)
from marv_autopilot.files.mission_plan import MissionFileError, MissionPlan, check_reference, finite, validated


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
            values.append(finite(number, name, loc))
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
    validated(items, MissionType.MISSION, where, source)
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
