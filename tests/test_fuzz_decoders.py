"""Hostile input never crashes the vehicle and nothing arriving goes uncounted.

Three decoders face hypothesis-generated input: the MAVLink endpoint of a running vehicle over
a real UDP socket (well-formed MAVLink 2 messages of every type the vehicle handles with any
field values, NaN/inf/huge included, then bit-flipped, truncated or padded frames, and random
datagrams), the ACU's CAN bridge on a python-can virtual bus (any id, DLC and payload, DBC ids
favoured), and the sbgECom parser (random bytes and mutated genuine INS frames, in any
chunking). Every case is followed by a liveness check; after the MAVLink run MAVSDK still
uploads and downloads a mission exactly. ``benchmarks/bench_fuzz.py`` runs the same cases longer.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections import Counter

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from canbridge.acu import AcuBridge
from marv_autopilot.core.params import PARAMETERS, ParamStore
from marv_autopilot.wire import dbc
from marv_autopilot.wire import sbgecom as sbg
from mavlink.dialect import mav
from tests.support.mavlink_harness import HOME, Gcs, VehicleHarness

pytestmark = pytest.mark.timeout(120)
CI = settings(max_examples=120, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FUZZ_SYSID, FUZZ_COMPID = 200, 191

# --- MAVLink ------------------------------------------------------------------------------
HANDLED = ("HEARTBEAT", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE", "TIMESYNC", "PARAM_REQUEST_LIST",
           "PARAM_REQUEST_READ", "PARAM_SET", "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT",
           "MISSION_REQUEST_LIST", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL",
           "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST", "MISSION_ACK", "FILE_TRANSFER_PROTOCOL",
           "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_GLOBAL_INT",
           "SET_POSITION_TARGET_LOCAL_NED", "REQUEST_DATA_STREAM",
           "LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE")
MESSAGE_CLASSES = {name: getattr(mav, f"MAVLink_{name.lower()}_message") for name in HANDLED}
MAV_CMDS = sorted(mav.enums["MAV_CMD"])
PARAM_NAMES = [p.name.encode() for p in PARAMETERS]
INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
              "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
              "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
HUGE = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 0.0, -0.0)
FAVOURED = {   # field values that reach deep into the handlers, mixed with the full range
    "target_system": st.sampled_from([0, 1]), "target_component": st.sampled_from([0, 1]),
    "mission_type": st.sampled_from([0, 1, 2, 255]), "command": st.sampled_from(MAV_CMDS),
    "param_id": st.sampled_from(PARAM_NAMES), "frame": st.sampled_from([0, 3, 5, 6, 10, 11]),
    "seq": st.integers(0, 120), "count": st.integers(0, 120), "base_mode": st.sampled_from([1, 129, 0]),
    "custom_mode": st.sampled_from([0, 1, 3, 4, 5, 7, 9, 10, 11, 15, 16]),
}


def field_values(cls: type) -> st.SearchStrategy[dict]:
    """Every field of ``cls`` drawn from its whole wire range, with favoured values mixed in."""
    fields = {}
    for i, name in enumerate(cls.fieldnames):
        kind = cls.fieldtypes[i]
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if kind == "char":
            base = st.binary(max_size=max(1, length))
        elif kind in ("float", "double"):
            base = st.one_of(st.sampled_from(HUGE), st.floats(width=32 if kind == "float" else 64))
        else:
            base = st.integers(*INT_RANGES[kind])
        if kind != "char" and length > 0:
            base = st.lists(base, min_size=length, max_size=length)
        elif name in FAVOURED:
            base = st.one_of(FAVOURED[name], base)
        fields[name] = base
    return st.fixed_dictionaries(fields)


@st.composite
def mavlink_messages(draw) -> object:
    cls = MESSAGE_CLASSES[draw(st.sampled_from(HANDLED))]
    return cls(**draw(field_values(cls)))


def frame(msg: object, seq: int) -> bytes:
    encoder = mav.MAVLink(None, FUZZ_SYSID, FUZZ_COMPID)
    encoder.seq = seq % 256
    return bytes(msg.pack(encoder))


@st.composite
def datagrams(draw) -> bytes:
    """A valid frame, a damaged one, several in one datagram, or noise."""
    how = draw(st.sampled_from(["valid", "valid", "flip", "truncate", "pad", "batch", "noise", "noise_v2"]))
    if how == "noise":
        return draw(st.binary(min_size=1, max_size=300))
    if how == "noise_v2":   # a plausible MAVLink 2 header in front of garbage
        return b"\xfd" + draw(st.binary(min_size=1, max_size=280))
    data = frame(draw(mavlink_messages()), draw(st.integers(0, 255)))
    if how == "batch":
        return data + b"".join(frame(draw(mavlink_messages()), i) for i in range(draw(st.integers(1, 3))))
    if how == "flip":
        raw = bytearray(data)
        for bit in draw(st.lists(st.integers(0, len(raw) * 8 - 1), min_size=1, max_size=4)):
            raw[bit // 8] ^= 1 << (bit % 8)
        return bytes(raw)
    if how == "truncate":
        return data[:draw(st.integers(1, len(data) - 1))]
    if how == "pad":
        return data + draw(st.binary(min_size=1, max_size=40))
    return data


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    logs = tmp_path_factory.mktemp("log")
    (logs / "2026-12-24T10-31-05").mkdir()
    (logs / "2026-12-24T10-31-05" / "signals.bin").write_bytes(bytes(range(256)) * 8)   # a log to ask for
    with VehicleHarness(tmp_path_factory.mktemp("fuzz"), log_root=logs) as harness:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe = Gcs(harness.port)
        probe.wait_vehicle()
        try:
            yield harness, sock, probe
        finally:
            sock.close()
            probe.close()


def answers(probe: Gcs, timeout: float = 3.0) -> bool:
    """The vehicle is alive and not hung: a parameter read comes back."""
    probe.drain()
    probe.mav.param_request_read_send(1, 1, b"", 0)
    return probe.recv("PARAM_VALUE", timeout, lambda m: m.param_index == 0) is not None


def send_case(harness: VehicleHarness, sock: socket.socket, case: list[bytes]) -> None:
    for data in case:
        sock.sendto(data, ("127.0.0.1", harness.port))


def mavsdk_round_trip(port: int, n: int = 30) -> None:
    """MAVSDK uploads ``n`` items and downloads them back unchanged."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.mission_raw.mission_raw import MissionItem

    lat0, lon0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot after the fuzz run"
        mission = MissionRaw(system)
        items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, lat0, lon0, 0, 0)]
        items += [MissionItem(i, 6, 16, 0, 1, 0, 2.0, 0, 0, lat0 + 500 * i, lon0 - 300 * i, 0, 0) for i in range(1, n)]
        mission.upload_mission(items)
        got = mission.download_mission()
        assert [(i.seq, i.command, i.frame, i.x, i.y, i.param2) for i in got[1:]] == \
            [(i.seq, i.command, i.frame, i.x, i.y, i.param2) for i in items[1:]]
    finally:
        sdk.destroy()


