"""The log protocol: the run folders' DataFlash logs listed, sent in paced LOG_DATA, erased only when safe."""

from __future__ import annotations

import time

import pytest

from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.logs import CHUNK, NETWORK_RATE_HZ, RADIO_RATE_HZ, LogService, RunLogs

GCS = Sender(255, 190)
RUNS = ("2026-12-24T10-31-05", "2026-12-24T11-00-00", "2026-12-24T11-00-00-2")
pytestmark = pytest.mark.timeout(20)


@pytest.fixture
def root(tmp_path):
    root = tmp_path / "log"
    for i, name in enumerate(RUNS):
        (root / name).mkdir(parents=True)
        (root / name / "signals.bin").write_bytes(bytes((i + j) % 251 for j in range(1000 + 900 * i)))
    (root / "not-a-run").mkdir()
    (root / "not-a-run" / "signals.bin").write_bytes(b"x")
    (root / "2026-12-24T12-00-00").mkdir()           # a run without a DataFlash log: not a log
    return root


def service_for(root, armed=False, current=None):
    state = {"armed": armed}
    return LogService(RunLogs(root, current), lambda: state["armed"]), state


def run_until_idle(service, t=0.0, limit=10_000):
    """Tick at 50 Hz until nothing more goes out; the messages sent and the largest tick."""
    sent, largest = [], 0
    for _ in range(limit):
        t += 0.02
        out = service.tick(t)
        largest = max(largest, len(out))
        assert all(o.to == GCS for o in out)              # to the requester, not to every link
        sent += [o.msg for o in out]
        if not out and not service._entries and all(not tr.ranges for tr in service._transfers.values()):
            break
    return sent, largest


def test_the_list_names_every_run_with_a_dataflash_log_oldest_first(root):
    service, _ = service_for(root)
    assert service.handle(mav.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF), GCS, 0.0) == []
    entries, _ = run_until_idle(service)
    assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in entries] == [(1, 3, 3, 1000), (2, 3, 3, 1900),
                                                                            (3, 3, 3, 2800)]
    assert entries[0].time_utc == int(time.mktime(time.strptime(RUNS[0], "%Y-%m-%dT%H-%M-%S")))
    service.handle(mav.MAVLink_log_request_list_message(1, 1, 2, 2), GCS, 0.0)
    assert [e.id for e in run_until_idle(service)[0]] == [2]


def test_no_logs_is_one_entry_saying_so(tmp_path):
    service, _ = service_for(tmp_path / "empty")
    out = service.handle(mav.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF), GCS, 0.0)
    assert [(o.msg.num_logs, o.msg.id) for o in out] == [(0, 0)]


def test_a_whole_log_arrives_in_paced_chunks_and_ends_short(root):
    service, _ = service_for(root)
    service.handle(mav.MAVLink_log_request_data_message(1, 1, 2, 0, 0xFFFFFFFF), GCS, 0.0)
    data, largest = run_until_idle(service)
    assert b"".join(bytes(m.data[:m.count]) for m in data) == (root / RUNS[1] / "signals.bin").read_bytes()
    assert [m.ofs for m in data] == [i * CHUNK for i in range(len(data))]
    assert data[-1].count == 1900 % CHUNK and all(m.count == CHUNK for m in data[:-1])
    assert largest <= 20                                  # at most 20 LOG_DATA per 50 Hz tick


def test_a_log_ending_on_a_full_chunk_ends_with_an_empty_one(tmp_path):
    (tmp_path / RUNS[0]).mkdir()
    (tmp_path / RUNS[0] / "signals.bin").write_bytes(b"\1" * (CHUNK * 3))
    service, _ = service_for(tmp_path)
    service.handle(mav.MAVLink_log_request_data_message(1, 1, 1, 0, 0xFFFFFFFF), GCS, 0.0)
    data, _ = run_until_idle(service)
    assert [(m.ofs, m.count) for m in data] == [(0, 90), (90, 90), (180, 90), (270, 0)]


def test_missing_ranges_asked_together_are_all_served_in_order(root):
    service, _ = service_for(root)
    for ofs, count in ((180, 90), (900, 200), (2000, 50)):   # the last one starts past the end
        service.handle(mav.MAVLink_log_request_data_message(1, 1, 1, ofs, count), GCS, 0.0)
    data, _ = run_until_idle(service)
    assert [(m.ofs, m.count) for m in data] == [(180, 90), (900, 90), (990, 10), (2000, 0)]


def test_request_end_stops_a_transfer(root):
    service, _ = service_for(root)
    service.handle(mav.MAVLink_log_request_data_message(1, 1, 3, 0, 0xFFFFFFFF), GCS, 0.0)
    assert service.tick(0.02)
    service.handle(mav.MAVLink_log_request_end_message(1, 1), GCS, 0.0)
    assert service.tick(0.04) == [] and service._transfers == {}


def test_an_unknown_log_is_answered_with_a_warning(root):
    service, _ = service_for(root)
    out = service.handle(mav.MAVLink_log_request_data_message(1, 1, 9, 0, 90), GCS, 0.0)
    assert [o.msg.get_type() for o in out] == ["STATUSTEXT"] and b"No log 9" in out[0].msg.text.encode()


def test_erase_keeps_the_run_being_written_and_waits_for_disarm(root):
    current = root / RUNS[2]
    service, state = service_for(root, armed=True, current=current)
    out = service.handle(mav.MAVLink_log_erase_message(1, 1), GCS, 0.0)
    assert "disarm" in out[0].msg.text and all((root / r).exists() for r in RUNS)
    state["armed"] = False
    out = service.handle(mav.MAVLink_log_erase_message(1, 1), GCS, 0.0)
    assert "Erased 3 logs" in out[0].msg.text               # two runs and the one without a .bin
    assert [p.name for p in root.iterdir() if p.name[0] == "2"] == [RUNS[2]]
    assert (root / "not-a-run").exists()                    # not a run folder: not ours to remove


