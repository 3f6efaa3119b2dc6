"""Mission files: QGC .plan, QGC WPL 110 and the MARV course CSV, and the shipped missions."""

from __future__ import annotations

import importlib.util
import json
import math

import pymap3d
import pytest
from pymavlink import mavwp

from marv_autopilot.cli import main as marv
from marv_autopilot.core.mission import items as m
from marv_autopilot.files.marv_course import format_course_csv, parse_course_csv
from marv_autopilot.files.mission_plan import MissionFileError, MissionPlan, describe
from marv_autopilot.files.missions import detect_format, load_mission, parse_mission, save_mission
from marv_autopilot.files.qgc_plan import format_plan, parse_plan
from marv_autopilot.files.qgc_wpl import format_wpl, parse_wpl
from tests.support import COURSES, REPO as ROOT
THESIS_REF = (57.6667, 11.8333)
COURSE = "100,0,5,15\r\n100,100,5,10\r\n0,100,3,10\r\n"


def _rows(text: str) -> list[list[float]]:
    return [[float(f) for f in line.split(",")] for line in text.splitlines() if line.strip()]


def _mixed_plan() -> MissionPlan:
    """A plan with most of what a boat mission holds, including QGC's NaN 'unchanged' yaw."""
    lat, lon = THESIS_REF
    items = [
        m.home_item(lat, lon, 3.5),
        m.change_speed(1, 4.0),
        m.MissionItem(2, m.NAV_WAYPOINT, m.FRAME_GLOBAL_RELATIVE_ALT_INT, 0.0, 12.0, 0.0, math.nan,
                      x=576700000, y=118400000),
        m.MissionItem(3, m.NAV_LOITER_TIME, m.FRAME_GLOBAL_RELATIVE_ALT_INT, 30.0, x=576710000, y=118410000),
        m.MissionItem(4, m.DO_JUMP, m.FRAME_MISSION, 2.0, 3.0),
        m.MissionItem(5, m.NAV_DELAY, m.FRAME_MISSION, 5.0, -1.0, -1.0, -1.0),
        m.MissionItem(6, m.NAV_RETURN_TO_LAUNCH, m.FRAME_MISSION),
    ]
    return MissionPlan((lat, lon, 3.5), items)


def _fence_rally() -> tuple[list[m.MissionItem], list[m.MissionItem]]:
    square = [(57.66, 11.82), (57.68, 11.82), (57.68, 11.85), (57.66, 11.85)]
    fence = [m.MissionItem(i, m.FENCE_POLYGON_INCLUSION, m.FRAME_GLOBAL_INT, 4.0, x=round(a * 1e7), y=round(b * 1e7),
                           mission_type=m.MissionType.FENCE) for i, (a, b) in enumerate(square)]
    fence.append(m.MissionItem(4, m.FENCE_CIRCLE_EXCLUSION, m.FRAME_GLOBAL_INT, 25.0, x=576690000, y=118350000,
                               mission_type=m.MissionType.FENCE))
    fence.append(m.MissionItem(5, m.FENCE_RETURN_POINT, m.FRAME_GLOBAL_INT, x=576670000, y=118330000, z=2.0,
                               mission_type=m.MissionType.FENCE))
    rally = [m.MissionItem(0, m.RALLY_POINT, m.FRAME_GLOBAL_RELATIVE_ALT_INT, x=576675000, y=118340000, z=1.0,
                           mission_type=m.MissionType.RALLY)]
    return fence, rally


# --- MARV course CSV ---------------------------------------------------------------------

def test_course_waypoints_lie_where_pymap3d_puts_them_about_the_reference():
    text = (COURSES / "test_export.csv").read_text()
    plan = parse_course_csv(text, THESIS_REF, "test_export.csv")
    wps = plan.waypoints()
    rows = _rows(text)
    assert len(wps) == len(rows) == 26
    for wp, (north, east, _, _) in zip(wps, rows):
        lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, *THESIS_REF, 0.0)
        assert abs(wp.lat - lat) < 1e-7 and abs(wp.lon - lon) < 1e-7