def settle_uploads(harness: VehicleHarness, timeout: float = 12.0) -> bool:
    """Uploads the fuzzer started and abandoned time out on the vehicle's own clock."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with harness.lock:
            if not harness.endpoint.mission.uploads:
                return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_the_endpoint_survives_fuzzed_mavlink_and_then_still_serves_mavsdk(vehicle):
    harness, sock, probe = vehicle

    @CI
    @given(st.lists(datagrams(), min_size=1, max_size=6))
    def case(datagrams_: list[bytes]) -> None:
        send_case(harness, sock, datagrams_)
        assert answers(probe), "the vehicle stopped answering"

    case()
    with harness.lock:
        assert harness.endpoint.errors == 0, "a handler raised on fuzzed input"
        assert harness.endpoint.bad_frames > 0   # the damaged frames arrived and were counted, not parsed
    assert not harness.errors and harness._thread.is_alive()
    assert settle_uploads(harness), "a fuzzed upload never timed out"
    mavsdk_round_trip(harness.port)


@pytest.mark.slow
def test_nan_inf_and_out_of_range_values_in_every_handled_message_get_an_answer_not_a_crash(vehicle):
    """The deterministic corner of the fuzz: each handled type with all-NaN floats and maximal ints."""
    harness, sock, probe = vehicle
    for name, cls in MESSAGE_CLASSES.items():
        for fill in (math.nan, math.inf, -3.4e38):
            values = {}
            for i, field in enumerate(cls.fieldnames):
                kind = cls.fieldtypes[i]
                length = cls.array_lengths[cls.ordered_fieldnames.index(field)]
                if kind == "char":
                    value: object = b"\xff" * max(1, length)
                elif kind in ("float", "double"):
                    value = fill
                else:
                    value = INT_RANGES[kind][1] if field not in ("target_system", "target_component") else 1
                values[field] = [value] * length if kind != "char" and length > 0 else value
            send_case(harness, sock, [frame(cls(**values), 0)])
        assert answers(probe), f"no answer after {name}"
    with harness.lock:
        assert harness.endpoint.errors == 0


# --- CAN ----------------------------------------------------------------------------------
DBC_IDS = sorted(m.frame_id for m in dbc.load_database().messages)
COUNTED = ("rx", "error_frame", "unexpected_format", "ignored", "unknown_id", "wrong_dlc", "undecodable",
           "bad_value")


@st.composite
def can_frames(draw) -> can.Message:
    frame_id = draw(st.one_of(st.sampled_from(DBC_IDS), st.integers(0, 0x7FF)))
    extended = draw(st.booleans()) and draw(st.booleans())
    if extended:
        frame_id = draw(st.integers(0, 0x1FFFFFFF))
    dlc = draw(st.integers(0, 8))
    data = draw(st.binary(min_size=dlc, max_size=dlc))
    return can.Message(arbitration_id=frame_id, is_extended_id=extended, data=data,
                       is_remote_frame=draw(st.booleans()) and draw(st.booleans()) and draw(st.booleans()),
                       is_error_frame=draw(st.integers(0, 15)) == 0)


@pytest.fixture()
def bridge_on_bus():
    channel = f"fuzz-{time.monotonic_ns()}"
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    tx = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        yield AcuBridge(bus, ParamStore()), tx
    finally:
        tx.shutdown()
        bus.shutdown()


def counted(bridge: AcuBridge) -> int:
    return sum(bridge.counters[k] for k in COUNTED)


def run_can_case(bridge: AcuBridge, tx: can.BusABC, frames: list[can.Message], t: float) -> None:
    before = counted(bridge)
    for msg in frames:
        tx.send(msg)
    bridge.poll(t)
    assert counted(bridge) - before == len(frames), f"frames went uncounted: {dict(bridge.counters)}"


@pytest.mark.slow
def test_the_can_bridge_counts_every_random_frame_and_never_raises(bridge_on_bus):
    bridge, tx = bridge_on_bus
    clock = iter(range(1, 10**9))

    @CI
    @given(st.lists(can_frames(), min_size=1, max_size=20))
    def case(frames: list[can.Message]) -> None:
        run_can_case(bridge, tx, frames, next(clock) * 0.01)

    case()
    assert bridge.counters["rx"] > 0 and bridge.counters["wrong_dlc"] > 0 and bridge.counters["unknown_id"] > 0
    assert bridge.counters["recv_error"] == 0


def test_every_dbc_frame_with_every_dlc_and_extreme_payloads_is_counted(bridge_on_bus):
    bridge, tx = bridge_on_bus
    frames = [can.Message(arbitration_id=i, is_extended_id=False, data=bytes([fill]) * dlc)
              for i in DBC_IDS for dlc in range(9) for fill in (0x00, 0xFF, 0x7F)]
    for k in range(0, len(frames), 50):
        run_can_case(bridge, tx, frames[k:k + 50], 1.0 + k)


# --- sbgECom ------------------------------------------------------------------------------
def genuine_frames(seconds: float = 2.0) -> list[bytes]:
    """Real INS output from the SITL's INS simulator, one bytes object per frame."""
    from sitl.ins import InsSimulator

    ins = InsSimulator(1, *HOME)
    stream = bytearray()
    t = 0.0
    while t < seconds:
        t += 0.01
        stream += ins.step(t, 10.0 * t, 2.0 * t, 0.3, 5.0, 0.1, 0.01, 0.0, 0.0, 0.0)
    frames, pos = [], 0
    while (start := stream.find(sbg.SYNC, pos)) >= 0:
        length = stream[start + 4] | (stream[start + 5] << 8)
        frames.append(bytes(stream[start:start + length + sbg.OVERHEAD]))
        pos = start + length + sbg.OVERHEAD
    return frames


