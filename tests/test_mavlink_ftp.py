"""MAVFTP: param.pck, the run logs read-only, listings, CRC, bursts, and nothing outside its roots."""

from __future__ import annotations

import struct

import pytest
from MAVProxy.modules.lib.param_ftp import ftp_param_decode

from marv_autopilot.core.params import ParamStore
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.ftp import (DATA_LEN, ERR_EOF, ERR_FAIL, ERR_FILE_NOT_FOUND, ERR_FILE_PROTECTED, ERR_INVALID_SESSION,
                         ERR_NO_SESSIONS, ERR_UNKNOWN_COMMAND, MAX_SESSIONS, OP_ACK, OP_BURST_READ, OP_CRC32,
                         OP_LIST, OP_NAK, OP_OPEN_RO, OP_READ, OP_RESET, OP_TERMINATE, WRITE_OPS, FtpService, crc32,
                         RADIO_RATE_HZ, ftp_payload, param_pck)
from mavlink.logs import RunLogs

GCS = Sender(255, 190)
RUN = "2026-12-24T10-31-05"
pytestmark = pytest.mark.timeout(20)


def request(seq: int, opcode: int, data: bytes = b"", session: int = 0, offset: int = 0, size: int | None = None):
    payload = ftp_payload(seq, session, opcode, 0, data, offset)
    if size is not None:
        payload[4] = size
    return mav.MAVLink_file_transfer_protocol_message(0, 1, 1, payload)


def decode(msg):
    raw = bytes(msg.payload)
    seq, session, opcode, size, req, burst, _pad, offset = struct.unpack("<HBBBBBBI", raw[:12])
    return {"seq": seq, "session": session, "opcode": opcode, "req": req, "burst": burst, "offset": offset,
            "data": raw[12:12 + size]}


def answer(service, msg, t: float = 0.0):
    out = service.handle(msg, GCS, t)
    assert len(out) == 1 and out[0].to == GCS
    assert (out[0].msg.target_system, out[0].msg.target_component) == (255, 190)
    return decode(out[0].msg)


@pytest.fixture
def logs(tmp_path):
    run = tmp_path / "log" / RUN
    run.mkdir(parents=True)
    (run / "signals.bin").write_bytes(bytes(range(256)) * 40)          # 10240 bytes
    (run / "signals.csv").write_text("# marv-signal-log 1\nt\n0.0\n")
    (run / "signing.json").write_text('{"key": "secret"}')             # never served, even if put here
    (tmp_path / "log" / "signing.json").write_text('{"key": "secret"}')
    (tmp_path / "state").mkdir()
    (tmp_path / "state" / "signing.json").write_text('{"key": "secret"}')
    (run / "escape").symlink_to(tmp_path / "state" / "signing.json")
    return RunLogs(tmp_path / "log", run)


@pytest.fixture
def service(logs, tmp_path):
    return FtpService(ParamStore(), logs)