def test_course_home_is_the_reference_where_the_boat_starts():
    plan = parse_course_csv(COURSE, THESIS_REF)
    assert plan.home == (*THESIS_REF, 0.0)
    assert plan.reference == THESIS_REF
    assert (plan.items[0].lat, plan.items[0].lon) == THESIS_REF


def test_course_speed_becomes_do_change_speed_before_the_leg_it_governs_only_when_it_changes():
    plan = parse_course_csv(COURSE, THESIS_REF)
    commands = [(it.command, it.param2) for it in plan.items[1:]]
    assert commands == [(m.DO_CHANGE_SPEED, 5.0), (m.NAV_WAYPOINT, 15.0), (m.NAV_WAYPOINT, 10.0),
                        (m.DO_CHANGE_SPEED, 3.0), (m.NAV_WAYPOINT, 10.0)]
    assert [it.seq for it in plan.items] == list(range(len(plan.items)))


def test_course_with_lf_or_crlf_and_trailing_blank_lines_reads_the_same():
    a = parse_course_csv(COURSE, THESIS_REF)
    b = parse_course_csv(COURSE.replace("\r\n", "\n") + "\n\n", THESIS_REF)
    assert a.items == b.items


def test_course_through_plan_and_back_keeps_positions_speeds_and_radii():
    for name in ("test_export.csv", "test_ockero_export.csv", "sok2_export.csv"):
        text = (COURSES / name).read_text()
        plan = parse_plan(format_plan(parse_course_csv(text, (57.725028, 11.649762))))
        back = _rows(format_course_csv(plan))
        for (n0, e0, s0, r0), (n1, e1, s1, r1) in zip(_rows(text), back, strict=True):
            assert abs(n0 - n1) < 0.02 and abs(e0 - e1) < 0.02  # degE7 is about a centimetre
            assert (s0, r0) == (s1, r1)


def test_course_export_uses_the_given_reference_over_the_plans():
    plan = parse_course_csv(COURSE, THESIS_REF)
    lat, lon, _ = pymap3d.ned2geodetic(-50.0, 20.0, 0.0, *THESIS_REF, 0.0)
    rows = _rows(format_course_csv(plan, reference=(lat, lon)))
    assert rows[0][0] == pytest.approx(150.0, abs=0.02) and rows[0][1] == pytest.approx(-20.0, abs=0.02)


@pytest.mark.parametrize("text, message", [
    ("100,0,5,15\n100,abc,5,15\n", "x.csv:2: east 'abc' is not a number"),
    ("100,0,5\n", "x.csv:1: expected 4 fields"),
    ("100,0,5,15,3\n", "x.csv:1: expected 4 fields"),
    ("nan,0,5,15\n", "x.csv:1: north is nan, not a finite number"),
    ("100,inf,5,15\n", "x.csv:1: east is inf, not a finite number"),
    ("100,0,0,15\n", "x.csv:1: leg speed 0 m/s outside (0, 20]"),
    ("100,0,25,15\n", "x.csv:1: leg speed 25 m/s outside (0, 20]"),
    ("100,0,5,0\n", "x.csv:1: acceptance radius 0 m outside (0, 1000]"),
    ("100,0,5,-3\n", "x.csv:1: acceptance radius -3 m outside (0, 1000]"),
    ("100,0,5,15\n2e6,0,5,15\n", "x.csv:2: offset (2e+06, 0) m is more than 100000 m from the reference"),
    ("\n\n", "x.csv: no waypoints"),
])
def test_bad_course_lines_are_refused_with_file_line_and_reason(text, message):
    with pytest.raises(MissionFileError) as exc:
        parse_course_csv(text, THESIS_REF, "x.csv")
    assert message in str(exc.value)


@pytest.mark.parametrize("reference, message", [
    ((91.0, 11.0), "latitude 91 outside -90..90"),
    ((57.0, -181.0), "longitude -181 outside -180..180"),
    ((math.nan, 11.0), "latitude is nan"),
])
def test_course_reference_must_be_a_position(reference, message):
    with pytest.raises(MissionFileError, match=message):
        parse_course_csv(COURSE, reference, "x.csv")


