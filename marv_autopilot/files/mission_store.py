"""Persistence of the accepted mission, fence and rally points across restarts.

One checked file per mission type (``mission.json``, ``fence.json``, ``rally.json``) written
atomically with a SHA-256 by ``marv_autopilot.files.storage``; the previous good copy is kept, so a
power cut mid-write or a corrupted card costs at most the newest upload, never the boat's
mission. Only items the vehicle would accept are stored, and a stored copy is re-validated
when it is read back, so a file edited by hand cannot smuggle in a mission the upload would
have refused.
"""

from __future__ import annotations

from pathlib import Path

from marv_autopilot.core.mission.items import MissionItem, MissionType, validate_mission
from marv_autopilot.files.storage import CorruptStore, read_checked, read_checked_or_backup, write_checked

_FORMAT = 1
_FILES = {MissionType.MISSION: "mission.json", MissionType.FENCE: "fence.json", MissionType.RALLY: "rally.json"}


def _mission_type(mission_type: int) -> MissionType:
    try:
        return MissionType(mission_type)
    except ValueError:
        raise ValueError(f"mission type {mission_type} cannot be stored (0 mission, 1 fence, 2 rally)") from None


class MissionStore:
    """The missions of one vehicle in ``path_dir``; ``warnings`` collects what was recovered from."""

    def __init__(self, path_dir: str | Path) -> None:
        self.path_dir = Path(path_dir)
        self.warnings: list[str] = []

    def path(self, mission_type: int) -> Path:
        return self.path_dir / _FILES[_mission_type(mission_type)]

    def save(self, mission_type: int, items: list[MissionItem]) -> None:
        """Store ``items`` (an empty list is a cleared store); ValueError if the vehicle would refuse them."""
        kind = _mission_type(mission_type)
        err = validate_mission(items, kind)
        if err:
            raise ValueError(f"not storing an invalid {kind.name.lower()}: {err[1]}")
        write_checked(self.path(kind), {"format": _FORMAT, "mission_type": int(kind),
                                        "items": [item.to_dict() for item in items]})

    def load(self, mission_type: int) -> list[MissionItem] | None:
        """The stored items, the last good copy's if the newest is damaged, or None if nothing usable."""
        kind = _mission_type(mission_type)
        path = self.path(kind)
        data, warning = read_checked_or_backup(path)
        if data is not None:
            try:
                items = _decode(data, kind)
            except ValueError as exc:
                if warning is None:  # the newest copy is intact but not a usable mission
                    return self._from_backup(path, kind, f"{path}: {exc}")
                warning = f"{warning}, but that copy {exc}"
            else:
                if warning:
                    self.warnings.append(warning)
                return items
        if warning:
            self.warnings.append(warning)
        return None

    def _from_backup(self, path: Path, kind: MissionType, problem: str) -> list[MissionItem] | None:
        bak = path.with_name(path.name + ".bak")
        try:
            items = _decode(read_checked(bak), kind) if bak.exists() else None
        except (CorruptStore, ValueError):
            items = None
        self.warnings.append(f"{problem}; " + ("using the last good copy" if items is not None
                                               else f"no good copy, no {kind.name.lower()} loaded"))
        return items


def _decode(data: object, kind: MissionType) -> list[MissionItem]:
    """Items from a stored document; ValueError if it is not one this version wrote for ``kind``."""
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        raise ValueError("is not a stored mission of a known format")
    if data.get("mission_type") != int(kind):
        raise ValueError(f"holds mission type {data.get('mission_type')}, not {int(kind)}")
    raw = data.get("items")
    if not isinstance(raw, list):
        raise ValueError("has no item list")
    try:
        items = [MissionItem.from_dict(d) for d in raw]
    except TypeError as exc:
        raise ValueError(f"has a malformed item ({exc})") from None
    if any(not isinstance(getattr(it, f), int) or isinstance(getattr(it, f), bool)
           for it in items for f in ("seq", "command", "frame", "x", "y", "autocontinue", "current")):
        raise ValueError("has an item with a non-integer field")
    err = validate_mission(items, kind)
    if err:
        raise ValueError(f"holds an invalid item: {err[1]}")
    return items
