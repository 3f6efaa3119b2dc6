"""What an operator wants checked in a mission before the boat sails it: nothing to sail, legs too long.

Pure (no I/O): the vehicle, the MAVLink upload, ``marv mission check`` and ``marv sitl`` all
ask these and report the findings their own way (STATUSTEXT and NACK, or a line on the terminal).

A leg is what the sequencer sails, jumps followed, starting from home; a point's distance from
home counts too. Beyond ``MARV_LEG_WARN`` it is worth a warning (a typo of 67° for 57° makes a
1,000 km leg, swapped lat/lon put the point thousands of km away); beyond ``MARV_LEG_MAX`` it
is refused, with the MISSION_ACK code of the coordinate that is off (latitude: PARAM5_X,
longitude: PARAM6_Y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marv_autopilot.core.mission.items import (NAV_LOITER_TIME, NAV_LOITER_TURNS, NAV_LOITER_UNLIM, NAV_WAYPOINT,
                                               MissionError, MissionItem, has_nav_item, is_command, skip_reason,
                                               skipped_items)
from marv_autopilot.core.mission.sequencer import nav_order

EARTH_RADIUS_M = 6_371_000.0
_POINTS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME})   # sailed to a position
NOTHING_TO_SAIL = "the mission has no NAV item: nothing for AUTO to sail"


@dataclass(frozen=True, slots=True)
class Finding:
    """One thing found in a mission: a warning, or (``refuse``) a reason not to accept it."""

    seq: int
    code: MissionError
    text: str
    refuse: bool = False


def great_circle_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Distance (m) between two (lat, lon) in degrees: haversine, good to 0.5 % at any range."""
    lat1, lon1, lat2, lon2 = map(math.radians, (*a, *b))
    h = math.sin((lat2 - lat1) / 2) ** 2 + math.cos(lat1) * math.cos(lat2) * math.sin((lon2 - lon1) / 2) ** 2
    return 2 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def _off_coordinate(a: tuple[float, float], b: tuple[float, float]) -> MissionError:
    """The coordinate that makes b far from a: the one whose difference spans more metres."""
    dlat = abs(b[0] - a[0])
    dlon = abs((b[1] - a[1] + 180.0) % 360.0 - 180.0) * math.cos(math.radians(a[0]))
    return MissionError.INVALID_PARAM5_X if dlat >= dlon else MissionError.INVALID_PARAM6_Y


def _km(metres: float) -> str:
    return f"{metres / 1000:,.1f} km"


def check_for_auto(items: list[MissionItem]) -> str | None:
    """Why AUTO cannot sail this mission (items[0] is home), or None."""
    return None if has_nav_item(items) else NOTHING_TO_SAIL


def check_skipped(items: list[MissionItem]) -> list[Finding]:
    """The items AUTO will skip in flight, as one warning naming them all (a QGC plan's camera items)."""
    text = skipped_items(items)
    if text is None:
        return []
    first = next(item.seq for item in items[1:] if is_command(item.command) and skip_reason(item))
    return [Finding(first, MissionError.UNSUPPORTED, text)]


def check_distances(items: list[MissionItem], home: tuple[float, float], warn_m: float,
                    max_m: float) -> list[Finding]:
    """Legs (as sailed, from home) and distances from home beyond ``warn_m`` / ``max_m``, swapped lat/lon.

    ``items`` must already be valid (``validate_mission``): the jumps are followed.
    """
    findings: list[Finding] = []
    seen: set[int] = set()
    flagged: set[int] = set()       # points far from home: their legs say nothing more
    legs: set[tuple[int, int]] = set()
    prev, prev_seq = home, 0
    for seq in nav_order(items):
        item = items[seq]
        if item.command not in _POINTS:
            continue
        point = (item.lat, item.lon)
        if seq not in seen:
            seen.add(seq)
            far = _from_home(item, point, home, warn_m, max_m)
            findings += far
            flagged.update(f.seq for f in far)
        leg = great_circle_m(prev, point)
        if leg > warn_m and not {seq, prev_seq} & flagged and (prev_seq, seq) not in legs:
            legs.add((prev_seq, seq))
            refuse = leg > max_m
            limit = f"MARV_LEG_MAX {_km(max_m)}" if refuse else f"MARV_LEG_WARN {_km(warn_m)}"
            findings.append(Finding(seq, _off_coordinate(prev, point),
                                    f"item {seq}: the leg from item {prev_seq} is {_km(leg)} (more than {limit})",
                                    refuse))
        prev, prev_seq = point, seq
    return findings


def _from_home(item: MissionItem, point: tuple[float, float], home: tuple[float, float], warn_m: float,
               max_m: float) -> list[Finding]:
    away = great_circle_m(home, point)
    if away <= warn_m:
        return []
    refuse = away > max_m
    limit = f"MARV_LEG_MAX {_km(max_m)}" if refuse else f"MARV_LEG_WARN {_km(warn_m)}"
    text = f"item {item.seq}: {item.lat:.7g}, {item.lon:.7g} is {_km(away)} from home (more than {limit})"
    swapped = (point[1], point[0])
    if -90.0 <= swapped[0] <= 90.0 and great_circle_m(home, swapped) <= warn_m:
        text += "; latitude and longitude look swapped"
        code = MissionError.INVALID_PARAM5_X
    else:
        code = _off_coordinate(home, point)
    return [Finding(item.seq, code, text, refuse)]
