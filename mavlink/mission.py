"""The mission protocol (vehicle side) for the MISSION, FENCE and RALLY stores; the rules it keeps, lossy links
included, are in docs/mission-protocol.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from marv_autopilot.core.interfaces import MavlinkVehicle
from marv_autopilot.core.mission.items import (
    FRAME_GLOBAL, GLOBAL_FRAMES, INT_FRAME, MissionError, MissionItem, MissionType, validate_item,
    validate_mission,
)
from mavlink.core import Out, Sender, reply, statustext
from mavlink.dialect import mav

if TYPE_CHECKING:
    from marv_autopilot.files.mission_store import MissionStore
    from mavlink.telemetry import Telemetry

REREQUEST_S = 0.4       # below MAVSDK's 0.5 s silence tick (five ticks or sends end an item), above radio RTT
MAX_RETRIES = 10
ABANDON_S = 8.0
JUST_COMPLETED_S = 3.0  # a duplicate last item this soon after the ACK is answered again
RESYNC_S = 0.2          # an old item not followed by the expected one this soon: the client fell back
ACK_REPEATS = 7         # extra copies of an upload's final ACK, over the ~2.5 s MAVSDK waits for it
ACK_REPEAT_S = 0.3      # their spacing: the last one out before MAVSDK gives up
RTT_SAMPLES = 2         # clean round trips measured before the re-request timer follows the link
REREQUEST_MIN_S = 0.15  # the adapted timer's floor: well above a loopback or LAN round trip
PACE_MAX_S = 0.1        # the longest pause between requests a lagging link can impose
GAP_FILL = 4            # unrequested items below a pipelined request that are sent with it
LIST_AGAIN_S = 2.0      # a second MISSION_REQUEST_LIST this soon, with no item asked for between: a retry
CAPACITY = 10_000       # items per store (seq is uint16)
MISSION_TYPES = frozenset(int(t) for t in MissionType)
_RESULT_TO_ACK = {"ACCEPTED": MissionError.ACCEPTED, "DENIED": MissionError.DENIED,
                  "TEMPORARILY_REJECTED": MissionError.DENIED}


def item_from_msg(msg: Any, mission_type: int) -> MissionItem:
    """A MISSION_ITEM_INT as sent (its frame too: QGC's 3 downloads as 3, MAVSDK's 6 as 6), or a legacy
    MISSION_ITEM (float degrees) in the *_INT frame of its degE7 x/y."""
    frame = int(msg.frame)
    if msg.get_type() == "MISSION_ITEM" and frame in GLOBAL_FRAMES:
        x = round(msg.x * 1e7) if math.isfinite(msg.x) else 2**31   # NaN/inf: out of range, refused
        y = round(msg.y * 1e7) if math.isfinite(msg.y) else 2**31
    elif msg.get_type() == "MISSION_ITEM":
        x = int(msg.x) if math.isfinite(msg.x) else 2**31
        y = int(msg.y) if math.isfinite(msg.y) else 2**31
    else:
        x, y = int(msg.x), int(msg.y)
    if msg.get_type() == "MISSION_ITEM":
        frame = INT_FRAME.get(frame, frame)
    return MissionItem(int(msg.seq), int(msg.command), frame, float(msg.param1),
                       float(msg.param2), float(msg.param3), float(msg.param4), x, y, float(msg.z),
                       int(msg.autocontinue), int(msg.current), mission_type)


def item_msg(item: MissionItem, current: bool) -> Any:
    return mav.MAVLink_mission_item_int_message(
        0, 0, item.seq, item.frame, item.command, 1 if current else 0, item.autocontinue, item.param1,
        item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type)


def ack(sender: Sender, mission_type: int, result: int) -> Out:
    return reply(mav.MAVLink_mission_ack_message(0, 0, int(result), mission_type), sender)


def request_msg(sender: Sender, seq: int, mission_type: int) -> Out:
    return reply(mav.MAVLink_mission_request_int_message(0, 0, seq, mission_type), sender)


@dataclass
class Upload:
    """One upload in progress: who sends it, what is staged, what is expected next."""

    sender: Sender
    mission_type: int
    first: int          # first seq written (0, or the start of a partial write)
    last: int           # last seq written, inclusive
    base: list[MissionItem]   # items kept outside [first, last] for a partial write
    staged: list[MissionItem] = field(default_factory=list)
    last_request: float = 0.0
    last_progress: float = 0.0
    retries: int = 0
    cursor: int | None = None   # where the client's cursor fell back to (None: in step with ``expect``)
    cursor_since: float = 0.0
    walking: bool = False       # asking for ``cursor`` to walk the client forward
    probing: bool = False       # ``cursor`` is only the timer's guess
    old_min: int | None = None  # the oldest item re-sent since the last new one: the client may sit after it
    repeated: list[tuple[float, int]] = field(default_factory=list)   # recent repeated requests (t, seq)
    srtt: float = 0.0           # smoothed request -> item round trip
    rtt_samples: int = 0
    asked: dict[int, float] = field(default_factory=dict)   # seq -> when it was first requested
    pace_s: float = 0.0         # wait between an item and the next request: longer than a late copy's lag
    request_due: float | None = None

    @property
    def rerequest_s(self) -> float:
        if self.rtt_samples < RTT_SAMPLES:
            return REREQUEST_S
        return min(REREQUEST_S, max(REREQUEST_MIN_S, 4.0 * self.srtt))

    def sample_rtt(self, t: float) -> None:
        """Karn's rule: only a first request's answer times the link."""
        if self.retries or self.walking:
            return
        rtt = max(0.0, t - self.last_request)
        self.srtt = rtt if self.rtt_samples == 0 else 0.875 * self.srtt + 0.125 * rtt
        self.rtt_samples += 1

    @property
    def expect(self) -> int:
        return self.first + len(self.staged)

    def request(self, t: float, again: bool = False) -> Out:
        """Ask for the next item (or the walk's); ``again``: not the first request for it."""
        self.last_request = t
        self.request_due = None
        seq = self.cursor if self.walking and self.cursor is not None else self.expect
        self.asked.setdefault(seq, t)
        if again or self.walking:
            self.repeated = [(ts, s) for ts, s in self.repeated if t - ts < RESYNC_S] + [(t, seq)]
        return request_msg(self.sender, seq, self.mission_type)

    def fell_back_to(self, t: float) -> int | None:
        """Where the client's cursor may have fallen back to, from an old item or a recent repeat."""
        seqs = [s + 1 for ts, s in self.repeated if t - ts < RESYNC_S and s < self.last]
        if self.old_min is not None:
            seqs.append(self.old_min + 1)
        return min(seqs) if seqs else None

    def in_step(self) -> None:
        self.cursor, self.walking, self.probing = None, False, False


@dataclass
class AckRepeat:
    """The final ACK of an upload, sent again until the sender moves on.

    If the client re-sent an old item near the end (or a repeated request may still be on its
    way to it), its cursor may sit behind the last item, and MAVSDK fails an upload whose ACK
    comes while its cursor is short of the end: then the repeats ask for item ``walk_from``
    instead, each item that comes back moves the walk on by one, and the ACK goes out when the
    last item comes back (or when the walk has had its time).
    """

    out: Out
    due: float
    last: int
    expires: float
    walk_from: int | None = None
    left: int = ACK_REPEATS

    def outs(self) -> list[Out]:
        if self.walk_from is None:
            return [self.out]
        return [request_msg(self.out.to, self.walk_from, int(self.out.msg.mission_type))]


class MissionService:
    """The mission microservice over ``vehicle.plan.missions`` / ``vehicle.set_mission``."""

    def __init__(self, vehicle: MavlinkVehicle, store: MissionStore | None = None,
                 telemetry: Telemetry | None = None) -> None:
        """``store`` (a MissionStore) persists accepted lists; ``telemetry`` builds MISSION_CURRENT."""
        self.vehicle = vehicle
        self.store = store
        self.telemetry = telemetry
        self.uploads: dict[int, Upload] = {}
        self._completed: dict[int, tuple[Sender, int, float]] = {}   # type -> (sender, last seq, t)
        self._ack_repeats: dict[int, AckRepeat] = {}
        self._served: dict[tuple[int, int, int], set[int]] = {}   # (sysid, compid, type) -> seqs sent
        self._lossy: set[tuple[int, int]] = set()   # clients (sysid, compid) whose link has shown losses
        self._listed: dict[tuple[int, int, int], float] = {}   # when each client last asked for the count

    # --- helpers --------------------------------------------------------------------------
    def items(self, mission_type: int) -> list[MissionItem]:
        return list(self.vehicle.plan.missions.get(mission_type) or [])

    def _home_item(self) -> MissionItem:
        home = self.vehicle.plan.home
        stored = self.items(MissionType.MISSION)
        if home is None:
            return stored[0] if stored else MissionItem(0, 16, FRAME_GLOBAL)
        lat, lon, alt = home
        return MissionItem(0, 16, FRAME_GLOBAL, x=round(lat * 1e7), y=round(lon * 1e7), z=float(alt))

    def download_items(self, mission_type: int) -> list[MissionItem]:
        """What a download returns: for MISSION, seq 0 is always the current home."""
        items = self.items(mission_type)
        if mission_type == MissionType.MISSION:
            return [self._home_item()] + items[1:]
        return items

    @staticmethod
    def _same(a: Sender, b: Sender) -> bool:
        return (a.sysid, a.compid) == (b.sysid, b.compid)

    # --- dispatch -------------------------------------------------------------------------
    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        kind = msg.get_type()
        if kind in ("MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST", "MISSION_CLEAR_ALL", "MISSION_REQUEST_LIST"):
            self._ack_repeats.clear()   # the client has moved on: a stale ACK could end its next transfer
        handler = {
            "MISSION_COUNT": self._count, "MISSION_ITEM_INT": self._item, "MISSION_ITEM": self._item,
            "MISSION_REQUEST_LIST": self._request_list, "MISSION_REQUEST_INT": self._request,
            "MISSION_REQUEST": self._request, "MISSION_CLEAR_ALL": self._clear_all,
            "MISSION_SET_CURRENT": self._set_current, "MISSION_WRITE_PARTIAL_LIST": self._write_partial,
            "MISSION_ACK": self._ack,
        }.get(kind)
        return handler(msg, sender, t) if handler else []

    def tick(self, t: float) -> list[Out]:
        """Re-request a missing item, or abandon an upload that has stalled."""
        out: list[Out] = []
        if not (self._ack_repeats or self.uploads):
            return out   # the usual tick: no transfer under way
        for mission_type, rep in list(self._ack_repeats.items()):
            if t >= rep.due:
                if rep.walk_from is not None and t >= rep.expires - ACK_REPEATS * ACK_REPEAT_S:
                    rep.walk_from = None   # the walk had its time: the client may not re-send at all
                out += rep.outs()
                rep.left -= rep.walk_from is None
                rep.due = t + ACK_REPEAT_S
                if rep.left <= 0:
                    del self._ack_repeats[mission_type]
        for mission_type, up in list(self.uploads.items()):
            if up.request_due is not None:
                if t >= up.request_due:
                    up.request_due = None
                    out.append(up.request(t))
                continue
            if up.cursor is not None and not up.walking and t - up.cursor_since >= RESYNC_S:
                up.walking = True   # the expected item never came: walk the client up from its cursor
                out.append(up.request(t))
                continue
            if t - up.last_request < up.rerequest_s:
                continue
            # the retry budget is time: MAX_RETRIES slow re-requests, or as many fast ones in that time
            if up.retries * up.rerequest_s >= MAX_RETRIES * REREQUEST_S or t - up.last_progress > ABANDON_S:
                del self.uploads[mission_type]
                out.append(ack(up.sender, mission_type, MissionError.OPERATION_CANCELLED))
                out += [reply(s, up.sender) for s in statustext(
                    f"Mission upload timed out at item {up.expect}; previous kept", mav.MAV_SEVERITY_WARNING)]
                continue
            up.retries += 1
            self._lossy.add((up.sender.sysid, up.sender.compid))   # an upload's silence: a losing link
            back = (up.retries - 1) // 2 if up.retries % 2 else 0
            if back:   # unanswered twice: the client may sit behind, silent; every other time look one further back
                up.cursor, up.walking, up.probing = max(up.first, up.expect - back), True, True
            elif up.probing:
                up.in_step()
            out.append(up.request(t, again=True))
        return out

    # --- upload -----------------------------------------------------------------------------
    def _busy(self, mission_type: int, sender: Sender) -> bool:
        up = self.uploads.get(mission_type)
        return up is not None and not self._same(up.sender, sender)

    def _count(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        mission_type = int(msg.mission_type)
        if mission_type not in MISSION_TYPES:
            return [ack(sender, mission_type, MissionError.UNSUPPORTED)]
        if self._busy(mission_type, sender):
            return [ack(sender, mission_type, MissionError.DENIED)]
        self.uploads.pop(mission_type, None)   # the same sender starting over
        if msg.count == 0:
            return self._commit(mission_type, [], sender, t)
        if msg.count > CAPACITY:
            return [ack(sender, mission_type, MissionError.NO_SPACE)]
        up = Upload(sender, mission_type, 0, msg.count - 1, [], last_progress=t)
        self.uploads[mission_type] = up
        return [up.request(t)]

    def _write_partial(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        mission_type = int(msg.mission_type)
        if mission_type not in MISSION_TYPES:
            return [ack(sender, mission_type, MissionError.UNSUPPORTED)]
        if self._busy(mission_type, sender):
            return [ack(sender, mission_type, MissionError.DENIED)]
        current = self.items(mission_type)
        start, end = int(msg.start_index), int(msg.end_index)
        if end == -1:
            end = start
        if not 0 <= start <= end < len(current):
            return [ack(sender, mission_type, MissionError.INVALID_SEQUENCE)]
        up = Upload(sender, mission_type, start, end, current, last_progress=t)
        self.uploads[mission_type] = up
        return [up.request(t)]

    def _item(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        mission_type = int(msg.mission_type)
        if msg.current == 2:
            return self._guided_goto(msg, sender, t)
        up = self.uploads.get(mission_type)
        if up is None or not self._same(up.sender, sender):
            done = self._completed.get(mission_type)
            if up is None and done and self._same(done[0], sender) and t - done[2] < JUST_COMPLETED_S:
                rep = self._ack_repeats.get(mission_type)
                if msg.seq == done[1]:   # our ACK was lost, or the walk reached the end
                    if rep is not None:
                        rep.walk_from = None
                    return [ack(sender, mission_type, MissionError.ACCEPTED)]
                if rep is not None and 0 <= msg.seq < done[1]:   # the client's cursor is now after this item
                    rep.walk_from, rep.due = int(msg.seq) + 1, t + ACK_REPEAT_S
                    return rep.outs()
            return []
        if msg.seq < up.expect:
            return self._old_item(up, int(msg.seq), t)
        if msg.seq > up.expect:
            return [up.request(t)]
        up.sample_rtt(t)
        up.in_step()
        fell_back = up.fell_back_to(t) if msg.seq == up.last else None
        up.old_min = None
        item = item_from_msg(msg, mission_type)
        err = validate_item(item, mission_type, check_command=False)   # unsupported ones: all named at the end
        if err:
            del self.uploads[mission_type]
            return [ack(sender, mission_type, err[0])] + [reply(s, sender) for s in statustext(
                f"Mission rejected: {err[1]}", mav.MAV_SEVERITY_WARNING)]
        up.staged.append(item)
        up.retries = 0
        up.last_progress = t
        if up.expect <= up.last:
            if up.pace_s > 0.0:   # a late copy of the last request must reach the client first
                up.request_due = t + up.pace_s
                return []
            return [up.request(t)]
        del self.uploads[mission_type]
        items = up.base[:up.first] + up.staged + up.base[up.last + 1:]
        out = self._commit(mission_type, items, sender, t)
        self._completed[mission_type] = (sender, up.last, t)
        walk = fell_back if out[0].msg.type == MissionError.ACCEPTED else None
        rep = AckRepeat(out[0], t + ACK_REPEAT_S, up.last, t + JUST_COMPLETED_S, walk)
        self._ack_repeats[mission_type] = rep
        return rep.outs() + out[1:]

    @staticmethod
    def _old_item(up: Upload, seq: int, t: float) -> list[Out]:
        """An item we already have: a late duplicate, or a client whose cursor fell back to it."""
        if seq in up.asked and not up.walking:   # how late copies come: pace the requests beyond that
            up.pace_s = max(up.pace_s, min(PACE_MAX_S, 1.25 * (t - up.asked[seq] - up.srtt)))
        up.old_min = seq if up.old_min is None else min(up.old_min, seq)
        if up.walking and seq == up.cursor:   # the client answered: one step nearer
            up.cursor, up.probing = seq + 1, False
            up.retries = 0
            if up.cursor >= up.expect:
                up.in_step()
            return [up.request(t)]
        if up.cursor is None and seq + 1 < up.expect:
            up.cursor, up.cursor_since = seq + 1, t   # walk only if the expected item does not follow
        return []

    def _commit(self, mission_type: int, items: list[MissionItem], sender: Sender, t: float) -> list[Out]:
        """Validate the whole list, hand it to the vehicle, persist it; ACK the outcome."""
        err = validate_mission(items, mission_type)
        if err:
            return [ack(sender, mission_type, err[0])] + [reply(s, sender) for s in statustext(
                f"Mission rejected: {err[1]}", mav.MAV_SEVERITY_WARNING)]
        if mission_type == MissionType.MISSION:   # legs too long: refused with the coordinate that is off
            refused = [f for f in self.vehicle.plan.mission_findings(items) if f.refuse]
            if refused:
                return [ack(sender, mission_type, refused[0].code)] + [reply(s, sender) for s in statustext(
                    f"Mission rejected: {refused[0].text}", mav.MAV_SEVERITY_WARNING)]
        result = self.vehicle.set_mission(mission_type, items)   # its warnings go out as STATUSTEXT
        if result.code != "ACCEPTED":
            code = _RESULT_TO_ACK.get(result.code, MissionError.ERROR)
            return [ack(sender, mission_type, code)] + [reply(s, sender) for s in statustext(
                f"Mission refused: {result.reason}", mav.MAV_SEVERITY_WARNING)]
        out = [ack(sender, mission_type, MissionError.ACCEPTED)]
        if self.store is not None:
            try:
                self.store.save(mission_type, items)
            except (OSError, ValueError) as exc:
                out += [reply(s, sender) for s in statustext(f"Mission not saved: {exc}", mav.MAV_SEVERITY_ERROR)]
        return out

    def _ack(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        up = self.uploads.get(int(msg.mission_type))
        if up is not None and self._same(up.sender, sender) and msg.type != MissionError.ACCEPTED:
            del self.uploads[int(msg.mission_type)]   # the GCS gave up: keep the previous mission
        return []

    def _guided_goto(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        """MISSION_ITEM(_INT) current=2: ArduPilot's guided go-to (QGC sends it after DO_REPOSITION)."""
        item = item_from_msg(msg, MissionType.MISSION)
        err = validate_item(item.with_seq(1), MissionType.MISSION)
        if err or item.frame not in GLOBAL_FRAMES:
            return [ack(sender, msg.mission_type, err[0] if err else MissionError.UNSUPPORTED_FRAME)]
        result = self.vehicle.goto(item.lat, item.lon)
        code = MissionError.ACCEPTED if result.code == "ACCEPTED" else MissionError.ERROR
        return [ack(sender, msg.mission_type, code)]

    # --- download and other operations --------------------------------------------------------
    def _request_list(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        mission_type = int(msg.mission_type)
        if mission_type not in MISSION_TYPES:
            return [ack(sender, mission_type, MissionError.UNSUPPORTED)]
        count = len(self.download_items(mission_type))
        key = (sender.sysid, sender.compid, mission_type)
        if self._listed.get(key, -math.inf) > t - LIST_AGAIN_S and not self._served.get(key):
            self._lossy.add(key[:2])   # asked again before asking for any item: the count was lost
        self._listed[key] = t
        self._served[key] = set()
        return [reply(mav.MAVLink_mission_count_message(0, 0, count, mission_type), sender)
                for _ in range(2 if key[:2] in self._lossy else 1)]

    def _request(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        mission_type = int(msg.mission_type)
        if mission_type not in MISSION_TYPES:
            return [ack(sender, mission_type, MissionError.UNSUPPORTED)]
        items = self.download_items(mission_type)
        if not 0 <= msg.seq < len(items):
            return [ack(sender, mission_type, MissionError.INVALID_SEQUENCE)]
        seq, key = int(msg.seq), (sender.sysid, sender.compid, mission_type)
        listed = key in self._served   # a download begun by MISSION_REQUEST_LIST starts at item 0
        served = self._served.setdefault(key, set())
        if seq in served:
            self._lossy.add(key[:2])   # asked again: this link loses, answer twice from now on
        # a client that asks for several items at once (MAVProxy) lost the requests for a gap
        # below this one if it never asked for them: send those too rather than wait for its timer
        floor = min(served, default=0 if listed else seq)
        seqs = [s for s in range(max(floor, seq - GAP_FILL), seq) if s not in served] + [seq]
        copies = 2 if key[:2] in self._lossy else 1
        out = []
        for s in seqs:
            current = mission_type == MissionType.MISSION and s == int(self.vehicle.mission_seq)
            out += [reply(item_msg(items[s], current), sender) for _ in range(copies)]
        served.update(seqs)
        return out

    def _clear_all(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        mission_type = int(msg.mission_type)
        types = sorted(MISSION_TYPES) if mission_type == mav.MAV_MISSION_TYPE_ALL else [mission_type]
        if any(m not in MISSION_TYPES for m in types):
            return [ack(sender, mission_type, MissionError.UNSUPPORTED)]
        if any(self._busy(m, sender) for m in types):
            return [ack(sender, mission_type, MissionError.DENIED)]
        for m in types:
            self.uploads.pop(m, None)
            out = self._commit(m, [], sender, t)
            if out[0].msg.type != MissionError.ACCEPTED:
                out[0].msg.mission_type = mission_type
                return out
        return [ack(sender, mission_type, MissionError.ACCEPTED)]

    def current_now(self) -> list[Out]:
        """MISSION_CURRENT to everyone at once, changed or not (clients wait for it)."""
        return [Out(self.telemetry.mission_current(self.telemetry.now))] if self.telemetry is not None else []

    def _set_current(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        """MISSION_SET_CURRENT: failures are reported by STATUSTEXT (the message has no ACK)."""
        result = self.vehicle.set_mission_current(int(msg.seq))
        if result.code == "ACCEPTED":
            return self.current_now()
        return [reply(s, sender) for s in statustext(f"Set current item failed: {result.reason}",
                                                     mav.MAV_SEVERITY_WARNING)]
