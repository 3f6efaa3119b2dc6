"""Missions checked as an operator wants: nothing to sail, a latitude typo, swapped lat/lon,
unsupported items all named at once, and a DO_JUMP mission scored as it was sailed."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.core.events import StatusText
from marv_autopilot.core.mission import items as m
from marv_autopilot.core.mission.checks import NOTHING_TO_SAIL, check_distances
from marv_autopilot.core.mission.items import MissionError, MissionItem
from marv_autopilot.core.params import definition
from marv_autopilot.files.mission_plan import MissionFileError, MissionPlan, check_plan
from marv_autopilot.files.missions import load_mission, save_mission
from marv_autopilot.files.qgc_plan import format_plan, parse_plan
from mavlink.commands import CommandService
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.heartbeat import Identity
from mavlink.mission import MissionService
from mavlink.telemetry import Telemetry
from sitl.scoring import CourseScorer
from tests.support.mavlink_harness import HOME, stepped_vehicle

ROOT = Path(__file__).resolve().parents[1]
MARV = [sys.executable, "-m", "marv_autopilot.cli"]
THESIS = load_mission(ROOT / "missions" / "thesis_course.plan")
WARN, MAX = definition("MARV_LEG_WARN").default, definition("MARV_LEG_MAX").default
GCS = Sender(255, 190)


def with_item(plan: MissionPlan, seq: int, **changes) -> MissionPlan:
    items = list(plan.items)
    items[seq] = replace(items[seq], **changes)
    return MissionPlan(plan.home, items, reference=plan.reference)


def first_waypoint(plan: MissionPlan) -> MissionItem:
    return plan.waypoints()[0]


def typo_67(plan: MissionPlan) -> MissionPlan:
    """The first waypoint's latitude typed 67.x for 57.x: a 1,100 km leg."""
    wp = first_waypoint(plan)
    return with_item(plan, wp.seq, x=wp.x + 100_000_000)


def swapped(plan: MissionPlan) -> MissionPlan:
    wp = first_waypoint(plan)
    return with_item(plan, wp.seq, x=wp.y, y=wp.x)


