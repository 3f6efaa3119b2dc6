"""Mission files of any supported format: detected by content, then by extension; ``load_mission`` and
``save_mission`` are the only functions of the mission files that touch the file system."""

from __future__ import annotations

from pathlib import Path

from marv_autopilot.files.marv_course import COURSE_REFERENCES, format_course_csv, parse_course_csv
from marv_autopilot.files.mission_plan import MissionFileError, MissionPlan
from marv_autopilot.files.qgc_plan import format_plan, parse_plan
from marv_autopilot.files.qgc_wpl import WPL_EXTENSIONS, format_wpl, parse_wpl
from marv_autopilot.files.storage import atomic_write_text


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
    if suffix in WPL_EXTENSIONS:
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
    if suffix in WPL_EXTENSIONS:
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