def bitwise_crc32(data: bytes) -> int:
    """The CRC ArduPilot's crc_crc32 and MAVSDK compute: reflected 0xEDB88320, from 0, no final inversion."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def read_all(service, path: str, session: int = 1) -> bytes:
    opened = answer(service, request(1, OP_OPEN_RO, path.encode(), session))
    assert opened["opcode"] == OP_ACK, opened
    size = struct.unpack("<I", opened["data"])[0]
    got, seq = b"", 2
    while True:
        r = answer(service, request(seq, OP_READ, session=session, offset=len(got), size=DATA_LEN))
        seq += 1
        if r["opcode"] == OP_NAK:
            assert r["data"] == bytes([ERR_EOF])
            break
        assert r["offset"] == len(got)
        got += r["data"]
    assert len(got) == size
    assert answer(service, request(seq, OP_TERMINATE, session=session))["opcode"] == OP_ACK
    return got


def test_param_pck_decodes_in_mavproxy_to_every_parameter_with_its_value_and_default(tmp_path):
    store = ParamStore()
    store.set("WP_SPEED", 4.5)
    store.set("FS_GCS_ENABLE", 2)
    plain = ftp_param_decode(param_pck(store))
    assert [n.decode() for n, _v, _t in plain.params] == [p.name for p in store]
    values = {n.decode(): v for n, v, _t in plain.params}
    assert values["WP_SPEED"] == 4.5 and values["FS_GCS_ENABLE"] == 2
    assert all(values[p.name] == pytest.approx(store[p.name], rel=1e-6) for p in store)
    defaults = ftp_param_decode(param_pck(store, with_defaults=True))
    by_name = {n.decode(): v for n, v, _t in defaults.defaults}
    assert by_name["WP_SPEED"] == pytest.approx([p.default for p in store if p.name == "WP_SPEED"][0])
    assert {n.decode(): t for n, _v, t in plain.params}["FS_GCS_ENABLE"] == 3    # an INT32, not a float


def test_param_pck_is_read_through_the_protocol(service):
    data = read_all(service, "@PARAM/param.pck?withdefaults=1")
    assert len(ftp_param_decode(data).params) == len(service.params)


def test_a_run_log_is_read_back_byte_for_byte_and_its_crc_is_ardupilots(service, logs):
    path = f"/logs/{RUN}/signals.bin"
    data = read_all(service, path)
    assert data == (logs.root / RUN / "signals.bin").read_bytes()
    assert crc32(data) == bitwise_crc32(data)
    assert service.handle(request(9, OP_CRC32, path.encode()), GCS, 0.0) == []        # summed in tick
    out = service.tick(0.02)
    r = decode(out[0].msg)
    assert r["opcode"] == OP_ACK and r["req"] == OP_CRC32 and struct.unpack("<I", r["data"])[0] == crc32(data)


def test_a_burst_sends_the_file_paced_in_ticks_with_the_last_packet_marked(service, logs):
    answer(service, request(1, OP_OPEN_RO, f"logs/{RUN}/signals.bin".encode(), session=4))
    assert service.handle(request(2, OP_BURST_READ, session=4, size=DATA_LEN), GCS, 0.0) == []
    packets, t = [], 0.0
    while service._bursts:
        t += 0.02
        out = service.tick(t)
        assert len(out) <= 20                       # bounded per control tick
        packets += [decode(o.msg) for o in out]
    data = b"".join(p["data"] for p in packets)
    assert data == (logs.root / RUN / "signals.bin").read_bytes()
    assert [p["offset"] for p in packets] == [i * DATA_LEN for i in range(len(packets))]
    assert all(p["session"] == 4 and p["req"] == OP_BURST_READ for p in packets)
    assert [p["burst"] for p in packets] == [0] * (len(packets) - 1) + [1]
    assert [p["seq"] for p in packets] == list(range(3, 3 + len(packets)))
    assert answer(service, request(9, OP_BURST_READ, session=4, offset=len(data)))["data"] == bytes([ERR_EOF])


def test_listings_show_the_roots_the_runs_and_their_files_never_the_signing_store(service):
    root = answer(service, request(1, OP_LIST, b"/"))
    assert root["data"].split(b"\0")[:-1] == [b"D@PARAM", b"Dlogs"]
    assert answer(service, request(2, OP_LIST, b"/logs"))["data"] == f"D{RUN}\0".encode()
    files = answer(service, request(3, OP_LIST, f"/logs/{RUN}".encode()))["data"].split(b"\0")[:-1]
    assert files == [b"Fsignals.bin\t10240", b"Fsignals.csv\t26"]            # no signing.json, no symlink
    past_end = answer(service, request(4, OP_LIST, f"/logs/{RUN}".encode(), offset=2))
    assert past_end["opcode"] == OP_NAK and past_end["data"] == bytes([ERR_EOF])
    assert answer(service, request(5, OP_LIST, b"@PARAM"))["data"].startswith(b"Fparam.pck\t")


@pytest.mark.parametrize("path, error", [
    (f"/logs/{RUN}/signing.json", ERR_FILE_PROTECTED),
    (f"/logs/{RUN}/escape", ERR_FILE_PROTECTED),
    (f"/logs/{RUN}/../signing.json", ERR_FILE_PROTECTED),
    ("/logs/../state/signing.json", ERR_FILE_PROTECTED),
    ("/logs/signing.json", ERR_FILE_NOT_FOUND),
    ("/logs/../../../etc/passwd", ERR_FILE_PROTECTED),
    ("/etc/passwd", ERR_FILE_PROTECTED),
    ("state/signing.json", ERR_FILE_PROTECTED),
    (f"/logs/{RUN}/missing.bin", ERR_FILE_NOT_FOUND),
    ("/logs/not-a-run/signals.bin", ERR_FILE_NOT_FOUND),
    ("@PARAM/other.pck", ERR_FILE_PROTECTED),
])
def test_nothing_outside_the_roots_is_opened_listed_or_summed(service, path, error):
    for opcode in (OP_OPEN_RO, OP_CRC32):
        r = answer(service, request(1 + opcode, opcode, path.encode(), session=2))
        assert r["opcode"] == OP_NAK and r["data"] == bytes([error]), (opcode, r)
    listed = answer(service, request(50, OP_LIST, path.encode()))
    assert listed["opcode"] == OP_NAK


@pytest.mark.parametrize("opcode", sorted(WRITE_OPS))
def test_writes_and_removes_are_refused_clearly(service, opcode):
    r = answer(service, request(1, opcode, f"/logs/{RUN}/signals.bin".encode()))
    assert r["opcode"] == OP_NAK and r["data"] == bytes([ERR_FILE_PROTECTED]) and r["req"] == opcode


def test_sessions_are_the_clients_numbers_bounded_checked_and_reset(service):
    path = f"/logs/{RUN}/signals.csv".encode()
    for session in range(MAX_SESSIONS):
        assert answer(service, request(10 + session, OP_OPEN_RO, path, session))["session"] == session
    assert answer(service, request(30, OP_OPEN_RO, path, 200))["data"] == bytes([ERR_NO_SESSIONS])
    assert answer(service, request(31, OP_OPEN_RO, path, 3))["data"] == bytes([ERR_FAIL])   # already open
    assert answer(service, request(32, OP_READ, session=99))["data"] == bytes([ERR_INVALID_SESSION])
    other = Sender(254, 190)
    stolen = service.handle(request(33, OP_READ, session=1), other, 0.0)
    assert decode(stolen[0].msg)["data"] == bytes([ERR_INVALID_SESSION])          # not its session
    assert answer(service, request(34, OP_RESET))["opcode"] == OP_ACK
    assert answer(service, request(35, OP_OPEN_RO, path, 3))["opcode"] == OP_ACK


def test_an_idle_session_expires(service):
    path = f"/logs/{RUN}/signals.csv".encode()
    answer(service, request(1, OP_OPEN_RO, path, 0), t=0.0)
    assert answer(service, request(2, OP_READ, session=0), t=60.0)["data"] == bytes([ERR_INVALID_SESSION])


def test_a_repeated_request_gets_the_same_reply(service):
    first = service.handle(request(65535, OP_OPEN_RO, b"@PARAM/param.pck"), GCS, 0.0)
    again = service.handle(request(65535, OP_OPEN_RO, b"@PARAM/param.pck"), GCS, 0.0)
    assert bytes(first[0].msg.payload) == bytes(again[0].msg.payload)
    assert decode(first[0].msg)["seq"] == 0 and decode(first[0].msg)["opcode"] == OP_ACK   # seq wraps


def test_unknown_opcodes_and_other_networks(service):
    assert answer(service, request(1, 77))["data"] == bytes([ERR_UNKNOWN_COMMAND])
    msg = mav.MAVLink_file_transfer_protocol_message(3, 1, 1, ftp_payload(0, 0, OP_OPEN_RO, 0))
    assert service.handle(msg, GCS, 0.0) == []


def test_without_a_log_folder_only_the_parameters_exist(tmp_path):
    service = FtpService(ParamStore(), RunLogs(None))
    assert answer(service, request(1, OP_LIST, b"/"))["data"] == b"D@PARAM\0"
    assert answer(service, request(2, OP_OPEN_RO, f"/logs/{RUN}/signals.bin".encode()))["opcode"] == OP_NAK
    assert answer(service, request(3, OP_TERMINATE))["opcode"] == OP_ACK
    assert answer(service, request(4, OP_RESET))["opcode"] == OP_ACK


def test_on_a_telemetry_radio_a_burst_keeps_to_the_radios_pace(logs, tmp_path):
    service = FtpService(ParamStore(), logs, on_radio=lambda sender: True)
    answer(service, request(1, OP_OPEN_RO, f"logs/{RUN}/signals.bin".encode(), session=1))
    service.handle(request(2, OP_BURST_READ, session=1, size=DATA_LEN), GCS, 0.0)
    sent = [o for i in range(1, 251) for o in service.tick(i * 0.02)]      # 5 s at 50 Hz
    assert len(sent) == pytest.approx(5 * RADIO_RATE_HZ, abs=1)


def test_two_sessions_counting_the_same_sequence_numbers_each_get_their_own_reply(service):
    param = answer(service, request(0, OP_OPEN_RO, b"@PARAM/param.pck", session=1))
    listing = answer(service, request(0, OP_LIST, b"/logs", session=2))        # seq 0 again, another session
    assert param["req"] == OP_OPEN_RO and listing["req"] == OP_LIST and listing["data"] == f"D{RUN}\0".encode()
    again = answer(service, request(0, OP_OPEN_RO, b"@PARAM/param.pck", session=1))   # a true retry
    assert again == param