def test_course_without_a_reference_asks_for_one_unless_it_is_a_known_course(tmp_path):
    unknown = tmp_path / "shape.csv"
    unknown.write_text(COURSE)
    with pytest.raises(MissionFileError, match=r"shape.csv: .*reference position.*--ref LAT,LON"):
        load_mission(unknown)
    known = tmp_path / "test_ockero_export.csv"
    known.write_text(COURSE)
    assert load_mission(known).reference == (57.725028, 11.649762)


@pytest.mark.parametrize("item, message", [
    (m.MissionItem(2, m.NAV_LOITER_UNLIM, x=576700000, y=118400000), "item 2: MAV_CMD_NAV_LOITER_UNLIM (17) cannot be written"),
    (m.waypoint(2, 57.67, 11.84, radius=10, hold_s=5), "with a hold time cannot be written"),
    (m.waypoint(2, 57.67, 11.84, radius=0), "no acceptance radius (param2 = 0); give one with --radius R"),
])
def test_course_export_refuses_what_a_course_cannot_say(item, message):
    plan = MissionPlan((*THESIS_REF, 0.0), [m.home_item(*THESIS_REF), m.change_speed(1, 5.0), item])
    with pytest.raises(MissionFileError) as exc:
        format_course_csv(plan)
    assert message in str(exc.value)


def test_course_export_needs_a_leg_speed_and_takes_the_plans_cruise_speed():
    items = [m.home_item(*THESIS_REF), m.waypoint(1, 57.67, 11.84, radius=10)]
    with pytest.raises(MissionFileError, match="item 1: no leg speed; add a DO_CHANGE_SPEED"):
        format_course_csv(MissionPlan((*THESIS_REF, 0.0), items))
    assert _rows(format_course_csv(MissionPlan((*THESIS_REF, 0.0), items, cruise_speed=4.0)))[0][2:] == [4.0, 10.0]


def test_course_export_refuses_fence_and_rally_rather_than_dropping_them():
    fence, rally = _fence_rally()
    plan = parse_course_csv(COURSE, THESIS_REF)
    plan.fence = fence
    with pytest.raises(MissionFileError, match="no fence or rally"):
        format_course_csv(plan)


# --- QGC WPL 110 --------------------------------------------------------------------------

def test_plan_to_wpl_to_plan_keeps_every_item_bit_for_bit():
    plan = _mixed_plan()
    again = parse_plan(format_plan(parse_wpl(format_wpl(plan))))
    assert again.home == plan.home
    assert _same_with_nan(again, plan)


def _same_with_nan(a: MissionPlan, b: MissionPlan) -> bool:
    def key(it):
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in it.to_dict().values())
    return [key(it) for it in a.items] == [key(it) for it in b.items]


def test_wpl_uses_the_file_frames_and_row_0_as_home():
    text = format_wpl(_mixed_plan())
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    home = lines[1].split("\t")
    assert home[:4] == ["0", "0", "0", "16"] and home[8:11] == ["57.6667000", "11.8333000", "3.5"]
    assert lines[3].split("\t")[2] == "3"  # relative-altitude waypoint as QGC and Mission Planner write it
    assert parse_wpl(text).items[2].frame == m.FRAME_GLOBAL_RELATIVE_ALT_INT


def test_wpl_is_read_by_pymavlink_as_mavproxy_loads_it(tmp_path):
    plan = parse_course_csv(COURSE, THESIS_REF)
    path = tmp_path / "c.waypoints"
    save_mission(plan, path)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(plan.items)
    for i, item in enumerate(plan.items):
        w = loader.wp(i)
        assert (w.seq, w.command, w.param2) == (item.seq, item.command, item.param2)
        if item.command == m.NAV_WAYPOINT:
            assert abs(w.x - item.lat) < 1e-7 and abs(w.y - item.lon) < 1e-7


def test_wpl_written_by_pymavlink_reads_back_the_same_mission(tmp_path):
    plan = parse_course_csv(COURSE, THESIS_REF)
    first = tmp_path / "a.txt"
    save_mission(plan, first)
    loader = mavwp.MAVWPLoader()
    loader.load(str(first))
    second = tmp_path / "b.txt"
    loader.save(str(second))  # pymavlink's own writer: %f, six decimals
    again = load_mission(second)
    assert [(it.command, it.param2) for it in again.items] == [(it.command, it.param2) for it in plan.items]
    for a, b in zip(again.items, plan.items):
        assert abs(a.x - b.x) <= 5 and abs(a.y - b.y) <= 5  # 1e-6 deg rounding in the file


