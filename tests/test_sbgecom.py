"""sbgECom parser and generator against the reference's vectors and corrupted streams."""

from __future__ import annotations

import dataclasses
import math
import random
import struct

import pytest

from marv_autopilot.wire import sbgecom as sbg

VECTORS = {
    "info": "FF5A0410000079F733",
    "euler": "FF5A0600200040420F00CDCCCC3DCDCC4CBDDB0FC93F0AD7233C0AD7233C0AD7A33CF42D0008D95B33",
    "nav": "FF5A0800480040420F00000020400000A0BF0000803DCDCC4C3DCDCC4C3DCDCCCC3D9757AEB7CDDC4C40FB5DD89AAD4C2740"
           "0000000000002940000019420000003F0000003F0000803FF42D0008AC3233",
    "utc": "FF5A0200150040420F00A700E507060F0C1E2D0065CD1D4C55FC0C3AD833",
    "hdt": "FF5A0F001E0040420F0040004C55FC0C0000B7420000803E000080BF0000003F3333F33F42F233",
    "status": "FF5A01001A0040420F007F000000630000000F000000000000000000100E0000A1EA33",
    "imu": "FF5A03003A0040420F00FF0300000000000000000AE81CC16F12833A6F1203BB0000003F00000E4200000000000000000AE8"
           "1CC16F12833A6F1203BB0000003FF3C033",
    "pos": "FF5A0E00390040420F00C0B100004C55FC0C9757AEB7CDDC4C40FB5DD89AAD4C27400000000000002940000019420AD7A33C"
           "0AD7A33C0AD7233D112A009600FEED33",
    "vel": "FF5A0D002C0040420F00800000004C55FC0C000020400000A0BF0000803DCDCC4C3DCDCC4C3DCDCCCC3DABB7A6430000003F"
           "B72B33",
    "ack": "FF5A00100400041000001C5233",
}
FRAMES = {k: bytes.fromhex(v) for k, v in VECTORS.items()}


def parse_all(data: bytes) -> tuple[list, sbg.SbgParser]:
    p = sbg.SbgParser()
    return p.feed(data), p


@pytest.mark.parametrize("data, crc", [(b"123456789", 0x2189), (b"\x01", 0x1189), (b"\x80", 0x8408),
                                       (b"\xff", 0x0F78), (bytes.fromhex("04100000"), 0xF779)])
def test_crc_is_crc16_kermit_with_the_reference_check_values(data, crc):
    assert sbg.crc16(data) == crc


@pytest.mark.parametrize("name", sorted(VECTORS))
def test_every_reference_vector_parses_and_regenerates_byte_identical(name):
    logs, p = parse_all(FRAMES[name])
    assert len(logs) == 1 and p.crc_errors == 0 and p.dropped_bytes == 0
    assert sbg.encode_log(logs[0]) == FRAMES[name]


def test_ekf_nav_vector_decodes_to_the_reference_fields_and_hvp_111():
    (nav,), _ = parse_all(FRAMES["nav"])
    assert isinstance(nav, sbg.EkfNav)
    assert nav.time_us == 1_000_000
    assert nav.velocity == (2.5, -1.25, 0.0625)
    assert (nav.lat, nav.lon, nav.alt, nav.undulation) == (57.725028, 11.649762, 12.5, 38.25)
    assert sbg.solution_mode(nav.status) == sbg.MODE_NAV_POSITION and sbg.hvp(nav.status) == 111
    assert math.hypot(*nav.velocity[:2]) == pytest.approx(2.7951, abs=1e-4)


def test_euler_utc_hdt_status_vectors_decode_to_the_reference_fields():
    (eul,), _ = parse_all(FRAMES["euler"])
    assert eul.yaw == pytest.approx(math.pi / 2) and eul.roll == pytest.approx(0.1) and eul.yaw_std == pytest.approx(0.02)
    (utc,), _ = parse_all(FRAMES["utc"])
    assert (utc.year, utc.month, utc.day, utc.hour, utc.minute, utc.second) == (2021, 6, 15, 12, 30, 45)
    assert utc.nanosecond == 500_000_000 and utc.clock_state == 3 and utc.utc_sync and utc.utc_status == 2
    (hdt,), _ = parse_all(FRAMES["hdt"])
    assert hdt.heading_deg == 91.5 and hdt.valid and hdt.baseline_m == pytest.approx(1.9)
    (st,), _ = parse_all(FRAMES["status"])
    assert (st.general_status, st.com_status, st.aiding_status, st.uptime_s) == (0x7F, 0x63, 0x0F, 3600)


