"""Mission protocol state machine, driven with pymavlink messages and the real Vehicle (no sockets)."""

from __future__ import annotations

import math
import struct

import pytest

from marv_autopilot.core.mission.items import MissionError
from marv_autopilot.core.params import ParamStore
from marv_autopilot.files.mission_store import MissionStore
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.mission import ABANDON_S, CAPACITY, MAX_RETRIES, REREQUEST_MIN_S, REREQUEST_S, MissionService
from mavlink.telemetry import Telemetry
from tests.support.mavlink_harness import HOME, stepped_vehicle

GCS = Sender(255, 190)
OTHER = Sender(254, 190)
pytestmark = pytest.mark.timeout(20)
LAT0, LON0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)


def wp(seq: int, mission_type: int = 0, **kw):
    """A MISSION_ITEM_INT waypoint ~11 m apart per seq, QGC style (frame 3 with degE7)."""
    f = dict(frame=3, command=16, current=0, autocontinue=1, p1=0.0, p2=0.0, p3=0.0, p4=0.0,
             x=LAT0 + 1000 * seq, y=LON0, z=0.0)
    f.update(kw)
    return mav.MAVLink_mission_item_int_message(1, 1, seq, f["frame"], f["command"], f["current"], f["autocontinue"],
                                                f["p1"], f["p2"], f["p3"], f["p4"], f["x"], f["y"], f["z"],
                                                mission_type)


def fence_item(seq: int, command: int = 5001, vertices: int = 4):
    corners = [(0, 0), (0, 5000), (5000, 5000), (5000, 0)]
    dx, dy = corners[seq % 4]
    return wp(seq, 1, frame=5, command=command, p1=float(vertices), p4=0.0, x=LAT0 + dx, y=LON0 + dy)


def rally_item(seq: int):
    return wp(seq, 2, frame=3, command=5100, p4=0.0, x=LAT0 + 3000 * (seq + 1))


def msgs(outs, kind=None):
    return [o.msg for o in outs if kind is None or o.msg.get_type() == kind]


def only(outs, kind):
    got = msgs(outs, kind)
    assert len(got) == 1, f"expected one {kind}, got {[m.get_type() for m in msgs(outs)]}"
    return got[0]


@pytest.fixture
def service(tmp_path):
    vehicle = stepped_vehicle()
    params = ParamStore()
    return MissionService(vehicle, MissionStore(tmp_path), Telemetry(vehicle, params))


def upload(service, items, sender=GCS, mission_type=0, t=0.0):
    """Answer each MISSION_REQUEST_INT with the item asked for; the final MISSION_ACK."""
    out = service.handle(mav.MAVLink_mission_count_message(1, 1, len(items), mission_type), sender, t)
    while True:
        req = msgs(out, "MISSION_REQUEST_INT")
        if not req:
            return only(out, "MISSION_ACK"), out
        assert req[0].mission_type == mission_type and req[0].target_system == sender.sysid
        out = service.handle(items[req[0].seq], sender, t)


def download(service, mission_type=0, sender=GCS):
    count = only(service.handle(mav.MAVLink_mission_request_list_message(1, 1, mission_type), sender, 0), "MISSION_COUNT")
    assert count.mission_type == mission_type
    return [only(service.handle(mav.MAVLink_mission_request_int_message(1, 1, s, mission_type), sender, 0),
                 "MISSION_ITEM_INT") for s in range(count.count)]


def test_upload_is_vehicle_driven_with_request_int_and_accepted_items_reach_the_vehicle(service):
    items = [wp(i) for i in range(20)]
    ack, _ = upload(service, items)
    assert ack.type == MissionError.ACCEPTED and ack.mission_type == 0
    stored = service.vehicle.plan.missions[0]
    assert [i.x for i in stored] == [m.x for m in items]
    assert {i.frame for i in stored[1:]} == {3}   # QGC's frame as it sent it (ArduPilot downloads 3 too)
    assert service.vehicle.mission_state == 2     # NOT_STARTED


def test_download_returns_home_at_seq_0_then_the_items_bit_for_bit(service):
    items = [wp(i, p1=float(i % 3), p2=5.0) for i in range(10)]
    upload(service, items)
    got = download(service)
    assert len(got) == 10
    home = got[0]
    assert (home.frame, home.x, home.y) == (0, LAT0, LON0)
    for sent, back in zip(items[1:], got[1:]):
        assert (back.seq, back.command, back.x, back.y, back.param1, back.param2, back.frame) == \
            (sent.seq, sent.command, sent.x, sent.y, sent.param1, sent.param2, sent.frame)
    assert sum(m.current for m in got) == 1


def test_qgc_nan_yaw_in_waypoints_is_accepted_and_downloaded_as_nan(service):
    ack, _ = upload(service, [wp(i, p4=float("nan")) for i in range(3)])
    assert ack.type == MissionError.ACCEPTED
    assert math.isnan(download(service)[2].param4)