def marv(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*MARV, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


# --- the checks themselves (pure) ---------------------------------------------------------------

def test_the_thesis_course_passes_every_check():
    assert check_plan(THESIS, WARN, MAX) == []


def test_a_mission_with_nothing_to_sail_is_refused_for_auto():
    empty = MissionPlan(THESIS.home)
    only_speed = MissionPlan(THESIS.home, [m.home_item(*THESIS.home[:2]), m.change_speed(1, 4.0)])
    for plan in (empty, only_speed):
        [finding] = check_plan(plan, WARN, MAX)
        assert finding.refuse and finding.text == NOTHING_TO_SAIL


def test_a_67_degree_typo_is_refused_with_the_latitude_named():
    wp = first_waypoint(THESIS)
    [finding] = check_plan(typo_67(THESIS), WARN, MAX)
    assert finding.refuse and finding.seq == wp.seq and finding.code == MissionError.INVALID_PARAM5_X
    assert finding.text.startswith(f"item {wp.seq}: 67.") and "from home (more than MARV_LEG_MAX 100.0 km)" in finding.text


def test_a_point_beyond_the_warning_but_within_the_limit_is_a_warning():
    wp = first_waypoint(THESIS)
    near = with_item(THESIS, wp.seq, y=wp.y + 3_000_000)      # 0.3 deg east: ~18 km
    [finding] = check_plan(near, WARN, MAX)
    assert not finding.refuse and finding.code == MissionError.INVALID_PARAM6_Y
    assert "MARV_LEG_WARN 10.0 km" in finding.text


def test_swapped_latitude_and_longitude_are_named_as_such():
    [finding] = check_plan(swapped(THESIS), WARN, MAX)
    assert finding.refuse and finding.code == MissionError.INVALID_PARAM5_X
    assert finding.text.endswith("latitude and longitude look swapped")


def test_a_long_leg_between_two_points_near_home_is_found_on_the_leg_sailed():
    home = (57.0, 11.0)
    items = [m.home_item(*home), m.waypoint(1, 57.0, 11.1), m.waypoint(2, 57.0, 10.9)]   # each 6 km out, 12 km apart
    [finding] = check_distances(items, home, WARN, MAX)
    assert (finding.seq, finding.refuse) == (2, False) and "the leg from item 1 is 12.1 km" in finding.text


def test_every_item_the_boat_will_skip_is_named_at_once_by_its_seq_and_command_name_as_a_warning(tmp_path):
    plan = MissionPlan(THESIS.home, list(THESIS.items))
    plan.items[2] = replace(plan.items[2], command=183, frame=m.FRAME_MISSION, x=0, y=0)   # DO_SET_SERVO
    plan.items[4] = replace(plan.items[4], command=21)                                    # NAV_LAND
    path = tmp_path / "qgc.plan"
    path.write_text(format_plan(plan))
    loaded = load_mission(path)   # stored as ArduPilot stores them
    assert loaded.items[2].command == 183 and loaded.items[4].command == 21
    skipped = [f for f in check_plan(loaded, WARN, MAX) if f.code == MissionError.UNSUPPORTED]
    assert [(f.seq, f.refuse, f.text) for f in skipped] == [
        (2, False, "2 items skipped in flight: item 2 MAV_CMD_DO_SET_SERVO (183), item 4 MAV_CMD_NAV_LAND (21)")]


def test_a_command_common_xml_does_not_define_is_refused_with_every_such_item_named(tmp_path):
    plan = MissionPlan(THESIS.home, list(THESIS.items))
    plan.items[2] = replace(plan.items[2], command=31337, frame=m.FRAME_MISSION, x=0, y=0)
    plan.items[4] = replace(plan.items[4], command=31338)
    path = tmp_path / "odd.plan"
    path.write_text(format_plan(plan))
    with pytest.raises(MissionFileError) as exc:
        load_mission(path)
    assert str(exc.value) == f"{path}: 2 items not supported: item 2 command 31337, item 4 command 31338"


def test_plan_errors_use_the_items_own_seq_only():
    doc = json.loads((ROOT / "missions" / "thesis_course.plan").read_text())
    assert doc["mission"]["items"][0]["command"] == m.DO_CHANGE_SPEED   # items[0] of the file is seq 1
    doc["mission"]["items"][0]["params"][1] = 99
    with pytest.raises(MissionFileError) as exc:
        parse_plan(json.dumps(doc), "x.plan")
    assert str(exc.value) == "x.plan: item 1: speed 99.0 m/s out of range"


# --- where an operator meets them: mission check, marv sitl, MAVLink ------------------------------------

def test_mission_check_reports_refusals_and_warnings(tmp_path):
    for name, plan, message in (("empty.plan", MissionPlan(THESIS.home), NOTHING_TO_SAIL),
                                ("typo.plan", typo_67(THESIS), "more than MARV_LEG_MAX"),
                                ("swapped.plan", swapped(THESIS), "look swapped")):
        save_mission(plan, tmp_path / name)
        proc = marv("mission", "check", str(tmp_path / name))
        assert proc.returncode == 1 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    wp = first_waypoint(THESIS)
    save_mission(with_item(THESIS, wp.seq, y=wp.y + 3_000_000), tmp_path / "far.plan")
    proc = marv("mission", "check", str(tmp_path / "far.plan"))
    assert proc.returncode == 0 and "1 warnings" in proc.stdout and "warning: item" in proc.stderr


@pytest.mark.slow
def test_sitl_refuses_an_empty_mission_for_auto_in_one_line_at_once(tmp_path):
    save_mission(MissionPlan(THESIS.home), tmp_path / "empty.plan")
    started = time.monotonic()
    proc = marv("sitl", "--mission", str(tmp_path / "empty.plan"), "--auto", "--until-done", "--speedup", "0",
                "--mavlink", "none")
    assert proc.returncode == 2 and proc.stderr == f"marv sitl: {tmp_path / 'empty.plan'}: {NOTHING_TO_SAIL}\n"
    assert time.monotonic() - started < 30    # not an hour of simulated time


def upload(service: MissionService, items: list[MissionItem]) -> tuple[object, list]:
    msgs = [mav.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, 0, it.autocontinue, it.param1,
                                                 it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)
            for it in items]
    out = service.handle(mav.MAVLink_mission_count_message(1, 1, len(items), 0), GCS, 0)
    sent = []
    while True:
        sent += [o.msg for o in out]
        req = [o.msg for o in out if o.msg.get_type() == "MISSION_REQUEST_INT"]
        if not req:
            return next(s for s in sent if s.get_type() == "MISSION_ACK"), sent
        out = service.handle(msgs[req[0].seq], GCS, 0)


def texts(sent: list) -> str:
    return "".join(s.text for s in sent if s.get_type() == "STATUSTEXT")   # chunks of one text join up


def near_home(plan: MissionPlan) -> list[MissionItem]:
    """The plan's items moved so that its home is the harness vehicle's."""
    dx, dy = round(HOME[0] * 1e7) - plan.items[0].x, round(HOME[1] * 1e7) - plan.items[0].y
    return [replace(it, x=it.x + dx, y=it.y + dy) if it.frame in m.GLOBAL_FRAMES else it for it in plan.items]


@pytest.mark.parametrize("broken, code, reason", [
    (typo_67, MissionError.INVALID_PARAM5_X, "more than MARV_LEG_MAX"),
    (swapped, MissionError.INVALID_PARAM5_X, "latitude and longitude look swapped"),
])
def test_an_upload_beyond_the_hard_limit_is_refused_with_the_coordinate_and_the_reason(broken, code, reason):
    vehicle = stepped_vehicle()
    service = MissionService(vehicle, None, Telemetry(vehicle, vehicle.params))
    good = near_home(THESIS)
    assert upload(service, good)[0].type == MissionError.ACCEPTED
    bad = broken(MissionPlan(tuple(HOME) + (0.0,), good))
    ack, sent = upload(service, bad.items)
    assert ack.type == code and reason in texts(sent)
    assert vehicle.plan.missions[0][1:] == good[1:]          # the previous mission still flies