@pytest.mark.parametrize("status, expected", [(0x08002DF4, 111), (0x00000032, 100), (0x00000074, 110),
                                              (0x00000011, 0)])
def test_hvp_sum_matches_the_reference_examples(status, expected):
    assert sbg.hvp(status) == expected


def test_commands_and_acks_come_back_as_unknown_frames():
    logs, _ = parse_all(FRAMES["info"] + FRAMES["ack"])
    assert logs == [sbg.UnknownFrame(0x10, 4, b""), sbg.UnknownFrame(0x10, 0, bytes.fromhex("04100000"))]


def test_any_bit_flipped_in_the_payload_or_the_crc_is_a_crc_error():
    frame = sbg.encode_log(sbg.EkfEuler(1000, 0.01, -0.02, 1.5, 0.003, 0.003, 0.01, 0x3F))
    for i in range(sbg.HEADER_LEN, len(frame) - 1):   # payload and the two CRC bytes
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            p = sbg.SbgParser()
            assert p.feed(bytes(bad)) == [] and p.crc_errors >= 1, (i, bit)


def test_resynchronisation_case_of_the_reference_yields_euler_nav_utc_and_two_crc_errors():
    garbage = bytes.fromhex("00FF12FF5A08004800AA")
    fake = bytes.fromhex("FF5A06002000") + bytes(32) + bytes.fromhex("000033")
    bad_utc = bytearray(FRAMES["utc"])
    bad_utc[10] = 0xA6
    stream = garbage + FRAMES["euler"] + fake + FRAMES["nav"] + b"\xff" + bytes(bad_utc) + FRAMES["utc"]
    assert len(stream) == 234
    logs, p = parse_all(stream)
    assert [type(x) for x in logs] == [sbg.EkfEuler, sbg.EkfNav, sbg.UtcTime]
    assert p.crc_errors == 2
    assert p.dropped_bytes == 234 - 41 - 81 - 30
    assert p.buffered == 0


def test_byte_by_byte_feeding_gives_the_same_logs_as_one_chunk():
    stream = b"".join(FRAMES[k] for k in ("status", "imu", "euler", "nav", "utc", "hdt"))
    whole, _ = parse_all(stream)
    p = sbg.SbgParser()
    pieces = [log for i in range(len(stream)) for log in p.feed(stream[i:i + 1])]
    assert pieces == whole and len(whole) == 6


def test_a_flipped_bit_anywhere_loses_only_that_frame_and_never_yields_a_wrong_one():
    good = FRAMES["nav"]
    (expected,), _ = parse_all(FRAMES["euler"])
    for bit in range(len(good) * 8):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        # a flipped length bit makes the parser wait for up to 2129 bytes before it rejects the
        # candidate; the frames that follow are then all recovered (a rejection drops only the sync)
        logs, p = parse_all(bytes(bad) + FRAMES["euler"] * 60)
        assert logs.count(expected) == 60, f"bit {bit}"
        assert all(not isinstance(x, sbg.EkfNav) for x in logs), f"bit {bit}"


def test_truncated_frames_lose_nothing_that_follows_them():
    nav = FRAMES["nav"]
    for cut in range(1, len(nav) - 1):
        # the cut header may claim a length that spans what follows: once it has passed, all is found
        logs, p = parse_all(nav[:cut] + FRAMES["euler"] + FRAMES["utc"] * 4 + bytes(4100))
        assert [type(x) for x in logs] == [sbg.EkfEuler] + [sbg.UtcTime] * 4, f"cut {cut}"


def test_random_bytes_between_frames_are_dropped_and_every_frame_recovered():
    rng = random.Random(5)
    frames = [FRAMES[k] for k in ("imu", "euler", "nav")] * 30
    stream = b"".join(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 40))) + f for f in frames)
    logs, p = parse_all(stream + bytes(4200))  # trailing zeros flush any false sync waiting for its length
    known = [x for x in logs if not isinstance(x, sbg.UnknownFrame)]
    assert len(known) == len(frames)
    assert p.frames >= len(frames) and p.dropped_bytes > 0