def test_wpl_row_0_home_with_mission_planners_command_0_is_home():
    text = "QGC WPL 110\n0\t1\t0\t0\t0\t0\t0\t0\t57.5\t11.5\t12\t1\n1\t0\t3\t16\t0\t8\t0\t0\t57.51\t11.51\t0\t1\n"
    plan = parse_wpl(text)
    assert plan.home == (57.5, 11.5, 12.0)
    assert plan.items[0] == m.home_item(57.5, 11.5, 12.0)
    assert plan.items[1].param2 == 8.0


def test_wpl_100_legacy_layout_and_actions_are_read():
    # seq frame action p3 p4 p1 p2 current lon lat alt (unused) autocontinue
    text = ("QGC WPL 100\n0 0 25 0 0 0 0 1 11.5 57.5 0 0 1\n"
            "1 3 25 0 0 0 7 0 11.51 57.51 0 0 1\n2 3 3 0 0 0 0 0 0 0 0 0 1\n")
    plan = parse_wpl(text)
    assert plan.home[:2] == (57.5, 11.5)
    assert (plan.items[1].command, plan.items[1].param2, plan.items[1].lat, plan.items[1].lon) == (16, 7.0, 57.51, 11.51)
    assert plan.items[2].command == m.NAV_RETURN_TO_LAUNCH


GOOD_ROW = "1\t0\t3\t16\t0\t5\t0\t0\t57.51\t11.51\t0\t1"


