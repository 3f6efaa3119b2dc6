"""The default guidance in closed loop: a short course with a right angle and a hairpin, flown
in lockstep SITL (the full stack, true boat position scored), against the thesis law."""

import json

import pytest

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.core.geo import LocalFrame

pytestmark = pytest.mark.slow

HOME = (57.70, 11.65)
RADIUS = 15.0
# north, east (m): north 150 m, a right angle east, a 169 deg hairpin back west, then south
COURSE = [(150.0, 0.0), (150.0, 80.0), (130.0, -20.0), (20.0, -20.0)]


def write_plan(path) -> str:
    frame = LocalFrame(*HOME)
    items = [{"type": "SimpleItem", "command": 178, "frame": 2, "autoContinue": True, "doJumpId": 1,
              "params": [1.0, 5.0, -1.0, 0.0, 0.0, 0.0, 0.0]}]
    for k, (n, e) in enumerate(COURSE):
        lat, lon = frame.to_geodetic(n, e)
        items.append({"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True, "doJumpId": k + 2,
                      "params": [0.0, RADIUS, 0.0, 0.0, lat, lon, 0.0]})
    plan = {"fileType": "Plan", "version": 1, "groundStation": "test",
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 3, "vehicleType": 11, "cruiseSpeed": 5.0, "hoverSpeed": 1.0,
                        "plannedHomePosition": [HOME[0], HOME[1], 0.0], "items": items}}
    path.write_text(json.dumps(plan))
    return str(path)


def fly(plan: str, law: int, **sea) -> dict:
    sitl = Sitl(SitlOptions(mission=plan, auto=True, speedup=0, until_done=True, max_duration=400.0, seed=3,
                            mavlink=[], params={"MARV_GUIDANCE": law}, **sea))
    try:
        return sitl.run()
    finally:
        sitl.close()


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> str:
    return write_plan(tmp_path_factory.mktemp("course") / "corners.plan")


@pytest.fixture(scope="module")
def thesis_calm(plan) -> dict:
    return fly(plan, 0)


def test_los_passes_every_waypoint_within_its_radius_including_the_hairpin(plan, thesis_calm):
    report = fly(plan, 1)
    assert report["completed"] and report["waypoints_reached"] == len(COURSE)
    assert max(report["min_wp_distance_m"]) <= RADIUS
    assert report["xte_rms_m"] < 2.0             # 1.8 m here, most of it the hairpin
    # at least halves the thesis law's cross-track error, and is no slower
    assert report["xte_rms_m"] < 0.5 * thesis_calm["xte_rms_m"]
    assert report["completion_time_s"] <= thesis_calm["completion_time_s"]


def test_ilos_holds_the_course_in_current_wind_and_waves(plan):
    report = fly(plan, 2, current=(0.5, 90.0), wind=(8.0, 270.0), waves=(0.5, 4.0, 270.0))
    assert report["completed"] and report["waypoints_reached"] == len(COURSE)
    assert max(report["min_wp_distance_m"]) <= RADIUS
    assert report["xte_rms_m"] < 2.5