def test_download_without_a_mission_is_home_only_and_beyond_the_end_is_invalid_sequence(service):
    assert len(download(service)) == 1
    out = service.handle(mav.MAVLink_mission_request_int_message(1, 1, 5, 0), GCS, 0)
    assert only(out, "MISSION_ACK").type == MissionError.INVALID_SEQUENCE


def test_legacy_mission_request_and_mission_item_are_tolerated(service):
    items = [mav.MAVLink_mission_item_message(1, 1, i, 3, 16, 0, 1, 0, 0, 0, 0, HOME[0] + i * 1e-4, HOME[1], 0, 0)
             for i in range(3)]
    ack, _ = upload(service, items)
    assert ack.type == MissionError.ACCEPTED
    assert service.vehicle.plan.missions[0][2].x == round((HOME[0] + 2e-4) * 1e7)
    out = service.handle(mav.MAVLink_mission_request_message(1, 1, 2, 0), GCS, 0)
    assert only(out, "MISSION_ITEM_INT").x == round((HOME[0] + 2e-4) * 1e7)


BAD_ITEMS = [
    (dict(frame=1), MissionError.UNSUPPORTED_FRAME),
    (dict(command=31337), MissionError.UNSUPPORTED),
    (dict(x=950_000_000), MissionError.INVALID_PARAM5_X),
    (dict(x=0, y=0), MissionError.INVALID_PARAM5_X),
    (dict(y=1_900_000_000), MissionError.INVALID_PARAM6_Y),
    (dict(z=float("nan")), MissionError.INVALID_PARAM7),
    (dict(p1=-1.0), MissionError.INVALID_PARAM1),
    (dict(p1=float("nan")), MissionError.INVALID_PARAM1),
    (dict(p2=5000.0), MissionError.INVALID_PARAM2),
    (dict(p3=float("inf")), MissionError.INVALID_PARAM3),
    (dict(command=177, frame=2, p1=99.0, p2=1.0, x=0, y=0), MissionError.INVALID_PARAM1),
    # items the boat only stores are still refused when malformed
    (dict(command=203, frame=99, x=0, y=0), MissionError.UNSUPPORTED_FRAME),            # DIGICAM, no such frame
    (dict(command=201, p1=3.0, x=950_000_000), MissionError.INVALID_PARAM5_X),        # ROI at 95° N
    (dict(command=201, p1=3.0, y=-1_900_000_000), MissionError.INVALID_PARAM6_Y),
    (dict(command=183, frame=2, p2=float("inf"), x=0, y=0), MissionError.INVALID_PARAM2),
    (dict(command=18, p1=0.0), MissionError.INVALID_PARAM1),                            # LOITER_TURNS, no turns
    (dict(command=115, frame=2, p1=400.0, x=0, y=0), MissionError.INVALID_PARAM1),      # CONDITION_YAW 400°
    (dict(command=178, frame=2, p1=1.0, p2=-1.0, p3=150.0, x=0, y=0), MissionError.INVALID_PARAM3),
]


def test_every_item_qgc_sends_is_stored_and_downloaded_unchanged(service):
    nan = float("nan")
    items = [wp(0), wp(1), wp(2, command=2000, frame=2, p2=2.0, p4=nan, x=0, y=0, z=nan),
             wp(3, command=205, frame=2, p1=-45.0, x=0, y=0, z=2.0), wp(4, command=183, frame=2, p1=9, p2=1900, x=0, y=0),
             wp(5, command=181, frame=2, p2=1.0, x=0, y=0), wp(6, command=201, p1=3.0),
             wp(7, command=1000, frame=2, p1=-30.0, p3=nan, p4=nan, x=0, y=0), wp(8, command=115, frame=2, p1=90.0, x=0, y=0),
             wp(9, command=194, frame=2, x=0, y=0), wp(10, command=18, p1=2.0, p3=15.0), wp(11, command=22)]
    ack, _ = upload(service, items)
    assert ack.type == MissionError.ACCEPTED
    got = [only(service.handle(mav.MAVLink_mission_request_int_message(1, 1, i, 0), GCS, 0.0), "MISSION_ITEM_INT")
           for i in range(len(items))]
    key = (lambda m: (m.seq, m.frame, m.command, m.x, m.y, m.autocontinue)
           + tuple(struct.pack("<f", v) for v in (m.param1, m.param2, m.param3, m.param4, m.z)))
    assert [key(m) for m in got[1:]] == [key(m) for m in items[1:]]