ROUND_TRIP = [
    sbg.Status(123, 0x7F, 0x63, 0x0F, 99, 1),
    sbg.UtcTime(5, 0xA7, 2022, 8, 30, 23, 59, 60, 999_999_999, 604_799_999),
    sbg.ImuData(7, 0x3FF, (0.5, -0.25, -9.75), (0.001, -0.002, 0.5), 35.5, (1.0, 2.0, 3.0), (0.0, 0.125, -0.5)),
    sbg.EkfEuler(9, 0.125, -0.0625, -3.0, 0.01, 0.01, 0.02, 0x08002DF4),
    sbg.EkfNav(0xFFFFFFFF, (2.5, -1.25, 0.0625), (0.05, 0.05, 0.1), -33.8567844, 151.2152967, -2.5, 38.25,
               (0.5, 0.5, 1.0), 0x08002DF4),
    sbg.Gps1Vel(1, 0x80, 2, (1.5, 2.5, -0.5), (0.1, 0.1, 0.2), 359.5, 0.5),
    sbg.Gps1Pos(1, 0xB1C0, 2, 57.725028, 11.649762, 12.5, 38.25, (0.02, 0.02, 0.04), 17, 42, 150),
    sbg.Gps1Hdt(1, 0x40, 2, 91.5, 0.25, -1.0, 0.5, 1.875),
]


@pytest.mark.parametrize("log", ROUND_TRIP, ids=lambda x: type(x).__name__)
def test_generator_to_parser_round_trip_for_every_log_type(log):
    frame = sbg.encode_log(log)
    (back,), p = parse_all(frame)
    assert type(back) is type(log) and p.crc_errors == 0
    assert sbg.encode_log(back) == frame
    for name in (f.name for f in dataclasses.fields(log)):
        assert getattr(back, name) == pytest.approx(getattr(log, name), rel=1e-6), name


def test_longer_payloads_from_newer_firmware_are_accepted_and_trailing_bytes_ignored():
    log = ROUND_TRIP[3]
    frame = sbg.encode_frame(0, sbg.EkfEuler.MSG_ID, log.pack() + bytes(8))  # + declination, inclination
    (back,), _ = parse_all(frame)
    assert sbg.encode_log(back) == sbg.encode_log(log)


def test_a_log_shorter_than_its_minimum_is_a_format_error_not_a_crash():
    frame = sbg.encode_frame(0, sbg.EkfNav.MSG_ID, bytes(40))
    logs, p = parse_all(frame + FRAMES["utc"])
    assert [type(x) for x in logs] == [sbg.UtcTime] and p.format_errors == 1


def test_old_short_payloads_are_read_with_their_defaults():
    hdt = ROUND_TRIP[7]
    (back,), _ = parse_all(sbg.encode_frame(0, 15, hdt.pack()[:26]))
    assert back.baseline_m == 0.0 and back.heading_deg == 91.5


def test_the_generator_refuses_what_cannot_be_a_frame():
    with pytest.raises(ValueError, match="exceeds"):
        sbg.encode_frame(0, 1, bytes(sbg.MAX_PAYLOAD + 1))
    with pytest.raises(ValueError, match="outside"):
        sbg.encode_frame(256, 1, b"")


@pytest.mark.parametrize("log_type", [sbg.ImuData, sbg.EkfEuler, sbg.EkfNav, sbg.UtcTime, sbg.Gps1Hdt, sbg.Gps1Vel])
def test_log_packer_frames_are_byte_for_byte_those_of_encode_log(log_type):
    rng = random.Random(log_type.MSG_ID)
    packer = sbg.LogPacker(log_type)
    for _ in range(50):
        kinds = log_type.FMT.unpack(bytes(log_type.FMT.size))   # 0 or 0.0 per field of the payload
        fields = [rng.uniform(-1e3, 1e3) if isinstance(k, float) else rng.randrange(0, 100) for k in kinds]
        log = log_type.unpack(log_type.FMT.pack(*fields))   # the dataclass these flat fields make
        assert packer.pack(*fields) == sbg.encode_log(log)
        assert sbg.SbgParser().feed(packer.pack(*fields)) == [log]


def test_log_packer_refuses_a_field_that_does_not_fit_like_encode_log():
    with pytest.raises(struct.error):
        sbg.LogPacker(sbg.EkfEuler).pack(2**40, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