@pytest.mark.parametrize("body, message", [
    ("QGC WPL 120\n", "x.txt:1: expected 'QGC WPL 110' header"),
    ("", "expected 'QGC WPL 110' header"),
    ("QGC WPL 110\n", "x.txt: no home row"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\n", "x.txt:2: expected 12 fields, got 11"),
    ("QGC WPL 110\nzero\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n", "x.txt:2: index 'zero' is not an integer"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n2\t0\t3\t16\t0\t5\t0\t0\t57.51\t11.51\t0\t1\n",
     "x.txt:3: index 2 out of sequence, expected 1"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW.replace("57.51", "95.0"),
     "x.txt:3: latitude 95 outside -90..90"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW.replace("11.51", "nan"),
     "x.txt:3: param6/longitude is nan"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW.replace("3\t16", "3\t31337"),
     "x.txt: item not supported: item 1 command 31337"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW.replace("0\t5\t0", "0\tx\t0"),
     "x.txt:3: param2 'x' is not a number"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW.replace("0\t5\t0", "0\tnan\t0"),
     "x.txt:3: item 1: parameter is NaN"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW.replace("\t3\t16", "\t9\t16"),
     "x.txt:3: item 1: frame 9 not supported"),
    ("QGC WPL 100\n0 0 99 0 0 0 0 1 11.5 57.5 0 0 1\n", "x.txt:2: unknown QGC WPL 100 action 99"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n" + GOOD_ROW[:-1] + "7",
     "x.txt:3: autocontinue and current must be 0 or 1, are 7 and 0"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n1\t0\t2\t177\t9\t1\t0\t0\t0\t0\t0\t1\n",
     "x.txt: item 1: jump to 9 beyond the mission"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t57.5\t11.5\t0\t1\n1\t0\t2\t178\t1\t5\t-1\t0\t1e12\t0\t0\t1\n",
     "x.txt:3: param5/param6 (1e+12, 0) do not fit MISSION_ITEM_INT"),
])
def test_bad_wpl_lines_are_refused_with_file_line_and_reason(body, message):
    with pytest.raises(MissionFileError) as exc:
        parse_wpl(body, "x.txt")
    assert message in str(exc.value)


def test_wpl_cannot_hold_a_fence_so_writing_one_is_refused():
    plan = _mixed_plan()
    plan.fence, plan.rally = _fence_rally()
    with pytest.raises(MissionFileError, match="QGC WPL holds no fence or rally points"):
        format_wpl(plan)


# --- QGC .plan ----------------------------------------------------------------------------

def test_plan_with_fence_and_rally_round_trips_exactly():
    plan = _mixed_plan()
    plan.fence, plan.rally = _fence_rally()
    plan.reference, plan.note, plan.cruise_speed = THESIS_REF, "a note", 4.0
    again = parse_plan(format_plan(plan))
    assert _same_with_nan(again, plan)
    assert again.fence == plan.fence and again.rally == plan.rally
    assert (again.reference, again.note, again.cruise_speed, again.home) == (THESIS_REF, "a note", 4.0, plan.home)


def test_plan_is_written_as_qgroundcontrol_reads_it():
    doc = json.loads(format_plan(_mixed_plan()))
    assert (doc["fileType"], doc["version"], doc["mission"]["version"]) == ("Plan", 1, 2)
    assert doc["mission"]["firmwareType"] == 3 and doc["mission"]["vehicleType"] == 11
    assert doc["mission"]["plannedHomePosition"] == [57.6667, 11.8333, 3.5]
    first_wp = doc["mission"]["items"][1]
    assert first_wp["frame"] == 3 and first_wp["params"][3] is None and first_wp["params"][4] == 57.67
    assert [it["doJumpId"] for it in doc["mission"]["items"]] == [1, 2, 3, 4, 5, 6]


QGC_PLAN = {
    "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
    "geoFence": {"circles": [{"circle": {"center": [57.67, 11.84], "radius": 40}, "inclusion": True, "version": 1}],
                 "polygons": [{"inclusion": False, "polygon": [[57.66, 11.82], [57.67, 11.82], [57.67, 11.83]],
                               "version": 1}], "version": 2},
    "rallyPoints": {"points": [[57.668, 11.835, 0]], "version": 2},
    "mission": {
        "cruiseSpeed": 6, "firmwareType": 3, "hoverSpeed": 5, "vehicleType": 11, "version": 2,
        "globalPlanAltitudeMode": 1, "plannedHomePosition": [57.6667, 11.8333, 4.2],
        "items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": 7, "autoContinue": True,
             "params": [0, 0, 0, None, 57.67, 11.84, 0], "Altitude": 0, "AltitudeMode": 1, "AMSLAltAboveTerrain": None},
            {"type": "SimpleItem", "command": 178, "frame": 2, "doJumpId": 8, "autoContinue": True,
             "params": [1, 6, -1, 0, 0, 0, 0]},
            {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 9, "autoContinue": True,
             "params": [7, 2, 0, 0, 0, 0, 0]},
        ],
    },
}


def test_qgroundcontrol_plan_is_read_with_its_nulls_frames_and_jump_ids():
    plan = parse_plan(json.dumps(QGC_PLAN))
    assert plan.home == (57.6667, 11.8333, 4.2) and plan.cruise_speed == 6.0
    wp, speed, jump = plan.items[1:]
    assert wp.frame == m.FRAME_GLOBAL_RELATIVE_ALT_INT and (wp.x, wp.y) == (576700000, 118400000)
    assert math.isnan(wp.param4)
    assert speed.param2 == 6.0
    assert jump.param1 == 1.0  # QGC names doJumpId 7; the vehicle jumps to seq 1
    assert [it.command for it in plan.fence] == [m.FENCE_POLYGON_EXCLUSION] * 3 + [m.FENCE_CIRCLE_INCLUSION]
    assert plan.fence[0].param1 == 3.0 and plan.fence[3].param1 == 40.0
    assert [(it.seq, it.lat, it.lon) for it in plan.rally] == [(0, 57.668, 11.835)]
    assert plan.reference is None


def _broken(path: list, value) -> str:
    doc = json.loads(json.dumps(QGC_PLAN))
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return json.dumps(doc)