def test_the_tlog_keeps_the_requests_but_not_the_file_contents_sent(root, tmp_path):
    from pymavlink import mavutil

    from marv_autopilot.core.params import ParamStore
    from mavlink.endpoint import MavlinkEndpoint
    from mavlink.tlog import TlogWriter
    from tests.support.mavlink_harness import Gcs, stepped_vehicle

    params = ParamStore()
    tlog = TlogWriter(tmp_path / "mavlink.tlog")
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0"], stepped_vehicle(params), params, tlog=tlog, log_root=root)
    gcs = Gcs(endpoint.links[0].port)
    try:
        gcs.mav.log_request_data_send(1, 1, 1, 0, 0xFFFFFFFF)
        got, t = [], 0.0
        while len(got) < 12 and t < 5.0:
            endpoint.wait(0.02)
            endpoint.poll(t)
            endpoint.tick(t)
            t += 0.02
            while (m := gcs.conn.recv_match(type="LOG_DATA", blocking=False)) is not None:
                got.append(m)
        assert len(got) == 12                              # 1000 bytes: 11 full chunks and the rest
    finally:
        gcs.close()
        endpoint.close()
        tlog.close()
    kinds = set()
    reader = mavutil.mavlink_connection(str(tmp_path / "mavlink.tlog"))
    while (m := reader.recv_match()) is not None:
        kinds.add(m.get_type())
    assert "LOG_REQUEST_DATA" in kinds and "HEARTBEAT" in kinds and "LOG_DATA" not in kinds


def test_on_a_telemetry_radio_a_download_keeps_to_the_radios_pace(root):
    service = LogService(RunLogs(root), lambda: False, on_radio=lambda sender: True)
    service.handle(mav.MAVLink_log_request_data_message(1, 1, 3, 0, 0xFFFFFFFF), GCS, 0.0)
    sent = [o for i in range(1, 101) for o in service.tick(i * 0.02)]      # 2 s at 50 Hz
    assert len(sent) == pytest.approx(2 * RADIO_RATE_HZ, abs=1)
    network = LogService(RunLogs(root), lambda: False)
    network.handle(mav.MAVLink_log_request_data_message(1, 1, 3, 0, 0xFFFFFFFF), GCS, 0.0)
    assert len([o for i in range(1, 11) for o in network.tick(i * 0.02)]) == 2800 // CHUNK + 1   # all of it


def test_the_endpoint_paces_a_transfer_by_the_link_it_goes_out_on(root):
    import os

    from marv_autopilot.core.params import ParamStore
    from mavlink.endpoint import MavlinkEndpoint
    from mavlink.links import SerialLink
    from tests.support.mavlink_harness import stepped_vehicle

    master, slave = os.openpty()
    params = ParamStore()
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0", f"{os.ttyname(slave)}:57600"], stepped_vehicle(params), params,
                               log_root=root)
    try:
        radio = next(link for link in endpoint.links if isinstance(link, SerialLink)).peers[0]
        for route, expected in ((radio, RADIO_RATE_HZ), (None, NETWORK_RATE_HZ)):
            sender = Sender(255, 190, route)
            endpoint.logs.handle(mav.MAVLink_log_request_data_message(1, 1, 1, 0, 90), sender, 0.0)
            assert endpoint.logs._transfers[(255, 190)].pacer.rate_hz == expected
            endpoint.logs.handle(mav.MAVLink_log_request_end_message(1, 1), sender, 0.0)
    finally:
        endpoint.close()
        os.close(master)
        os.close(slave)


def test_a_list_asked_again_before_it_is_sent_is_sent_once(root):
    service, _ = service_for(root)
    for _ in range(3):
        service.handle(mav.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF), GCS, 0.0)
    assert [e.id for e in run_until_idle(service)[0]] == [1, 2, 3]


def test_the_log_being_written_is_served_as_far_as_it_is_at_each_request(root):
    service, _ = service_for(root, current=root / RUNS[2])
    log = root / RUNS[2] / "signals.bin"
    service.handle(mav.MAVLink_log_request_data_message(1, 1, 3, 0, 0xFFFFFFFF), GCS, 0.0)
    first, _ = run_until_idle(service)
    with log.open("ab") as f:
        f.write(b"\7" * 500)                                 # the run logs on
    service.handle(mav.MAVLink_log_request_data_message(1, 1, 3, 2800, 0xFFFFFFFF), GCS, 1.0)
    more, _ = run_until_idle(service, t=1.0)
    data = b"".join(bytes(m.data[:m.count]) for m in first + more)
    assert data == log.read_bytes() and more[-1].count == 500 % CHUNK


def test_a_link_declared_a_radio_paces_transfers_as_one(root):
    from marv_autopilot.core.params import ParamStore
    from mavlink.endpoint import MavlinkEndpoint
    from tests.support.mavlink_harness import stepped_vehicle

    params = ParamStore()
    endpoint = MavlinkEndpoint(["udpin:127.0.0.1:0?radio=57600"], stepped_vehicle(params), params, log_root=root)
    try:
        peer = endpoint.links[0]._peer(("127.0.0.1", 9), 0.0)
        endpoint.logs.handle(mav.MAVLink_log_request_data_message(1, 1, 1, 0, 90), Sender(255, 190, peer), 0.0)
        assert endpoint.logs._transfers[(255, 190)].pacer.rate_hz == RADIO_RATE_HZ
    finally:
        endpoint.close()
