"""Mission execution: which leg to sail, when an item is done, what the DO items change.

ArduPilot's AP_Mission semantics, in the MARV's terms. Items are the MISSION type list with
seq 0 = home. Moving on from one NAV item to the next runs the DO items between them in order
(DO_CHANGE_SPEED therefore sets the speed of the leg that ENDS at the following waypoint,
which is how the MARV course files are carried); a CONDITION item holds back the DO items
after it until it is met, while the boat keeps sailing. The sequencer does no control: it
hands the vehicle a ``Directive`` and is told when a leg's waypoint is reached. Side effects
the vehicle must apply (home, text for the ground station, items reached) come out as events.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from marv_autopilot.core.geo import LocalFrame, distance, wrap_pi
from marv_autopilot.core.guidance.base import Leg, Point
from marv_autopilot.core.mission.items import (CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW, DO_CHANGE_SPEED,
                                               DO_JUMP, DO_SET_HOME, MISSION_COMMANDS, NAV_COMMANDS, NAV_DELAY,
                                               NAV_LOITER_TIME, NAV_LOITER_TURNS, NAV_LOITER_UNLIM,
                                               NAV_RETURN_TO_LAUNCH, NAV_WAYPOINT, MissionItem, command_name,
                                               skip_reason)
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import Severity


class MissionState(enum.IntEnum):
    """MAVLink MISSION_STATE."""

    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


# --- what the vehicle is told to do --------------------------------------------------------
@dataclass(frozen=True, slots=True)
class FollowLeg:
    seq: int
    leg: Leg


@dataclass(frozen=True, slots=True)
class LoiterAt:
    seq: int
    center: Point
    radius: float


@dataclass(frozen=True, slots=True)
class Drift:
    """Zero throttle, steering centred (NAV_DELAY): a jet ski cannot hover."""

    seq: int


@dataclass(frozen=True, slots=True)
class TurnTo:
    """CONDITION_YAW: turn to ``heading`` (rad) at ``speed`` where the boat is (a jet ski turns only under way)."""

    seq: int
    heading: float
    speed: float


Directive = FollowLeg | LoiterAt | Drift | TurnTo
YAW_TOLERANCE = math.radians(10.0)   # CONDITION_YAW is met within this of the heading
YAW_TIMEOUT_S = 90.0                 # ... or given up after this (a turn in wind or current that never ends)


# --- what the vehicle must apply ------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Reached:
    seq: int


@dataclass(frozen=True, slots=True)
class Text:
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class SetHome:
    use_current: bool
    lat: float
    lon: float
    alt: float


@dataclass(frozen=True, slots=True)
class Completed:
    pass


SequencerEvent = Reached | Text | SetHome | Completed

LEG_PARAMS = ("WP_RADIUS", "RTL_SPEED", "CRUISE_SPEED")   # what a leg is worked out from, beside the items


def rtl_speed(params: ParamStore) -> float:
    """The speed home, for RTL and NAV_RETURN_TO_LAUNCH alike: RTL_SPEED, or CRUISE_SPEED when it is 0."""
    return params["RTL_SPEED"] or params["CRUISE_SPEED"]


class Sequencer:
    """The mission cursor. ``update`` once per tick while the mission runs."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self._leg_params = params.view(LEG_PARAMS)   # its version is in a leg's key
        self.items: list[MissionItem] = []
        self.total = 0               # items excluding home (set with them, read every tick)
        self.state = MissionState.NO_MISSION
        self.current = 0             # the NAV item being executed (MISSION_CURRENT)
        self.speed = params["WP_SPEED"]
        self.leg_start: Point | None = None
        self.home: Point | None = None  # the vehicle's home in the local frame (RTL items)
        self.events: list[SequencerEvent] = []
        self._jumps: dict[int, int] = {}
        self._phase = "approach"     # approach | hold | loiter
        self._until: float | None = None
        self._gate: tuple[MissionItem, float, list[MissionItem]] | None = None  # condition, t0, held DOs
        self._ned_frame: LocalFrame | None = None
        self._ned: dict[tuple[float, float], Point] = {}  # item positions in _ned_frame, converted once
        self._leg: tuple[tuple, FollowLeg] | None = None   # the current leg and what it was worked out from
        self._yaw: float | None = None   # CONDITION_YAW's heading, once worked out from the boat's

    # --- loading and cursor -------------------------------------------------------------
    def load(self, items: list[MissionItem]) -> None:
        self.items = list(items)
        self.total = max(len(self.items) - 1, 0)   # items excluding home
        self._jumps = {}
        self._gate = None
        self.leg_start = None
        self.current = 1 if self.total else 0
        self.state = MissionState.NOT_STARTED if self.total else MissionState.NO_MISSION

    def _reset_jumps(self) -> None:
        self._jumps = {i.seq: int(i.param2) for i in self.items if i.command == DO_JUMP}

    def _speed_before(self, seq: int) -> float:
        """The leg speed in force at ``seq``: the last DO_CHANGE_SPEED before it, else WP_SPEED."""
        for item in reversed(self.items[1:seq]):
            if item.command == DO_CHANGE_SPEED and item.param2 > 0:
                return item.param2
        return self.params["WP_SPEED"]

    def set_current(self, seq: int, pos: Point | None, t: float) -> str | None:
        """Jump the cursor to ``seq``; None, or the reason it is refused."""
        if not 1 <= seq <= self.total:
            return f"item {seq} is not in the mission (1..{self.total})"
        self._gate = None
        self.speed = self._speed_before(seq)
        if self.state == MissionState.COMPLETE:
            self.state = MissionState.NOT_STARTED
        if self.state == MissionState.ACTIVE:
            self.leg_start = pos
            self._enter(seq, t)
        else:
            self.current = seq
            self.leg_start = None
        return None

    def start(self, t: float, pos: Point, frame: LocalFrame, first: int | None = None) -> str | None:
        """Run the mission: from ``first``, else resume where it paused, else from the cursor."""
        if self.state == MissionState.NO_MISSION:
            return "no mission loaded"
        if first is not None and not 1 <= first <= self.total:
            return f"item {first} is not in the mission (1..{self.total})"
        if first is None and self.state == MissionState.PAUSED:
            self.state = MissionState.ACTIVE  # resume the item where it paused
            if self.leg_start is None:
                self.leg_start = pos
            if self._phase == "yaw":
                self._until = t + YAW_TIMEOUT_S   # the turn's time runs from the resume
            return None
        if first is None:
            first = 1 if self.state == MissionState.COMPLETE else max(self.current, 1)
        self.state = MissionState.ACTIVE
        self._reset_jumps()
        self.speed = self._speed_before(first)
        self.leg_start = pos
        self._enter(first, t)
        return None

    def pause(self) -> None:
        if self.state == MissionState.ACTIVE:
            self.state = MissionState.PAUSED

    def drain(self) -> list[SequencerEvent]:
        out, self.events = self.events, []
        return out

    # --- moving through the items -------------------------------------------------------
    def _run_do(self, item: MissionItem) -> None:
        """Execute a DO item (or skip it, saying so) and report it reached, as ArduPilot does once it is done."""
        reason = skip_reason(item)
        if reason:   # why, where the command itself is one the boat executes (NAV_DELAY by time of day)
            why = f" ({reason})" if item.command in MISSION_COMMANDS else ""
            self.events.append(Text(Severity.WARNING, f"Skipping item {item.seq}: {command_name(item.command)}{why}"))
        elif item.command == DO_CHANGE_SPEED:
            self._change_speed(item)
        elif item.command == DO_SET_HOME:
            self.events.append(SetHome(item.param1 == 1, item.lat, item.lon, item.z))
        # DO_SET_REVERSE 0: forward, as the boat already sails
        self.events.append(Reached(item.seq))

    def _change_speed(self, item: MissionItem) -> None:
        """DO_CHANGE_SPEED: param2 > 0 a speed (air or ground speed alike: through the water), -2 back to
        WP_SPEED, -1 and 0 no change; the throttle (param3) is not used, as in ArduPilot Rover: the boat
        holds a speed, not a throttle."""
        if item.param2 > 0:
            self.speed = item.param2   # MARV_SPEED_MAX is applied once, in limits.Limiter
        elif item.param2 == -2:
            self.speed = self.params["WP_SPEED"]
        if item.param3 > 0 and item.param2 <= 0:
            self.events.append(Text(Severity.INFO, f"Item {item.seq}: throttle {item.param3:g} % not used; "
                                                   "the boat holds a speed"))

    def _enter(self, seq: int, t: float) -> None:
        """Run DO/CONDITION items from ``seq`` on until a NAV item, which becomes current."""
        guard = 10 * len(self.items) + 10
        held: list[MissionItem] | None = None
        i = seq
        while guard > 0:
            guard -= 1
            if i >= len(self.items):
                if held is not None and self._gate is not None:
                    self._gate = (self._gate[0], self._gate[1], held)
                self._complete()
                return
            item = self.items[i]
            if item.command in NAV_COMMANDS or item.command == CONDITION_YAW:
                if skip_reason(item):
                    self._run_do(item)   # skipped with its STATUSTEXT
                    i += 1
                    continue
                if held is not None and self._gate is not None:
                    self._gate = (self._gate[0], self._gate[1], held)
                self.current = i
                self._phase = "hold" if item.command == NAV_DELAY else "approach"
                self._until = t + item.param1 if item.command == NAV_DELAY else None
                if item.command == CONDITION_YAW:   # sailed like a NAV item: the boat turns, then goes on
                    self._phase, self._until, self._yaw = "yaw", t + YAW_TIMEOUT_S, None
                return
            if item.command == DO_JUMP:
                left = self._jumps.get(i, int(item.param2))
                if left != 0:
                    if left > 0:
                        self._jumps[i] = left - 1
                    i = int(item.param1)
                    continue
                i += 1
                continue
            if item.command in (CONDITION_DELAY, CONDITION_DISTANCE):
                self._gate = (item, t, [])
                held = []
            elif held is not None:
                held.append(item)
            else:
                self._run_do(item)
            i += 1
        self.events.append(Text(Severity.WARNING, "Mission stopped: DO_JUMP loop without a NAV item"))
        self._complete()

    def _complete(self) -> None:
        self.state = MissionState.COMPLETE
        self._gate = None
        self.events.append(Completed())

    def _advance(self, t: float, frame: LocalFrame | None, pos: Point) -> None:
        self.leg_start = self._nav_point(self.items[self.current], frame, pos)
        self._enter(self.current + 1, t)

    def _nav_point(self, item: MissionItem, frame: LocalFrame | None, pos: Point) -> Point:
        if item.command == NAV_RETURN_TO_LAUNCH:
            return self._home_point(frame, pos)
        if item.command in (NAV_DELAY, CONDITION_YAW) or frame is None:
            return pos
        return self._to_ned(frame, item)

    def _to_ned(self, frame: LocalFrame, item: MissionItem) -> Point:
        """The item's position in ``frame``; a geodetic conversion only the first time it is asked."""
        if frame is not self._ned_frame:
            self._ned_frame, self._ned = frame, {}
        key = (item.lat, item.lon)
        point = self._ned.get(key)
        if point is None:
            point = self._ned[key] = frame.to_ned(item.lat, item.lon)
        return point

    def _home_point(self, frame: LocalFrame | None, pos: Point) -> Point:
        if self.home is not None:
            return self.home
        if frame is None or not self.items:
            return pos
        return self._to_ned(frame, self.items[0])

    def _peek_next_waypoint(self, frame: LocalFrame, pos: Point) -> Point | None:
        """The next leg's end if the boat sails on through the current waypoint, else None."""
        cur = self.items[self.current]
        if cur.command != NAV_WAYPOINT or cur.param1 > 0:
            return None
        jumps = dict(self._jumps)   # the counters as this look-ahead would leave them
        i, guard = self.current + 1, 10 * len(self.items) + 10
        while i < len(self.items) and guard > 0:
            guard -= 1
            item = self.items[i]
            if item.command == DO_JUMP:
                left = jumps.get(i, int(item.param2))
                if left != 0:
                    jumps[i] = left - 1 if left > 0 else left
                    i = int(item.param1)
                    continue
            elif item.command == CONDITION_YAW:
                return None   # the boat turns there
            elif item.command in NAV_COMMANDS:
                if item.command in (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
                                    NAV_RETURN_TO_LAUNCH):
                    return self._nav_point(item, frame, pos)
                return None
            i += 1
        return None

    def _radius(self, item: MissionItem) -> float:
        if item.command == NAV_WAYPOINT and item.param2 > 0:
            return item.param2
        return self.params["WP_RADIUS"]

    def _loiter_radius(self, item: MissionItem) -> float:
        if item.command in (NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LOITER_TURNS) and abs(item.param3) > 0:
            return abs(item.param3)
        if item.command == NAV_WAYPOINT:
            return self._radius(item)
        return self.params["LOIT_RADIUS"]

    def _check_gate(self, t: float, pos: Point, frame: LocalFrame) -> None:
        if self._gate is None:
            return
        cond, t0, held = self._gate
        if cond.command == CONDITION_DELAY:
            met = t - t0 >= cond.param1
        else:
            target = self._nav_point(self.items[self.current], frame, pos)
            met = distance(pos, target) <= cond.param1
        if met:
            self._gate = None
            self.events.append(Reached(cond.seq))
            for k, item in enumerate(held):
                if item.command in (CONDITION_DELAY, CONDITION_DISTANCE):
                    self._gate = (item, t, held[k + 1:])
                    return
                self._run_do(item)

    def update(self, t: float, pos: Point, frame: LocalFrame, psi: float | None = None) -> Directive | None:
        """What to do now; None when the mission is not running. ``psi``: the boat's heading (CONDITION_YAW)."""
        if self.state != MissionState.ACTIVE:
            return None
        self._check_gate(t, pos, frame)
        item = self.items[self.current]
        if self._phase == "yaw":
            return self._turn(t, pos, frame, item, psi)
        if self._phase == "hold":
            if self._until is not None and t >= self._until:
                if item.command == NAV_DELAY:
                    self.events.append(Reached(item.seq))
                elif item.command == NAV_LOITER_TIME:
                    self.events.append(Text(Severity.WARNING, "Finished active loiter"))
                self._advance(t, frame, pos)
                return self.update(t, pos, frame, psi) if self.state == MissionState.ACTIVE else None
            if item.command == NAV_DELAY:
                return Drift(item.seq)
            return LoiterAt(item.seq, self._nav_point(item, frame, pos), self._loiter_radius(item))
        if self._phase == "loiter":
            return LoiterAt(item.seq, self._nav_point(item, frame, pos), self._loiter_radius(item))
        if self.leg_start is None:
            self.leg_start = pos
        # Everything the leg follows from; without a frame, or for a NAV_DELAY's point, it also
        # follows the boat and is worked out again at every update.
        key = (self.items, self.current, tuple(self._jumps.items()), frame, self.home, self.leg_start,
               self.speed, self._leg_params.version)
        follows_boat = frame is None or item.command == NAV_DELAY
        if self._leg is None or self._leg[0] != key or follows_boat:
            end = self._nav_point(item, frame, pos)
            speed = self.speed if item.command != NAV_RETURN_TO_LAUNCH else rtl_speed(self.params)
            leg = Leg(self.leg_start, end, speed, self._radius(item), self._peek_next_waypoint(frame, pos))
            self._leg = (key, FollowLeg(item.seq, leg))
        return self._leg[1]

    def _turn(self, t: float, pos: Point, frame: LocalFrame, item: MissionItem, psi: float | None) -> Directive | None:
        """CONDITION_YAW: param1 the heading (deg), param4 1 relative to the boat's with param3 the
        direction (-1 port, else starboard); met within YAW_TOLERANCE, given up after YAW_TIMEOUT_S."""
        if psi is None or not math.isfinite(psi):
            return Drift(item.seq)
        if self._yaw is None:
            turn = math.radians(item.param1)
            self._yaw = wrap_pi(psi + (-turn if item.param3 == -1 else turn)) if item.param4 == 1 else turn
        timed_out = self._until is not None and t >= self._until
        if abs(wrap_pi(psi - self._yaw)) <= YAW_TOLERANCE or timed_out:
            if timed_out:
                self.events.append(Text(Severity.WARNING, f"Item {item.seq}: heading not reached, going on"))
            self.events.append(Reached(item.seq))
            self._yaw = None
            self.leg_start = pos
            self._enter(self.current + 1, t)
            return self.update(t, pos, frame, psi) if self.state == MissionState.ACTIVE else None
        return TurnTo(item.seq, self._yaw, min(self.speed, self.params["MARV_U_MIN"]))

    def leg_reached(self, t: float, pos: Point, frame: LocalFrame) -> None:
        """The guidance says the current NAV item's point is reached ("Reached waypoint #N" as ArduPilot says)."""
        if self.state != MissionState.ACTIVE or self._phase != "approach":
            return
        item = self.items[self.current]
        self.events.append(Reached(item.seq))
        hold = None
        if item.command == NAV_WAYPOINT and item.param1 > 0 or item.command == NAV_LOITER_TIME:
            hold = max(item.param1, 0.0)
        elif item.command == NAV_LOITER_TURNS:
            hold = self._turns_time(item)
        if item.command != NAV_RETURN_TO_LAUNCH:
            loiter = f". Loiter for {int(hold)} seconds" if hold else ""
            self.events.append(Text(Severity.INFO, f"Reached waypoint #{item.seq}{loiter}"))
        if hold is not None:
            self._phase, self._until = "hold", t + hold
        elif item.command == NAV_LOITER_UNLIM:
            self._phase, self._until = "loiter", None
        else:
            self._advance(t, frame, pos)

    def _turns_time(self, item: MissionItem) -> float:
        """NAV_LOITER_TURNS: a boat keeps station rather than circling, for as long as param1 turns of
        the loiter circle (param3, else LOIT_RADIUS) take at WP_SPEED."""
        return item.param1 * 2 * math.pi * self._loiter_radius(item) / max(self.params["WP_SPEED"], 0.5)


def nav_order(items: list[MissionItem], limit: int = 10_000) -> list[int]:
    """The NAV items' seqs in the order the sequencer sails them, jumps followed as it follows them.

    Cut at ``limit`` items (a DO_JUMP repeating forever has no end). What a scorer, a progress
    line or a mission check needs to know of a non-linear mission, without sailing it.
    """
    sequencer = Sequencer(ParamStore(None))   # its own store: the order depends on no parameter
    sequencer.load(items)
    if not sequencer.total:
        return []
    sequencer.state = MissionState.ACTIVE
    sequencer._reset_jumps()
    sequencer._enter(1, 0.0)
    order = []
    while sequencer.state == MissionState.ACTIVE and len(order) < limit:
        order.append(sequencer.current)
        sequencer._enter(sequencer.current + 1, 0.0)
    return order
