"""The vehicle's plan: the uploaded lists (MISSION, FENCE, RALLY), the home and the local frame.

One subject apart from the mode machine, as ArduPilot keeps AP_Mission, AC_Fence, AP_Rally and the
home apart from its modes: an upload is checked here and kept only if good, and the fence is built
in the local frame, again whenever that frame moves. Pure and passive: the ``Vehicle`` owns one and
does what a change means for the rest (the sequencer, the SMART_RTL path, events, mode changes).
"""

from __future__ import annotations

import math

from marv_autopilot.core.events import ACCEPTED, Result
from marv_autopilot.core.fence import Fence, FenceError
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.guidance.base import Point
from marv_autopilot.core.mission.checks import Finding, check_distances, check_skipped, great_circle_m
from marv_autopilot.core.mission.items import RALLY_POINT, MissionItem, MissionType, position_problem, validate_mission
from marv_autopilot.core.params import ParamView

HOME_MAX_M = 50_000.0        # a home farther from the boat is a typo, as ArduPilot's 50 km from the EKF origin


class Plan:
    """The stored lists per mission type, the home, the local NED frame and the fence in that frame.

    A home always comes with a frame (the first home sets it); a frame may come first
    (``set_reference``)."""

    def __init__(self, params: ParamView) -> None:
        self._p = params   # live: MARV_LEG_WARN, MARV_LEG_MAX
        self.missions: dict[int, list[MissionItem]] = {int(m): [] for m in MissionType}
        self.home: tuple[float, float, float] | None = None    # lat, lon, alt AMSL
        self.frame: LocalFrame | None = None
        self.fence = Fence()
        self._home_ned: tuple = (None, None)   # ((home, frame), home in that frame)

    # --- the lists ---------------------------------------------------------------------------
    def store(self, mission_type: int, items: list[MissionItem]) -> tuple[Result, list[Finding]]:
        """Check an uploaded list and keep it if good: the result, and the findings to warn of."""
        if mission_type not in self.missions:
            return Result("UNSUPPORTED", f"mission type {mission_type} not supported"), []
        items = list(items)
        problem = validate_mission(items, mission_type) if items else None
        if problem:
            return Result("FAILED", problem[1]), []
        findings = self.mission_findings(items) if mission_type == MissionType.MISSION else []
        refused = [f for f in findings if f.refuse]
        if refused:
            return Result("FAILED", refused[0].text), []
        if mission_type == MissionType.FENCE:
            try:   # checked in any frame now, so that a later change of frame cannot fail
                fence = Fence.from_items(items, self.frame or LocalFrame(items[0].lat, items[0].lon)) \
                    if items else Fence()
            except FenceError as exc:
                return Result("FAILED", str(exc)), []
            self.fence = fence if self.frame is not None else Fence()
        self.missions[mission_type] = items
        return ACCEPTED, findings

    def mission_findings(self, items: list[MissionItem]) -> list[Finding]:
        """Items AUTO will skip, legs and distances from home beyond MARV_LEG_WARN / MARV_LEG_MAX in a
        valid MISSION list."""
        if len(items) < 2:
            return []
        home = self.home[:2] if self.home is not None else (items[0].lat, items[0].lon)
        if position_problem(*home):
            return check_skipped(items)   # no home to measure from (a placeholder seq 0 and no fix yet)
        return check_skipped(items) + check_distances(items, home, self._p["MARV_LEG_WARN"], self._p["MARV_LEG_MAX"])

    def rally_points(self) -> list[Point]:
        if self.frame is None:
            return []
        return [self.frame.to_ned(i.lat, i.lon) for i in self.missions[MissionType.RALLY] if i.command == RALLY_POINT]

    # --- home and frame ----------------------------------------------------------------------
    def set_home(self, lat: float, lon: float, alt: float, boat: tuple[float, float] | None) -> Result:
        """A new home, unless it is no position or more than HOME_MAX_M from the ``boat`` (if known)."""
        if position_problem(lat, lon) or not math.isfinite(alt):
            return Result("DENIED", f"invalid home {lat}, {lon}")
        if boat is not None and great_circle_m((lat, lon), boat) > HOME_MAX_M:
            return Result("DENIED", f"home {lat:.7g}, {lon:.7g} is more than {HOME_MAX_M / 1000:g} km from the boat")
        self.apply_home(lat, lon, alt)
        return ACCEPTED

    def apply_home(self, lat: float, lon: float, alt: float) -> None:
        """Home here (checked by the caller); the first home also sets the local frame."""
        self.home = (float(lat), float(lon), float(alt))
        if self.frame is None:
            self.set_frame(LocalFrame(lat, lon))

    def set_reference(self, lat: float, lon: float) -> Result:
        """Move the local frame's origin (the thesis's reference position)."""
        if position_problem(lat, lon):
            return Result("DENIED", f"invalid reference {lat}, {lon}")
        self.set_frame(LocalFrame(lat, lon))
        return ACCEPTED

    def set_frame(self, frame: LocalFrame) -> None:
        """A new local frame: the fence zones are re-expressed in it (they were checked on upload)."""
        self.frame = frame
        items = self.missions[MissionType.FENCE]
        self.fence = Fence.from_items(items, frame) if items else Fence()

    @property
    def home_point(self) -> Point | None:
        """Home in the local frame (None before either exists)."""
        if self.home is None or self.frame is None:
            return None
        key = (self.home, self.frame)
        if self._home_ned[0] != key:   # converted again only when home or the frame moves
            self._home_ned = (key, self.frame.to_ned(self.home[0], self.home[1]))
        return self._home_ned[1]
