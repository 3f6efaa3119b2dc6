"""Regenerate missions/ from the MARV-ROS courses: one `marv mission convert` per course, plus README.md.

Run from the repository root: `.venv/bin/python missions/regenerate.py [COURSES_DIR]`
(default `data/marv-ros-courses`, the repository's copy). The reference positions are those of the courses'
README; where a course's is not known the thesis course's is used, and the plan's note says so.
"""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path
from typing import NamedTuple

from marv_autopilot.cli import main as marv
from marv_autopilot.files.mission_plan import DEFAULT_REFERENCE, describe
from marv_autopilot.files.missions import load_mission

MISSIONS = Path(__file__).resolve().parent
DEFAULT_COURSES = MISSIONS.parent / "data" / "marv-ros-courses"
VASTERVIK = (57.76027778, 16.68234722)


class Course(NamedTuple):
    name: str                       # missions/<name>.plan
    csv: str                        # file in the courses folder
    reference: tuple[float, float]
    origin: str                     # "known", "presumed" or "unknown": how sure the reference is
    what: str


COURSES: tuple[Course, ...] = (
    Course("thesis_course", "test_export.csv", DEFAULT_REFERENCE, "known",
           "the thesis course (figure 4.5), sailed 2021-07-20 off Gothenburg; the default mission"),
    Course("ockero", "test_ockero_export.csv", (57.725028, 11.649762), "known",
           "the Öckerö course of the newest MARV-ROS code"),
    Course("sok", "sok_export.csv", VASTERVIK, "known", "Västervik, sailed 2021-09-23"),
    Course("sok2", "sok2_export.csv", VASTERVIK, "known", "Västervik, sailed twice on 2021-09-23"),
    Course("vastervik_test", "vastervik_test_export.csv", VASTERVIK, "presumed", "Västervik test, not matched to a log"),
    Course("vastervik_test2", "vastervik_test2_export.csv", VASTERVIK, "presumed",
           "Västervik test, not matched to a log"),
    Course("fyrkant", "fyrkant_export.csv", DEFAULT_REFERENCE, "unknown", "square test shape"),
    Course("fyrkant2", "fyrkant2_export.csv", DEFAULT_REFERENCE, "unknown", "square test shape"),
    Course("trekant", "trekant_export.csv", DEFAULT_REFERENCE, "unknown", "triangle test shape"),
    Course("z", "z_export.csv", DEFAULT_REFERENCE, "unknown", "Z test shape"),
    Course("z2", "z2_export.csv", DEFAULT_REFERENCE, "unknown", "Z test shape"),
    Course("mjuk", "mjuk_export.csv", DEFAULT_REFERENCE, "unknown", "smooth-curve test course"),
    Course("special1", "special1_export.csv", DEFAULT_REFERENCE, "unknown", "test course"),
)


def note(course: Course) -> str:
    lat, lon = course.reference
    where = f"{lat} N, {lon} E"
    if course.origin == "known":
        return f"MARV-ROS course {course.csv}: {course.what}. Reference position {where}, from the README of the courses."
    if course.origin == "presumed":
        return (f"MARV-ROS course {course.csv}: {course.what}. Reference position presumed: Västervik {where}, "
                f"the reference of the sok courses sailed there.")
    return (f"MARV-ROS course {course.csv}: {course.what}. Its reference position is unknown; "
            f"the reference of the thesis course, {where}, is used.")


def convert_args(course: Course, courses_dir: Path) -> list[str]:
    lat, lon = course.reference
    return ["mission", "convert", str(courses_dir / course.csv), f"missions/{course.name}.plan",
            "--ref", f"{lat},{lon}", "--note", note(course)]


WPL_ARGS = ["mission", "convert", "missions/thesis_course.plan", "missions/thesis_course.waypoints"]


def readme(courses_dir: Path) -> str:
    rows = ["| mission | from | waypoints | radius m | leg speeds m/s | length m | reference | |",
            "|---|---|---|---|---|---|---|---|"]
    for c in COURSES:
        info = describe(load_mission(MISSIONS / f"{c.name}.plan"))
        radii = "/".join(f"{r:g}" for r in info["radii_m"])
        speeds = "/".join(f"{s:g}" for s in info["speeds_mps"])
        rows.append(f"| `{c.name}.plan` | `{c.csv}` | {info['waypoints']} | {radii} | {speeds} | "
                    f"{info['length_m']:.0f} | {c.reference[0]} N, {c.reference[1]} E ({c.origin}) | {c.what} |")
    commands = [".venv/bin/marv " + shlex.join(convert_args(c, Path("data/marv-ros-courses")))
                for c in COURSES] + [".venv/bin/marv " + shlex.join(WPL_ARGS)]
    return "\n".join([
        "# Missions",
        "",
        "The MARV-ROS waypoint courses (`data/marv-ros-courses/`, MIT licence, CASE Lab) as "
        "QGroundControl plans. Each course's home (`plannedHomePosition`) is its reference position: the "
        "real boat started there, and so does `marv sitl`. A course row becomes a `DO_CHANGE_SPEED` "
        "wherever the leg speed changes (always before the first waypoint) and a `NAV_WAYPOINT` with the "
        "acceptance radius in param2; `marv mission convert X.plan X.csv` gives the course back.",
        "",
        "**Reference positions.** *known*: from the README of the courses. *presumed*: the file is named after "
        "Västervik and lies beside the sok courses there, so their reference is used. *unknown*: the "
        "thesis course's reference (57.6667 N, 11.8333 E) stands in; the shapes lie in the same area "
        "as the thesis course about it. Each plan's `marv.note` says which.",
        "",
        "`thesis_course.plan` is the default mission of `marv sitl`; `thesis_course.waypoints` is the "
        "same mission as QGC WPL 110 (for MAVProxy `wp load`, Mission Planner).",
        "",
        "`examples/qgc_camera_survey.plan` is a plan as QGroundControl writes one for a survey, with camera, "
        "gimbal, servo, relay, ROI and CONDITION_YAW items: the boat stores every item and downloads it "
        "unchanged (as ArduPilot does), executes the speed, yaw and loiter items, and skips the rest in "
        "flight with a STATUSTEXT naming each (`marv mission check` lists them as one warning).",
        "",
        *rows,
        "",
        "## Regenerating",
        "",
        "From the repository root, `.venv/bin/python missions/regenerate.py` runs these commands and "
        "rewrites this file; `tests/test_missionfiles.py` checks that the committed plans equal a "
        "fresh conversion.",
        "",
        "```sh",
        *commands,
        "```",
        "",
    ])


def main(argv: list[str]) -> int:
    courses_dir = Path(argv[0]).resolve() if argv else DEFAULT_COURSES
    os.chdir(MISSIONS.parent)  # the commands name missions/ relative to the repository root
    for course in COURSES:
        if marv(convert_args(course, courses_dir)) != 0:
            return 1
    if marv(WPL_ARGS) != 0:
        return 1
    (MISSIONS / "README.md").write_text(readme(courses_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