def test_an_upload_beyond_the_warning_is_accepted_with_a_statustext_warning():
    vehicle = stepped_vehicle()
    service = MissionService(vehicle, None, Telemetry(vehicle, vehicle.params))
    good = near_home(THESIS)
    wp = next(it for it in good[1:] if it.command == m.NAV_WAYPOINT)
    far = [replace(it, y=it.y + 3_000_000) if it.seq == wp.seq else it for it in good]
    vehicle.drain_events()
    assert upload(service, far)[0].type == MissionError.ACCEPTED
    warnings = [e for e in vehicle.drain_events() if isinstance(e, StatusText) and e.severity == 4]
    assert [w.text for w in warnings if "MARV_LEG_WARN" in w.text], warnings


def test_an_upload_stores_items_the_boat_cannot_execute_and_names_them_all_in_one_statustext_warning():
    vehicle = stepped_vehicle()
    service = MissionService(vehicle, None, Telemetry(vehicle, vehicle.params))
    items = near_home(THESIS)
    items[2] = replace(items[2], command=183, frame=m.FRAME_MISSION, x=0, y=0)
    items[5] = replace(items[5], command=22)
    vehicle.drain_events()
    ack, sent = upload(service, items)
    assert ack.type == MissionError.ACCEPTED
    assert vehicle.plan.missions[0][1:] == items[1:]
    warnings = [e.text for e in vehicle.drain_events() if isinstance(e, StatusText) and e.severity == 4]
    assert [w for w in warnings if "skipped" in w] == [
        "Mission: 2 items skipped in flight: item 2 MAV_CMD_DO_SET_SERVO (183), item 5 MAV_CMD_NAV_TAKEOFF (22)"]


def test_auto_over_mavlink_with_an_empty_mission_is_denied_with_the_reason():
    vehicle = stepped_vehicle()
    telemetry = Telemetry(vehicle, vehicle.params)
    commands = CommandService(vehicle, vehicle.params, telemetry, Identity(git_hash="0" * 16),
                              MissionService(vehicle, None, telemetry), None)
    msg = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                           mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10, 0, 0, 0, 0, 0)
    sent = [o.msg for o in commands.handle(msg, GCS, 0.0)]
    ack = next(s for s in sent if s.get_type() == "COMMAND_ACK")
    assert ack.result == mav.MAV_RESULT_DENIED
    assert "Mode AUTO refused: AUTO: the mission has no NAV item" in texts(sent)


# --- scoring follows the jumps ---------------------------------------------------------------------

def test_the_scorer_measures_a_jump_back_against_the_leg_sailed():
    scorer = CourseScorer({2: (100.0, 0.0), 3: (100.0, 100.0), 4: (0.0, 100.0)}, start=(0.0, 0.0))
    for seq, (n, e) in ((2, (50.0, 0.0)), (3, (100.0, 50.0)), (4, (50.0, 100.0)), (2, (50.0, 50.0))):
        scorer.sample(n, e, 5.0, active_seq=seq, speed_ref=5.0)
    # the last sample is on the diagonal from 4 back to 2: on the line sailed, though 50 m off start-2
    assert scorer.result()["xte_max_m"] == pytest.approx(0.0, abs=1e-9)


def square_with_jump(home: tuple[float, float]) -> MissionPlan:
    """Three sides of a 150 m square, then a jump back to the first corner once: the diagonal 4-2 is sailed."""
    lat, lon = home
    dlat, dlon = 150 / 111_320, 150 / (111_320 * 0.5354)   # cos(57.67 deg)
    items = [m.home_item(lat, lon), m.change_speed(1, 4.0), m.waypoint(2, lat + dlat, lon, radius=10),
             m.waypoint(3, lat + dlat, lon + dlon, radius=10), m.waypoint(4, lat, lon + dlon, radius=10),
             MissionItem(5, m.DO_JUMP, m.FRAME_MISSION, param1=2.0, param2=1.0)]
    return MissionPlan((lat, lon, 0.0), items)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_do_jump_mission_is_scored_leg_by_leg_as_it_was_sailed(tmp_path):
    path = tmp_path / "square.plan"
    save_mission(square_with_jump(THESIS.home[:2]), path)
    sitl = Sitl(SitlOptions(mission=str(path), auto=True, speedup=0, until_done=True, max_duration=900))
    try:
        report = sitl.run()
    finally:
        sitl.close()
    assert report["completed"] is True, report
    assert report["completion_time_s"] > (5 * 150 + 212) / 4.0 * 0.8    # the diagonal and the sides again
    assert report["xte_rms_m"] < 3.0, report    # against the diagonal sailed, not the file's start-2 leg
