"""MAVSDK (native MAVSDK-Python 4.x, unmodified) flies the vehicle over loopback UDP."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.action.action import ActionError  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionItem  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

from tests.support import free_udp_port  # noqa: E402
from tests.support.mavlink_harness import HOME, VehicleHarness  # noqa: E402

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
LAT0, LON0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
MANUAL, HOLD, MISSION, RTL, OFFBOARD = 9, 3, 4, 5, 7   # MAVSDK FlightMode values
pytestmark = [pytest.mark.slow, pytest.mark.timeout(60)]


class Client:
    def __init__(self, port: int) -> None:
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        self.system = self.mavsdk.first_autopilot(10.0)
        assert self.system is not None, "MAVSDK found no autopilot"
        self.mission = MissionRaw(self.system)
        self.param = Param(self.system)
        self.telemetry = Telemetry(self.system)
        self.action = Action(self.system)

    def close(self) -> None:
        self.mavsdk.destroy()


@pytest.fixture(scope="module")
def boat(tmp_path_factory):
    with VehicleHarness(tmp_path_factory.mktemp("mavsdk")) as harness:
        client = Client(harness.port)
        try:
            yield harness, client
        finally:
            client.close()


def raw_mission(n: int, spacing_e7: int = 1000) -> list[MissionItem]:
    items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, LAT0, LON0, 0, 0)]
    for i in range(1, n):
        items.append(MissionItem(i, 6, 16, 0, 1, 0, 2.0, 0, 0, LAT0 + spacing_e7 * i, LON0, 0, 0))
    return items


def wait_for(predicate, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def fields(item: MissionItem) -> tuple:
    return (item.seq, item.command, item.frame, item.x, item.y, item.param1, item.param2, item.autocontinue)


def test_mission_raw_uploads_and_downloads_a_100_item_mission_unchanged(boat):
    harness, client = boat
    items = raw_mission(100)
    client.mission.upload_mission(items)
    got = client.mission.download_mission()
    assert [fields(i) for i in got[1:]] == [fields(i) for i in items[1:]]
    assert (got[0].x, got[0].y) == (LAT0, LON0)          # seq 0 is the vehicle's home
    with harness.lock:
        assert len(harness.vehicle.plan.missions[0]) == 100


def test_a_qgroundcontrol_plan_imports_and_uploads_with_its_home(boat):
    harness, client = boat
    data = client.mission.import_qgroundcontrol_mission(str(MISSIONS / "thesis_course.plan"))
    assert data.mission_items and data.mission_items[0].seq == 0
    client.mission.upload_mission(data.mission_items)
    got = client.mission.download_mission()
    assert [(i.command, i.x, i.y) for i in got[1:]] == [(i.command, i.x, i.y) for i in data.mission_items[1:]]


def test_params_download_all_and_round_trip_float_and_int(boat):
    harness, client = boat
    all_params = client.param.get_all_params()
    names = {p.name for p in all_params.int_params} | {p.name for p in all_params.float_params}
    assert names == {p.name for p in harness.params}
    assert "FS_GCS_ENABLE" in {p.name for p in all_params.int_params}
    client.param.set_param_float("WP_RADIUS", 7.5)
    client.param.set_param_int("FS_GCS_ENABLE", 2)
    assert client.param.get_param_float("WP_RADIUS") == 7.5
    assert client.param.get_param_int("FS_GCS_ENABLE") == 2
    assert harness.params["WP_RADIUS"] == 7.5 and harness.params["FS_GCS_ENABLE"] == 2


def test_telemetry_reports_position_heading_mode_armed_and_health(boat):
    harness, client = boat
    def healthy() -> bool:
        h = client.telemetry.health()
        return h.is_home_position_ok and h.is_global_position_ok and h.is_armable
    assert wait_for(healthy)
    pos = client.telemetry.position()
    assert pos.latitude_deg == pytest.approx(HOME[0], abs=1e-6) and pos.longitude_deg == pytest.approx(HOME[1], abs=1e-6)
    assert client.telemetry.heading().heading_deg == pytest.approx(28.65, abs=0.1)   # psi 0.5 rad
    with harness.lock:
        mode, armed = harness.vehicle.mode, harness.vehicle.armed
    assert client.telemetry.flight_mode() == {0: MANUAL, 4: HOLD, 10: MISSION, 11: RTL, 15: OFFBOARD}[mode]
    assert client.telemetry.armed() is armed


def test_action_arm_hold_goto_and_return_to_launch(boat):
    harness, client = boat
    client.action.arm()
    assert wait_for(lambda: client.telemetry.armed())
    client.action.hold()
    assert wait_for(lambda: client.telemetry.flight_mode() == HOLD)
    client.action.goto_location(HOME[0] + 0.002, HOME[1], 0.0, 0.0)
    assert wait_for(lambda: client.telemetry.flight_mode() == OFFBOARD)    # GUIDED
    with harness.lock:
        assert harness.vehicle.mode == 15
    client.action.return_to_launch()
    with harness.lock:
        assert harness.vehicle.mode == 11     # RTL, and it stays RTL at home: a boat keeps station there
    client.action.disarm()
    assert wait_for(lambda: not client.telemetry.armed())


def operator_lets_go(harness: VehicleHarness) -> None:
    """12 V Auto off and the ACU no longer asking: a disarm leaves it asking (zero commands) while 12 V Auto is on."""
    with harness.lock:
        harness.operator_engages = False
    assert wait_for(lambda: not harness.vehicle.last_output.want_control)


def test_action_arm_returns_only_once_the_operator_has_engaged_12_v_auto(boat):
    harness, client = boat
    operator_lets_go(harness)
    with harness.lock:
        harness.operator_engages = True
        harness.operator_delay_s = 4.0     # well past MAVSDK's own 1.5 s command time-out
    try:
        start = time.monotonic()
        client.action.arm()
        waited = time.monotonic() - start
        with harness.lock:
            assert harness.vehicle.armed
        assert waited >= 3.5
    finally:
        with harness.lock:
            harness.operator_delay_s = 0.0
        client.action.disarm()
    assert wait_for(lambda: not client.telemetry.armed())


def test_action_arm_raises_when_the_operator_never_engages_12_v_auto(boat):
    harness, client = boat
    operator_lets_go(harness)
    with harness.lock:
        harness.params.set("MARV_ARM_WAIT", 3.0)
    try:
        start = time.monotonic()
        with pytest.raises(ActionError) as failure:
            client.action.arm()
        assert 2.5 <= time.monotonic() - start < 6.0
        assert "FAILED" in str(failure.value).upper()
        with harness.lock:
            assert not harness.vehicle.armed
    finally:
        with harness.lock:
            harness.operator_engages = True
            harness.params.set("MARV_ARM_WAIT", 30.0)


def test_mission_start_and_progress_to_completion(boat):
    harness, client = boat
    items = raw_mission(4, spacing_e7=20)   # every waypoint within WP_RADIUS of the boat
    client.mission.upload_mission(items)
    progress: list[tuple[int, int]] = []
    done = threading.Event()

    def on_progress(p, _ud):
        progress.append((p.current, p.total))
        if p.total and p.current == p.total:
            done.set()

    client.mission.subscribe_mission_progress(on_progress)
    client.action.arm()
    assert wait_for(lambda: client.telemetry.armed())
    client.mission.start_mission()
    assert done.wait(10), f"mission never completed: {progress}"
    assert progress[-1] == (4, 4)   # MAVSDK counts the home item too
    client.action.disarm()


def test_the_simulated_boat_sails_its_mission_as_mavsdk_sees_it():
    """The lead's SITL (real dynamics, DbW units, INS bytes) with this endpoint: MAVSDK watches it go."""

    from marv_autopilot.app.sitl_runner import Sitl, SitlOptions

    port = free_udp_port()
    sim = Sitl(SitlOptions(mavlink=[f"udpin:127.0.0.1:{port}"], auto=True, speedup=1.0))
    sim.start()
    client = None
    try:
        client = Client(port)
        progress: list[int] = []
        client.mission.subscribe_mission_progress(lambda p, _ud: progress.append(p.current))
        assert wait_for(lambda: client.telemetry.armed() and client.telemetry.flight_mode() == MISSION, 20), \
            f"armed {client.telemetry.armed()}, mode {client.telemetry.flight_mode()}"
        start = client.telemetry.position()
        assert wait_for(lambda: abs(client.telemetry.position().latitude_deg - start.latitude_deg) > 2e-6
                        or abs(client.telemetry.position().longitude_deg - start.longitude_deg) > 2e-6, 20), \
            "the boat did not move"
        assert wait_for(lambda: bool(progress) and max(progress) >= 1, 10), f"mission progress {progress}"
        assert client.telemetry.health().is_global_position_ok
        assert sim.stack.endpoint.errors == 0
    finally:
        if client is not None:
            client.close()
        sim.close()