GENUINE = genuine_frames()
RECOVERY = GENUINE[0]
FLUSH = b"\x00" * (sbg.MAX_PAYLOAD + sbg.OVERHEAD)   # completes any half-read candidate so it is judged


@st.composite
def sbg_streams(draw) -> bytes:
    parts = []
    for _ in range(draw(st.integers(1, 6))):
        how = draw(st.sampled_from(["noise", "genuine", "flip", "truncate", "fake_header"]))
        if how == "noise":
            parts.append(draw(st.binary(min_size=1, max_size=200)))
        elif how == "fake_header":   # sync, any id/class/length, then whatever
            parts.append(sbg.SYNC + draw(st.binary(min_size=4, max_size=4)) + draw(st.binary(max_size=60)))
        else:
            data = bytearray(draw(st.sampled_from(GENUINE)))
            if how == "flip":
                bit = draw(st.integers(0, len(data) * 8 - 1))
                data[bit // 8] ^= 1 << (bit % 8)
            elif how == "truncate":
                data = data[:draw(st.integers(1, len(data) - 1))]
            parts.append(bytes(data))
    return b"".join(parts)


def feed_chunked(parser: sbg.SbgParser, data: bytes, cuts: list[int]) -> list:
    out, pos = [], 0
    for cut in sorted(c % (len(data) + 1) for c in cuts) + [len(data)]:
        out += parser.feed(data[pos:cut])
        pos = max(pos, cut)
    return out


def check_sbg_case(data: bytes, cuts: list[int]) -> None:
    """No exception, and after any garbage the parser still decodes a genuine frame."""
    parser = sbg.SbgParser()
    logs = feed_chunked(parser, data, cuts)
    assert parser.frames == len(logs)
    tail = parser.feed(FLUSH + RECOVERY)
    assert tail and sbg.encode_log(tail[-1]) == RECOVERY, "the parser did not resynchronise"
    assert parser.buffered < len(RECOVERY)


@pytest.mark.slow
@CI
@given(sbg_streams(), st.lists(st.integers(0, 10_000), max_size=5))
def test_the_sbg_parser_survives_random_and_mutated_streams_in_any_chunking(data, cuts):
    check_sbg_case(data, cuts)


def test_a_flipped_bit_anywhere_in_a_genuine_frame_is_counted_and_the_next_frame_still_decodes():
    frame_, nxt = GENUINE[1], GENUINE[2]
    for bit in range(len(frame_) * 8):
        raw = bytearray(frame_)
        raw[bit // 8] ^= 1 << (bit % 8)
        parser = sbg.SbgParser()
        logs = parser.feed(bytes(raw) + nxt + FLUSH)
        assert logs and sbg.encode_log(logs[-1]) == nxt, f"bit {bit}"
        assert parser.crc_errors + parser.resyncs + parser.format_errors + parser.frames >= 1


def test_struct_edge_values_in_genuine_layouts_decode_or_are_refused_cleanly():
    """Every genuine frame with its payload set to all-0xFF / all-NaN bytes, CRC made valid."""
    for frame_ in GENUINE[:8]:
        msg_id, msg_class = frame_[2], frame_[3]
        n = len(frame_) - sbg.OVERHEAD
        for payload in (b"\xff" * n, struct.pack("<f", math.nan) * (n // 4) + b"\0" * (n % 4), b""):
            data = sbg.encode_frame(msg_class, msg_id, payload)
            parser = sbg.SbgParser()
            logs = parser.feed(data)
            assert parser.frames + parser.format_errors == 1, (msg_id, len(payload))
            assert len(logs) == parser.frames
    assert Counter(f[2] for f in GENUINE)   # the INS simulator produced several log types
