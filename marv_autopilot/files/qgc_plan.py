"""QGroundControl ``.plan`` files (JSON: mission version 2, geoFence, rallyPoints)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

from marv_autopilot.core.mission.items import (
    DO_CHANGE_SPEED, DO_JUMP, FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION, FENCE_RETURN_POINT, FLOAT_FRAME, FRAME_GLOBAL, FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT, RALLY_POINT, MissionItem, MissionType, home_item,
)
from marv_autopilot.files.mission_plan import (
    MissionFileError, MissionPlan, check_latlon, file_item, finite, from_x, validated,
)


_PLAN_FIRMWARE = 3   # MAV_AUTOPILOT_ARDUPILOTMEGA: the identity the boat presents
_PLAN_VEHICLE = 11   # MAV_TYPE_SURFACE_BOAT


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
    values = [0.0 if (i == 2 and v is None) else finite(v, ("latitude", "longitude", "altitude")[i], where)
              for i, v in enumerate(value)]
    check_latlon(values[0], values[1], where)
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
        items.append(file_item(len(items), command, frame, values, autocontinue, 0, MissionType.MISSION, loc))
        where.append(source)   # validate_item's reasons begin "item N:" already
    for n, item in enumerate(items):  # QGC's DO_JUMP names the doJumpId, the vehicle wants the seq
        if item.command == DO_JUMP and n > 0:
            target = item.param1
            if not (math.isfinite(target) and int(target) in jump_ids):
                raise MissionFileError(f"{source}: item {n}: DO_JUMP to doJumpId {target:g}, which no item has")
            items[n] = replace(item, param1=float(jump_ids[int(target)]))
    validated(items, MissionType.MISSION, where, source)

    fence, fence_where = _parse_fence(doc.get("geoFence"), source)
    rally, rally_where = _parse_rally(doc.get("rallyPoints"), source)
    validated(fence, MissionType.FENCE, fence_where, source)
    validated(rally, MissionType.RALLY, rally_where, source)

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
        radius = finite(_get(circle, "radius", (int, float), f"{at}.circle"), "radius", f"{at}.circle")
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
                  from_x(item.x, item.frame), from_x(item.y, item.frame), item.z]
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
