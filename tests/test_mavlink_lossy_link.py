"""MAVSDK and MAVProxy still move missions and parameters over a bad link.

Between the client and the running vehicle sits ``tests/support/lossy_proxy.py`` at 20 % loss, 5 %
duplication and 5 % reordering in both directions. Each session uploads a 100-item mission,
downloads it back, sets a float and an integer parameter and reads them back, and checks every
value against what the vehicle holds. An operation a client reports as failed is tried again,
as an operator would press the button again, at most ``ATTEMPTS`` times; the attempts used are
part of the result. A 100-item session takes 30-50 s for either client at this loss, so CI
runs one seed per client with a 25-item mission; ``benchmarks/bench_lossy.py`` runs the full
100 items for 20 seeds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.support.lossy_proxy import Impairment, LossyProxy
from tests.support.mavlink_harness import HOME, VehicleHarness

LINK = Impairment(loss=0.20, duplicate=0.05, reorder=0.05, delay_s=(0.0, 0.005))
N_ITEMS = 100
ATTEMPTS = 3
LAT0, LON0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
CI_SEEDS = (1,)
CI_ITEMS = 25
pytestmark = [pytest.mark.slow, pytest.mark.timeout(400)]


@dataclass
class Session:
    client: str
    seed: int
    seconds: float = 0.0
    attempts: dict[str, int] = field(default_factory=dict)
    failure: str | None = None

    @property
    def ok(self) -> bool:
        return self.failure is None

    @property
    def retried(self) -> int:
        return sum(a - 1 for a in self.attempts.values())


def expected_lats(n: int = N_ITEMS) -> list[int]:
    return [LAT0 + 1000 * i for i in range(1, n)]


def attempt(session: Session, name: str, operation, check, attempts: int = ATTEMPTS) -> None:
    """Run ``operation`` until ``check(result)`` holds, at most ``attempts`` times; record the count."""
    last = None
    for n in range(1, attempts + 1):
        session.attempts[name] = n
        try:
            result = operation()
        except Exception as exc:  # the client reported the transfer failed: the operator tries again
            last = f"{type(exc).__name__}: {str(exc)[:80]}"
            continue
        if check(result):
            return
        last = f"wrong result {str(result)[:80]}"
    raise AssertionError(f"{name} failed {attempts} times: {last}")


# --- MAVSDK -------------------------------------------------------------------------------
def mavsdk_session(directory: Path, seed: int, n: int = N_ITEMS) -> Session:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.mission_raw.mission_raw import MissionItem
    from mavsdk.plugins.param import Param

    session = Session("mavsdk", seed)
    items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, LAT0, LON0, 0, 0)]
    items += [MissionItem(i, 6, 16, 0, 1, 0, 2.0, 0, 0, lat, LON0, 0, 0) for i, lat in enumerate(expected_lats(n), 1)]
    t0 = time.monotonic()
    with VehicleHarness(directory) as harness, LossyProxy(harness.port, LINK, seed=seed, lifetime_s=300) as proxy:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            sdk.add_any_connection(f"udpout://127.0.0.1:{proxy.port}")
            system = sdk.first_autopilot(20.0)
            assert system is not None, "MAVSDK found no autopilot through the lossy link"
            mission, param = MissionRaw(system), Param(system)

            def held_lats() -> list[int]:
                with harness.lock:
                    return [i.x for i in harness.vehicle.plan.missions[0][1:]]

            attempt(session, "upload", lambda: mission.upload_mission(items),
                    lambda _r: held_lats() == expected_lats(n))
            attempt(session, "download", mission.download_mission,
                    lambda got: [(i.seq, i.x, i.y, i.command, i.param2) for i in got[1:]] ==
                                [(i.seq, i.x, i.y, i.command, i.param2) for i in items[1:]])
            attempt(session, "set_float", lambda: param.set_param_float("WP_RADIUS", 7.5),
                    lambda _r: harness.params["WP_RADIUS"] == 7.5)
            attempt(session, "set_int", lambda: param.set_param_int("FS_GCS_ENABLE", 2),
                    lambda _r: harness.params["FS_GCS_ENABLE"] == 2)
            attempt(session, "get_float", lambda: param.get_param_float("WP_RADIUS"), lambda v: v == 7.5)
            attempt(session, "get_int", lambda: param.get_param_int("FS_GCS_ENABLE"), lambda v: v == 2)
        except AssertionError as exc:
            session.failure = str(exc)
        finally:
            sdk.destroy()
    session.seconds = time.monotonic() - t0
    return session


# --- MAVProxy -----------------------------------------------------------------------------
# MAVProxy sends MISSION_COUNT (wp load) and MISSION_REQUEST_LIST (wp list) once, with no retry:
# at 20 % loss one press in five does nothing at all, and the operator, seeing no progress in
# NO_PROGRESS_S, presses again. Such presses count as attempts, and MAVProxy gets a few more.
MAVPROXY_ATTEMPTS = 5
NO_PROGRESS_S = 10.0


def mavproxy_session(directory: Path, seed: int, n: int = N_ITEMS) -> Session:
    from tests.test_mavlink_mavproxy import MavProxy, write_wpl

    session = Session("mavproxy", seed)
    directory.mkdir(parents=True, exist_ok=True)
    wpl = write_wpl(directory / "mission.txt", n)
    want = [round((HOME[0] + i * 1e-4) * 1e7) for i in range(1, n)]
    t0 = time.monotonic()
    with VehicleHarness(directory / "vehicle") as harness, \
            LossyProxy(harness.port, LINK, seed=seed, lifetime_s=900) as proxy:
        mp = MavProxy(proxy.port, directory)
        try:
            mp.expect("online system 1", 30)

            def held() -> list[int]:
                with harness.lock:
                    return [i.x for i in harness.vehicle.plan.missions[0][1:]]

            def uploading() -> bool:
                with harness.lock:
                    started = bool(harness.endpoint.mission.uploads)
                return started or held() == want

            def load() -> bool:
                mp.cmd(f"wp load {wpl}")
                return until(uploading, NO_PROGRESS_S) and until(lambda: held() == want, 60)

            def listed() -> bool:
                mp.cmd("wp list")
                rows: set[str] = set()
                started = end = None
                deadline = time.monotonic() + NO_PROGRESS_S
                while time.monotonic() < (end or deadline) and len(rows) < n:
                    for line in mp.collect(0.5):
                        if f"Requesting {n} waypoints" in line and started is None:
                            started = time.monotonic()
                            end = started + 150   # MAVProxy re-requests missing items in 2 s rounds
                        elif line.lstrip().startswith("16 "):
                            rows.add(line.strip())
                return len(rows) == n

            def set_param() -> bool:
                mp.cmd("param set WP_SPEED 4.5")
                mp.cmd("param set FS_GCS_ENABLE 1")
                return until(lambda: harness.params["WP_SPEED"] == 4.5 and harness.params["FS_GCS_ENABLE"] == 1, 10)

            attempt(session, "wp load", load, bool, MAVPROXY_ATTEMPTS)
            attempt(session, "wp list", listed, bool, MAVPROXY_ATTEMPTS)
            attempt(session, "param set", set_param, bool, MAVPROXY_ATTEMPTS)
        except AssertionError as exc:
            session.failure = f"{exc}; transcript tail: {mp.transcript[-5:]}"
        finally:
            mp.close()
    session.seconds = time.monotonic() - t0
    return session


def until(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


# --- CI share -----------------------------------------------------------------------------
@pytest.mark.parametrize("seed", CI_SEEDS)
def test_lossy_link_mavsdk_uploads_downloads_a_mission_and_sets_params(tmp_path, seed):
    session = mavsdk_session(tmp_path, seed, CI_ITEMS)
    assert session.ok, session.failure


@pytest.mark.parametrize("seed", CI_SEEDS)
def test_lossy_link_mavproxy_loads_lists_a_mission_and_sets_params(tmp_path, seed):
    session = mavproxy_session(tmp_path, seed, CI_ITEMS)
    assert session.ok, session.failure


def test_the_lossy_proxy_drops_duplicates_and_reorders_at_its_rates_and_stops_by_itself():
    import socket

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    got: list[int] = []

    def drain(timeout: float) -> None:
        sink.settimeout(timeout)
        try:
            while True:
                got.append(int.from_bytes(sink.recv(16), "big"))
        except (socket.timeout, BlockingIOError):
            pass

    with LossyProxy(sink.getsockname()[1], LINK, seed=7, lifetime_s=10.0) as proxy:
        for i in range(2000):   # paced, and read as it comes, so no socket buffer overflows
            client.sendto(i.to_bytes(2, "big"), ("127.0.0.1", proxy.port))
            if i % 20 == 19:
                time.sleep(0.002)
                drain(0.0)
        drain(0.5)
        up = proxy.stats.up
    assert up.received == 2000
    assert 0.17 < up.dropped / 2000 < 0.23 and 0.03 < up.duplicated / 2000 < 0.07
    assert len(got) == up.delivered == 2000 - up.dropped + up.duplicated
    assert sum(1 for a, b in zip(got, got[1:]) if b < a) > 20   # overtaken datagrams
    again = LossyProxy(sink.getsockname()[1], LINK, seed=7, lifetime_s=0.3).start()
    time.sleep(0.6)
    assert not again._thread.is_alive()   # bounded in time: it stopped on its own
    again.stop()
    sink.close()
    client.close()


# --- the vehicle-side rules that make this work (socket-free, on the real MissionService) ---
@pytest.fixture
def service(tmp_path):
    from marv_autopilot.core.params import ParamStore
    from marv_autopilot.files.mission_store import MissionStore
    from mavlink.mission import MissionService
    from mavlink.telemetry import Telemetry
    from tests.support.mavlink_harness import stepped_vehicle

    vehicle = stepped_vehicle()
    return MissionService(vehicle, MissionStore(tmp_path), Telemetry(vehicle, ParamStore()))


def requested(outs) -> list[int]:
    return [o.msg.seq for o in outs if o.msg.get_type() == "MISSION_REQUEST_INT"]


def test_a_client_whose_cursor_fell_back_is_walked_forward_to_the_expected_item(service):
    from mavlink.mission import PACE_MAX_S, RESYNC_S
    from tests.test_mavlink_mission import GCS, wp

    from mavlink.dialect import mav

    service.handle(mav.MAVLink_mission_count_message(1, 1, 10, 0), GCS, 0.0)
    for seq in range(6):
        service.handle(wp(seq), GCS, 0.01 * seq)
    assert service.handle(wp(1), GCS, 0.1) == []        # an old item: maybe only a late duplicate
    assert 2 not in requested(service.tick(0.1 + RESYNC_S / 2))   # (6 again, maybe: the timer)
    assert requested(service.tick(0.1 + RESYNC_S)) == [2]   # item 6 never followed: the client sits at 2
    walk = [requested(service.handle(wp(s), GCS, 0.4)) for s in (2, 3, 4, 5)]
    assert walk == [[3], [4], [5], [6]]
    assert requested(service.handle(wp(6), GCS, 0.5)) == []   # in step again, but this link sends late copies:
    pace = service.uploads[0].pace_s                          # the next request waits them out
    assert 0.05 < pace <= PACE_MAX_S
    assert requested(service.tick(0.5 + pace / 2)) == []
    assert requested(service.tick(0.5 + pace)) == [7]


def test_a_clean_link_is_not_paced_and_a_lagging_one_is_paced_beyond_its_lag(service):
    from tests.test_mavlink_mission import GCS, wp

    from mavlink.dialect import mav

    service.handle(mav.MAVLink_mission_count_message(1, 1, 10, 0), GCS, 0.0)
    assert [requested(service.handle(wp(s), GCS, 0.001 * s)) for s in range(3)] == [[1], [2], [3]]
    service.handle(wp(1), GCS, 0.030)     # a copy of item 1, 28 ms after it was asked for
    up = service.uploads[0]
    assert 0.028 < up.pace_s < 0.040
    assert requested(service.handle(wp(3), GCS, 0.031)) == []
    assert requested(service.tick(0.031 + up.pace_s)) == [4]


def test_an_upload_that_ends_after_the_client_re_sent_an_old_item_walks_its_cursor_to_the_end_before_the_ack(service):
    """MAVSDK fails an upload if the ACK finds its cursor short of the last item."""
    from tests.test_mavlink_mission import GCS, wp

    from mavlink.dialect import mav

    service.handle(mav.MAVLink_mission_count_message(1, 1, 4, 0), GCS, 0.0)
    for seq in range(3):
        service.handle(wp(seq), GCS, 0.0)
    service.handle(wp(1), GCS, 0.001)    # a late request made the client re-send 1: its cursor may be at 2
    end = service.handle(wp(3), GCS, 0.002)
    assert requested(end) == [2] and not [o for o in end if o.msg.get_type() == "MISSION_ACK"]
    assert service.vehicle.plan.missions[0][3].x == wp(3).x          # accepted and in force all the same
    assert requested(service.handle(wp(2), GCS, 0.01)) == [3]   # one step at a time: the link reorders
    acks = [o.msg.type for o in service.handle(wp(3), GCS, 0.02) if o.msg.get_type() == "MISSION_ACK"]
    assert acks == [0]


def test_a_download_on_a_losing_link_answers_twice_and_fills_gaps_in_pipelined_requests(service):
    from tests.test_mavlink_mission import GCS

    from mavlink.dialect import mav

    service.vehicle.set_mission(0, [service._home_item()] + [service._home_item().with_seq(i) for i in range(1, 12)])
    service.handle(mav.MAVLink_mission_request_list_message(1, 1, 0), GCS, 0.0)

    def items(seq: int, t: float) -> list[int]:
        out = service.handle(mav.MAVLink_mission_request_int_message(1, 1, seq, 0), GCS, t)
        return [o.msg.seq for o in out]

    assert [items(s, 0.0) for s in (0, 1, 2)] == [[0], [1], [2]]   # a clean start: one answer each
    assert items(4, 0.0) == [3, 4]        # the request for 3 never came, the one for 4 did: send 3 as well
    assert items(4, 0.5) == [4, 4]        # asked again: the link loses; from now on every answer twice,
    assert items(5, 0.6) == [5, 5]        # and nothing ahead of what was asked for


def test_a_count_asked_for_again_before_any_item_is_sent_twice(service):
    from tests.test_mavlink_mission import GCS

    from mavlink.dialect import mav

    def counts(t: float) -> int:
        out = service.handle(mav.MAVLink_mission_request_list_message(1, 1, 0), GCS, t)
        return sum(o.msg.get_type() == "MISSION_COUNT" for o in out)

    assert counts(0.0) == 1
    service.handle(mav.MAVLink_mission_request_int_message(1, 1, 0, 0), GCS, 0.1)
    assert counts(0.2) == 1     # a new download after an item was asked for: a clean link
    assert counts(0.7) == 2     # asked again with no item asked for between: the count was lost


def test_the_final_ack_is_repeated_until_the_client_moves_on(service):
    from mavlink.mission import ACK_REPEAT_S, ACK_REPEATS
    from tests.test_mavlink_mission import GCS, wp

    from mavlink.dialect import mav

    service.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, 0.0)
    for seq in range(3):
        service.handle(wp(seq), GCS, 0.0)
    acks, t = [], 0.0
    while t < ACK_REPEAT_S * (ACK_REPEATS + 3):
        t += 0.05
        acks += [o.msg.type for o in service.tick(t) if o.msg.get_type() == "MISSION_ACK"]
    assert acks == [0] * ACK_REPEATS                   # ACCEPTED again, a bounded number of times
    service.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, t)
    for seq in range(3):
        service.handle(wp(seq), GCS, t)
    service.handle(mav.MAVLink_mission_request_list_message(1, 1, 0), GCS, t)   # the client moved on
    assert not [o for o in service.tick(t + 5 * ACK_REPEAT_S) if o.msg.get_type() == "MISSION_ACK"]


def test_an_item_asked_for_twice_in_a_row_is_sent_twice(service):
    from tests.test_mavlink_mission import GCS

    from mavlink.dialect import mav

    request = mav.MAVLink_mission_request_int_message(1, 1, 0, 0)
    assert len(service.handle(request, GCS, 0.0)) == 1
    assert len(service.handle(request, GCS, 0.5)) == 2


def test_the_re_request_timer_follows_a_fast_link_after_two_clean_round_trips(service):
    from mavlink.mission import REREQUEST_MIN_S, REREQUEST_S
    from tests.test_mavlink_mission import GCS, wp

    from mavlink.dialect import mav

    service.handle(mav.MAVLink_mission_count_message(1, 1, 10, 0), GCS, 0.0)
    assert service.uploads[0].rerequest_s == REREQUEST_S
    service.handle(wp(0), GCS, 0.002)
    service.handle(wp(1), GCS, 0.004)
    assert service.uploads[0].rerequest_s == REREQUEST_MIN_S
    assert requested(service.tick(0.004 + REREQUEST_MIN_S)) == [2]


def test_a_pipelined_download_whose_first_requests_were_lost_gets_them_with_the_first_that_arrives(service):
    from tests.test_mavlink_mission import GCS

    from mavlink.dialect import mav

    service.vehicle.set_mission(0, [service._home_item()] + [service._home_item().with_seq(i) for i in range(1, 8)])
    service.handle(mav.MAVLink_mission_request_list_message(1, 1, 0), GCS, 0.0)
    out = service.handle(mav.MAVLink_mission_request_int_message(1, 1, 2, 0), GCS, 0.0)
    assert [o.msg.seq for o in out] == [0, 1, 2]
    alone = service.handle(mav.MAVLink_mission_request_int_message(1, 1, 5, 1), GCS, 0.0)   # no list: no fill
    assert [o.msg.get_type() for o in alone] == ["MISSION_ACK"]   # (the fence store is empty)