@pytest.mark.parametrize("bad,error", BAD_ITEMS)
def test_a_bad_item_fails_the_upload_with_its_precise_error_and_keeps_the_previous_mission(service, bad, error):
    upload(service, [wp(i) for i in range(5)])
    before = list(service.vehicle.plan.missions[0])
    items = [wp(i) for i in range(4)] + [wp(4, **bad)]
    ack, out = upload(service, items)
    assert ack.type == error
    assert msgs(out, "STATUSTEXT")
    assert service.vehicle.plan.missions[0] == before
    assert service.store.load(0) == before


def test_unsupported_mission_type_and_oversized_counts_are_refused(service):
    out = service.handle(mav.MAVLink_mission_count_message(1, 1, 3, 7), GCS, 0)
    ack = only(out, "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (MissionError.UNSUPPORTED, 7)
    out = service.handle(mav.MAVLink_mission_count_message(1, 1, CAPACITY + 1, 0), GCS, 0)
    assert only(out, "MISSION_ACK").type == MissionError.NO_SPACE
    out = service.handle(mav.MAVLink_mission_request_list_message(1, 1, 9), GCS, 0)
    assert only(out, "MISSION_ACK").type == MissionError.UNSUPPORTED


def test_a_second_sender_is_denied_while_an_upload_runs_and_the_first_completes(service):
    out = service.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, 0)
    assert only(out, "MISSION_REQUEST_INT").seq == 0
    for kind in (mav.MAVLink_mission_count_message(1, 1, 2, 0), mav.MAVLink_mission_clear_all_message(1, 1, 0),
                 mav.MAVLink_mission_write_partial_list_message(1, 1, 0, 0, 0)):
        denied = only(service.handle(kind, OTHER, 0.1), "MISSION_ACK")
        assert denied.type == MissionError.DENIED and denied.target_system == OTHER.sysid
    assert service.handle(wp(0), OTHER, 0.1) == []          # items from the other sender are ignored
    for seq in range(3):
        out = service.handle(wp(seq), GCS, 0.2)
    assert only(out, "MISSION_ACK").type == MissionError.ACCEPTED
    # fence uploads are a separate transfer and not blocked by a mission upload
    service.handle(mav.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 1)
    assert msgs(service.handle(mav.MAVLink_mission_count_message(1, 1, 4, 1), OTHER, 1), "MISSION_REQUEST_INT")


def test_missing_items_are_re_requested_then_the_upload_is_abandoned_keeping_the_old_mission(service):
    """Every other re-request looks one item further back: a client that fell back sits silent there."""
    upload(service, [wp(i) for i in range(3)])
    before = list(service.vehicle.plan.missions[0])
    service.handle(mav.MAVLink_mission_count_message(1, 1, 5, 0), GCS, 0.0)
    for seq in range(3):
        service.handle(wp(seq), GCS, 0.0)
    requests, t, cancelled = [], 0.0, None
    while t < ABANDON_S + 2 and cancelled is None:
        t += 0.05
        out = service.tick(t)
        requests += [(round(t, 2), m.seq) for m in msgs(out, "MISSION_REQUEST_INT")]
        acks = msgs(out, "MISSION_ACK")
        cancelled = acks[0] if acks else None
    assert [s for _t, s in requests][:9] == [3, 3, 2, 3, 1, 3, 0, 3, 0]
    assert requests[0][0] == pytest.approx(REREQUEST_MIN_S, abs=0.06)   # two instant round trips: a fast link
    assert len(requests) * REREQUEST_MIN_S == pytest.approx(MAX_RETRIES * REREQUEST_S, abs=REREQUEST_MIN_S)
    assert cancelled.type == MissionError.OPERATION_CANCELLED
    assert service.vehicle.plan.missions[0] == before and service.uploads == {}


def test_late_duplicates_are_dropped_gaps_re_requested_and_a_repeated_last_item_re_acked(service):
    service.handle(mav.MAVLink_mission_count_message(1, 1, 4, 0), GCS, 0)
    service.handle(wp(0), GCS, 0)
    service.handle(wp(1), GCS, 0)
    assert service.handle(wp(0), GCS, 0) == []                 # duplicate of an item we have
    assert only(service.handle(wp(3), GCS, 0), "MISSION_REQUEST_INT").seq == 2   # gap
    service.handle(wp(2), GCS, 0)
    assert only(service.handle(wp(3), GCS, 0), "MISSION_ACK").type == MissionError.ACCEPTED
    assert only(service.handle(wp(3), GCS, 1.0), "MISSION_ACK").type == MissionError.ACCEPTED
    assert len(service.vehicle.plan.missions[0]) == 4


def test_the_gcs_cancelling_keeps_the_previous_mission(service):
    upload(service, [wp(i) for i in range(3)])
    before = list(service.vehicle.plan.missions[0])
    service.handle(mav.MAVLink_mission_count_message(1, 1, 5, 0), GCS, 0)
    service.handle(wp(0), GCS, 0)
    service.handle(mav.MAVLink_mission_ack_message(1, 1, MissionError.OPERATION_CANCELLED, 0), GCS, 0)
    assert service.uploads == {} and service.vehicle.plan.missions[0] == before