class LossyRelay:
    """A UDP relay between one client and the vehicle that drops every ``nth`` mission datagram."""

    def __init__(self, vehicle_port: int, nth: int) -> None:
        import socket

        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.port = self.front.getsockname()[1]
        self.nth, self.count, self.dropped = nth, 0, 0
        self.client = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _lose(self, data: bytes) -> bool:
        """Drop only mission-protocol frames (ids 39-51, 73), so the link itself stays up."""
        msg_id = data[7] | data[8] << 8 | data[9] << 16 if data[:1] == b"\xfd" and len(data) > 10 else -1
        if msg_id in (39, 40, 44, 47, 51, 73):
            self.count += 1
            if self.count % self.nth == 0:
                self.dropped += 1
                return True
        return False

    def _run(self) -> None:
        import select

        while not self._stop.is_set():
            ready, _w, _x = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                data, addr = sock.recvfrom(65535)
                if sock is self.front:
                    self.client = addr
                    if not self._lose(data):
                        self.back.sendto(data, self.vehicle)
                elif self.client is not None and not self._lose(data):
                    self.front.sendto(data, self.client)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.front.close()
        self.back.close()


@pytest.mark.timeout(90)
def test_a_100_item_mission_survives_a_lossy_link_both_ways(tmp_path):
    with VehicleHarness(tmp_path) as harness:
        relay = LossyRelay(harness.port, nth=40)
        client = None
        try:
            client = Client(relay.port)
            items = raw_mission(100)
            client.mission.upload_mission(items)
            got = client.mission.download_mission()
            assert [fields(i) for i in got[1:]] == [fields(i) for i in items[1:]]
            assert relay.dropped >= 4
            with harness.lock:
                assert [i.x for i in harness.vehicle.plan.missions[0][1:]] == [i.x for i in items[1:]]
        finally:
            if client is not None:
                client.close()
            relay.close()
