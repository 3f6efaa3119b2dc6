"""A QGroundControl plan full of camera, gimbal, servo, relay, ROI and CONDITION_YAW items, as an
operator's ground station sends it: uploaded by pymavlink over UDP to the SITL, downloaded back
unchanged, and flown to the end, the boat skipping with a STATUSTEXT what it cannot do."""

from __future__ import annotations

import struct
import time
from pathlib import Path

import pytest

from tests.support.mavlink_harness import Gcs  # first: it selects MAVLink 2 for pymavlink
from marv_autopilot.app.sitl_runner import Sitl, SitlOptions  # noqa: E402
from marv_autopilot.core.mission.items import (FLOAT_FRAME, MissionItem, command_name,  # noqa: E402
                                               skip_reason)
from marv_autopilot.files.missions import load_mission  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from tests.support import free_udp_port  # noqa: E402

M = mavutil.mavlink
PLAN = Path(__file__).resolve().parents[1] / "missions" / "examples" / "qgc_camera_survey.plan"
pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]


def as_msg(item: MissionItem):
    """The item as QGroundControl sends it: MISSION_ITEM_INT in the .plan's own frame (3, not 6)."""
    return M.MAVLink_mission_item_int_message(1, 1, item.seq, FLOAT_FRAME.get(item.frame, item.frame), item.command,
                                              0, item.autocontinue,
                                              item.param1, item.param2, item.param3, item.param4, item.x, item.y,
                                              item.z, 0)


def f32(x: float) -> bytes:
    """A float as MISSION_ITEM_INT carries it (NaN equal to NaN)."""
    return struct.pack("<f", x)


def fields(m) -> tuple:
    return (m.seq, m.frame, m.command, m.autocontinue, f32(m.param1), f32(m.param2), f32(m.param3), f32(m.param4),
            m.x, m.y, f32(m.z))


class Station(Gcs):
    """The pymavlink ground station, keeping every STATUSTEXT (chunks joined) and MISSION_ITEM_REACHED it sees."""

    def __init__(self, port: int) -> None:
        super().__init__(port)
        self.texts: list[str] = []
        self.reached: list[int] = []
        self._chunks: dict[int, str] = {}
        self._last_beat = 0.0

    def recv(self, kind, timeout: float = 2.0, cond=None):
        kinds = [kind] if isinstance(kind, str) else list(kind)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if time.monotonic() - self._last_beat > 1.0:
                self._last_beat = time.monotonic()
                self.heartbeat()
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            self._note(msg)
            if msg.get_type() in kinds and (cond is None or cond(msg)):
                return msg
        return None

    def _note(self, msg) -> None:
        if msg.get_type() == "STATUSTEXT":
            if msg.id == 0:
                self.texts.append(msg.text)
            else:
                self._chunks[msg.id] = self._chunks.get(msg.id, "") + msg.text
                if len(msg.text) < 50:
                    self.texts.append(self._chunks.pop(msg.id))
        elif msg.get_type() == "MISSION_ITEM_REACHED":
            self.reached.append(msg.seq)

    def wait_text(self, pred, timeout: float) -> bool:
        """Whether a STATUSTEXT matching ``pred`` has come, or comes within ``timeout``."""
        end = time.monotonic() + timeout
        while not any(pred(t) for t in self.texts):
            if time.monotonic() > end:
                return False
            self.recv("STATUSTEXT", 0.2)
        return True

    def upload(self, items: list[MissionItem]):
        self.mav.mission_count_send(1, 1, len(items), 0)
        while True:
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3.0,
                            lambda m: m.mission_type == 0)
            assert msg is not None, "the vehicle stopped asking for items"
            if msg.get_type() == "MISSION_ACK":
                return msg
            self.mav.send(as_msg(items[msg.seq]))

    def download(self) -> list:
        self.mav.mission_request_list_send(1, 1, 0)
        count = self.recv("MISSION_COUNT", 3.0, lambda m: m.mission_type == 0)
        got = []
        for seq in range(count.count):
            self.mav.mission_request_int_send(1, 1, seq, 0)
            got.append(self.recv("MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s and m.mission_type == 0))
        self.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, 0)
        return got


def test_a_qgc_plan_with_camera_servo_roi_and_yaw_items_uploads_downloads_unchanged_and_flies(tmp_path):
    plan = load_mission(PLAN)
    skipped = [it for it in plan.items[1:] if skip_reason(it)]
    assert {it.command for it in skipped} >= {2000, 203, 205, 1000, 183, 181, 201}
    port = free_udp_port()
    sim = Sitl(SitlOptions(mavlink=[f"udpin:127.0.0.1:{port}"], speedup=8.0, state_dir=str(tmp_path / "state")))
    sim.start()
    gcs = None
    try:
        gcs = Station(port)
        gcs.wait_vehicle(10.0)
        ack = gcs.upload(plan.items)
        assert ack.type == M.MAV_MISSION_ACCEPTED
        gcs.wait_text(lambda t: "skipped in flight" in t, 3.0)
        [warning] = [t for t in gcs.texts if "skipped in flight" in t]
        assert warning.startswith(f"Mission: {len(skipped)} items skipped in flight: item 3 MAV_CMD_IMAGE_START_CAPTURE")

        got = gcs.download()
        assert [fields(m) for m in got[1:]] == [fields(as_msg(it)) for it in plan.items[1:]]
        assert {m.frame for m in got[1:]} == {2, 3}

        gcs.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
        assert gcs.ack(M.MAV_CMD_DO_SET_MODE, 3.0).result == M.MAV_RESULT_ACCEPTED
        gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert gcs.wait_text(lambda t: t.startswith("Mission complete"), 200.0), gcs.texts[-20:]
    finally:
        if gcs is not None:
            gcs.close()
        sim.close()
    for it in skipped:
        assert f"Skipping item {it.seq}: {command_name(it.command)}" in gcs.texts
    waypoints = [it.seq for it in plan.items[1:] if it.command in (16, 18)]
    for seq in waypoints:
        assert any(t.startswith(f"Reached waypoint #{seq}") for t in gcs.texts), gcs.texts
    assert sorted(set(gcs.reached)) == list(range(1, len(plan.items)))   # every item, DO items too
    yaw = next(it.seq for it in plan.items if it.command == 115)
    assert gcs.reached.index(yaw) > gcs.reached.index(yaw - 1)
    assert not any("heading not reached" in t for t in gcs.texts)