def test_fence_and_rally_are_separate_stores_with_mission_type_echoed(service):
    upload(service, [wp(i) for i in range(3)])
    fence = [fence_item(i) for i in range(4)]
    ack, _ = upload(service, fence, mission_type=1)
    assert (ack.type, ack.mission_type) == (MissionError.ACCEPTED, 1)
    ack, _ = upload(service, [rally_item(i) for i in range(2)], mission_type=2)
    assert (ack.type, ack.mission_type) == (MissionError.ACCEPTED, 2)
    got_fence = download(service, 1)
    assert [(m.command, m.x, m.y, m.mission_type) for m in got_fence] == \
        [(5001, f.x, f.y, 1) for f in fence]
    assert [m.command for m in download(service, 2)] == [5100, 5100]
    assert len(download(service, 0)) == 3


def test_a_polygon_with_too_few_vertices_is_refused(service):
    ack, _ = upload(service, [fence_item(i, vertices=2) for i in range(2)], mission_type=1)
    assert ack.type == MissionError.INVALID_PARAM1


def test_count_zero_and_clear_all_clear_the_stores(service):
    upload(service, [wp(i) for i in range(3)])
    upload(service, [rally_item(0)], mission_type=2)
    ack = only(service.handle(mav.MAVLink_mission_count_message(1, 1, 0, 2), GCS, 0), "MISSION_ACK")
    assert ack.type == MissionError.ACCEPTED and service.vehicle.plan.missions[2] == []
    ack = only(service.handle(mav.MAVLink_mission_clear_all_message(1, 1, 255), GCS, 0), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (MissionError.ACCEPTED, 255)
    assert all(items == [] for items in service.vehicle.plan.missions.values())
    assert service.store.load(0) == []


def test_partial_write_replaces_only_the_given_range(service):
    upload(service, [wp(i) for i in range(6)])
    out = service.handle(mav.MAVLink_mission_write_partial_list_message(1, 1, 2, 3, 0), GCS, 0)
    assert only(out, "MISSION_REQUEST_INT").seq == 2
    service.handle(wp(2, y=LON0 + 777), GCS, 0)
    ack = only(service.handle(wp(3, y=LON0 + 888), GCS, 0), "MISSION_ACK")
    assert ack.type == MissionError.ACCEPTED
    assert [i.y - LON0 for i in service.vehicle.plan.missions[0]] == [0, 0, 777, 888, 0, 0]
    out = service.handle(mav.MAVLink_mission_write_partial_list_message(1, 1, 4, 9, 0), GCS, 0)
    assert only(out, "MISSION_ACK").type == MissionError.INVALID_SEQUENCE


def test_set_current_broadcasts_mission_current_and_reports_failure_by_statustext(service):
    upload(service, [wp(i) for i in range(5)])
    out = service.handle(mav.MAVLink_mission_set_current_message(1, 1, 3), GCS, 0)
    current = only(out, "MISSION_CURRENT")
    assert (current.seq, current.total) == (3, 4) and out[0].to is None
    out = service.handle(mav.MAVLink_mission_set_current_message(1, 1, 42), GCS, 0)
    assert msgs(out, "STATUSTEXT") and not msgs(out, "MISSION_CURRENT")
    assert service.vehicle.mission_seq == 3


def test_mission_item_with_current_2_is_a_guided_goto_not_an_upload(service):
    item = mav.MAVLink_mission_item_message(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, HOME[0] + 1e-3, HOME[1], 0, 0)
    ack = only(service.handle(item, GCS, 0), "MISSION_ACK")
    assert ack.type == MissionError.ACCEPTED
    assert service.vehicle.mode == 15 and service.vehicle.plan.missions[0] == []


def test_an_accepted_mission_is_persisted_for_the_next_start(tmp_path):
    vehicle = stepped_vehicle()
    service = MissionService(vehicle, MissionStore(tmp_path))
    upload(service, [wp(i) for i in range(4)])
    upload(service, [rally_item(0)], mission_type=2)
    after_restart = MissionStore(tmp_path)     # what the application loads at start
    assert after_restart.load(0) == vehicle.plan.missions[0] and after_restart.load(2) == vehicle.plan.missions[2]


def test_nan_coordinates_in_a_legacy_item_are_refused_not_crashed_on(service):
    item = mav.MAVLink_mission_item_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, math.nan, HOME[1], 0, 0)
    service.handle(mav.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 0)
    service.handle(wp(0), GCS, 0)
    assert only(service.handle(item, GCS, 0), "MISSION_ACK").type == MissionError.INVALID_PARAM5_X