@pytest.mark.parametrize("text, message", [
    ('{"fileType": "Plan",\n "mission": }', "x.plan:2: not valid JSON"),
    ("[]", "x.plan: expected a JSON object"),
    ("[" * 100_000, "x.plan: JSON nested too deeply"),
    (_broken(["fileType"], "Mission"), "x.plan: fileType is not 'Plan'"),
    (_broken(["mission", "version"], 1), "mission version 1 not supported"),
    (_broken(["mission", "plannedHomePosition"], [95, 11.8, 0]), "plannedHomePosition: latitude 95 outside"),
    (_broken(["mission", "items"], KeyError), "x.plan: mission: missing 'items'"),
    (_broken(["mission", "items", 0, "type"], "ComplexItem"), "x.plan: item 1: ComplexItem items are not supported"),
    (_broken(["mission", "items", 0, "params"], [0, 0, 0]), "x.plan: item 1: params must have 7 values, has 3"),
    (_broken(["mission", "items", 1, "params", 1], "fast"), "x.plan: item 2: param2 'fast' is not a number"),
    (_broken(["mission", "items", 1, "params", 1], 99), "x.plan: item 2: speed 99.0 m/s out of range"),
    (_broken(["mission", "items", 0, "command"], 31337), "x.plan: item not supported: item 1 command 31337"),
    (_broken(["mission", "items", 0, "command"], "16"), "x.plan: item 1.command: unexpected value '16'"),
    (_broken(["mission", "items", 2, "params", 0], 42), "x.plan: item 3: DO_JUMP to doJumpId 42, which no item has"),
    (_broken(["geoFence", "polygons", 0, "polygon"], [[57.6, 11.8], [57.7, 11.8]]),
     "geoFence.polygons[0]: a polygon needs at least 3 vertices, has 2"),
    (_broken(["geoFence", "circles", 0, "circle", "radius"], -5), "item 3: circle radius must be positive"),
    (_broken(["rallyPoints", "points", 0], [57.6, 200, 0]), "rallyPoints.points[0]: longitude 200 outside"),
])
def test_bad_plans_are_refused_with_where_and_why(text, message):
    with pytest.raises(MissionFileError) as exc:
        parse_plan(text, "x.plan")
    assert message in str(exc.value)


# --- files, formats and the command --------------------------------------------------------

def test_format_is_chosen_by_content_before_extension():
    assert detect_format(format_plan(_mixed_plan()), "mission.txt") == "plan"
    assert detect_format(format_wpl(_mixed_plan()), "mission.csv") == "wpl"
    assert detect_format(COURSE, "course.csv") == "csv"
    assert detect_format("", "x.plan") == "plan"


def test_unreadable_files_give_a_clear_error(tmp_path):
    with pytest.raises(MissionFileError, match="No such file"):
        load_mission(tmp_path / "missing.plan")
    binary = tmp_path / "blob.plan"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(MissionFileError, match="not a text file"):
        load_mission(binary)
    with pytest.raises(MissionFileError, match="unknown mission file type"):
        save_mission(_mixed_plan(), tmp_path / "x.kml")


def test_describe_gives_length_and_time_at_leg_speeds():
    info = describe(parse_course_csv(COURSE, THESIS_REF))
    assert info["waypoints"] == 3 and info["speed_changes"] == 2
    assert info["length_m"] == pytest.approx(300.0, abs=0.1)
    assert info["time_at_leg_speeds_s"] == pytest.approx(100 / 5 + 100 / 5 + 100 / 3, abs=0.1)
    assert info["radii_m"] == [10.0, 15.0] and info["speeds_mps"] == [3.0, 5.0]


def test_marv_mission_convert_goes_csv_to_plan_to_waypoints_to_csv(tmp_path, capsys):
    src = tmp_path / "course.csv"
    src.write_text(COURSE)
    plan, wpl, csv = tmp_path / "c.plan", tmp_path / "c.waypoints", tmp_path / "c.csv"
    assert marv(["mission", "convert", str(src), str(plan), "--ref", "57.6667,11.8333", "--note", "hi"]) == 0
    assert "3 waypoints, 2 speed changes" in capsys.readouterr().out
    assert load_mission(plan).note == "hi" and load_mission(plan).reference == THESIS_REF
    assert marv(["mission", "convert", str(plan), str(wpl)]) == 0
    assert marv(["mission", "convert", str(wpl), str(csv), "--ref", "57.6667,11.8333"]) == 0
    for a, b in zip(_rows(COURSE), _rows(csv.read_text()), strict=True):
        assert a == pytest.approx(b, abs=0.02)


def test_marv_mission_convert_radius_fills_waypoints_without_one(tmp_path):
    plan = MissionPlan((*THESIS_REF, 0.0), [m.home_item(*THESIS_REF), m.change_speed(1, 5.0),
                                            m.waypoint(2, 57.67, 11.84), m.waypoint(3, 57.671, 11.84, radius=4)])
    src, out = tmp_path / "p.plan", tmp_path / "p.csv"
    save_mission(plan, src)
    assert marv(["mission", "convert", str(src), str(out)]) == 1
    assert marv(["mission", "convert", str(src), str(out), "--radius", "9"]) == 0
    assert [r[3] for r in _rows(out.read_text())] == [9.0, 4.0]


def test_marv_mission_check_and_info_report_bad_files_with_exit_1(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("100,0,5,15\n100,0,five,15\n")
    assert marv(["mission", "check", str(bad), "--ref", "57.6667,11.8333"]) == 1
    assert f"{bad}:2: leg speed 'five' is not a number" in capsys.readouterr().err
    assert marv(["mission", "check", str(bad), "--ref", "99,11"]) == 1
    assert "--ref: latitude 99 outside" in capsys.readouterr().err
    assert marv(["mission", "info", str(ROOT / "missions" / "ockero.plan"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["waypoints"] == 28


# --- the shipped missions ------------------------------------------------------------------

def _regenerate_module():
    spec = importlib.util.spec_from_file_location("regenerate", ROOT / "missions" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_shipped_plan_is_a_fresh_conversion_of_its_course():
    regen = _regenerate_module()
    assert {c.csv for c in regen.COURSES} == {p.name for p in COURSES.glob("*_export.csv")}
    for course in regen.COURSES:
        fresh = load_mission(COURSES / course.csv, reference=course.reference)
        shipped = load_mission(ROOT / "missions" / f"{course.name}.plan")
        assert shipped.items == fresh.items, course.name
        assert shipped.reference == course.reference and shipped.home[:2] == course.reference
        assert shipped.note == regen.note(course)
        if course.origin == "unknown":
            assert "reference position is unknown" in shipped.note


def test_the_default_thesis_course_has_26_waypoints_of_radius_15_from_the_thesis_reference():
    plan = load_mission(ROOT / "missions" / "thesis_course.plan")
    assert len(plan.waypoints()) == 26 and {wp.param2 for wp in plan.waypoints()} == {15.0}
    assert plan.home[:2] == THESIS_REF
    assert len(load_mission(ROOT / "missions" / "ockero.plan").waypoints()) == 28


def test_the_shipped_waypoints_file_is_the_thesis_course():
    wpl = load_mission(ROOT / "missions" / "thesis_course.waypoints")
    assert wpl.items == load_mission(ROOT / "missions" / "thesis_course.plan").items


def test_missions_readme_lists_every_shipped_plan():
    readme = (ROOT / "missions" / "README.md").read_text()
    for plan in (ROOT / "missions").glob("*.plan"):
        assert f"`{plan.name}`" in readme


def test_damaged_files_of_every_format_give_a_mission_file_error_and_never_crash():
    import random

    rng = random.Random(7)
    plan = _mixed_plan()
    plan.fence, plan.rally = _fence_rally()
    wpl_plan = _mixed_plan()
    samples = [("x.plan", format_plan(plan)), ("x.waypoints", format_wpl(wpl_plan)), ("x.csv", COURSE)]
    alphabet = "0123456789.,-+eE \t\r\n{}[]\":naifNul#QGCWPL"
    for name, text in samples:
        for _ in range(400):
            chars = list(text)
            for _ in range(rng.randint(1, 4)):
                i = rng.randrange(len(chars))
                op = rng.random()
                if op < 0.4:
                    chars[i] = rng.choice(alphabet)
                elif op < 0.7:
                    del chars[i]
                else:
                    chars.insert(i, rng.choice(alphabet))
            damaged = "".join(chars)
            try:
                result = parse_mission(damaged, name, reference=THESIS_REF)
            except MissionFileError:
                continue
            assert m.validate_mission(result.items) is None
