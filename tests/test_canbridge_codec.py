"""The project's DBC against the boat's: same bytes for every frame, and only documented differences."""

from __future__ import annotations

import random

import cantools
import pytest

from marv_autopilot.wire import dbc
from tests.support import BOAT_DBC

REAL_DBC = BOAT_DBC
RENAMED = {"configNUC_Type": "configNCU_Type"}   # D3


@pytest.fixture(scope="module")
def real() -> cantools.database.can.Database:
    if not REAL_DBC.exists():
        pytest.fail(f"boat DBC not found at {REAL_DBC}")
    return cantools.database.load_file(str(REAL_DBC), strict=True)


@pytest.fixture(scope="module")
def ours() -> cantools.database.can.Database:
    return dbc.load_database()


def _random_value(signal, rng: random.Random) -> float:
    lo = signal.minimum if signal.minimum not in (None, signal.maximum) else None
    hi = signal.maximum if lo is not None else None
    if lo is None:
        raw_lo = -(1 << (signal.length - 1)) if signal.is_signed else 0
        raw_hi = (1 << (signal.length - 1)) - 1 if signal.is_signed else (1 << signal.length) - 1
        return rng.randint(raw_lo, raw_hi) * signal.scale + signal.offset
    return round(rng.uniform(lo, hi) / signal.scale) * signal.scale


def test_every_boat_frame_encodes_byte_identically_with_random_values(real, ours):
    rng = random.Random(1)
    for message in real.messages:
        mine = ours.get_message_by_frame_id(message.frame_id)
        assert (mine.name, mine.length) == (message.name, message.length)
        for _ in range(200):
            values = {s.name: _random_value(s, rng) for s in message.signals}
            ours_values = {RENAMED.get(k, k): v for k, v in values.items()}
            data = message.encode(values)
            assert mine.encode(ours_values) == data, message.name
            decoded = mine.decode(data, decode_choices=False)
            assert decoded == pytest.approx({RENAMED.get(k, k): v for k, v in
                                              message.decode(data, decode_choices=False).items()})


def test_every_signal_has_the_boats_bit_layout(real, ours):
    for message in real.messages:
        mine = ours.get_message_by_frame_id(message.frame_id)
        layout = lambda m: sorted((RENAMED.get(s.name, s.name), s.start, s.length, s.byte_order, s.is_signed,
                                   s.scale, s.offset) for s in m.signals)
        assert layout(mine) == layout(message)


@pytest.mark.parametrize("frame_id, values, expected", [
    (33, {"cmdSteeringACU_APS": 100, "cmdSteeringACU_RPS": 0, "cmdSteeringACU_Angle": 22.0}, "27 10 00 00 08 98"),
    (33, {"cmdSteeringACU_APS": 0, "cmdSteeringACU_RPS": 0, "cmdSteeringACU_Angle": -22.0}, "00 00 00 00 F7 68"),
    (33, {"cmdSteeringACU_APS": 50, "cmdSteeringACU_RPS": 0, "cmdSteeringACU_Angle": 0}, "13 88 00 00 00 00"),
    (1281, {"heartbeatACU_Status": 1, "heartbeatACU_Error_code": 0}, "01 00"),
    (1285, {"heartbeatNCU_Status": 1, "heartbeatNCU_Error_code": 0, "heartbeatNCU_Source": 2}, "01 00 02"),
    (769, {"loggingMarker_value": -1}, "FF"),
    (737, {"scenarioSystemTime_value": 45296}, "00 00 B0 F0"),
    (929, {"scenarioConfig_scenario_id": 7, "scenarioConfig_location": 3, **{
        f"scenarioConfig_data_char{i}": c for i, c in enumerate(b"WP_NAV\0")}}, "37 57 50 5F 4E 41 56 00"),
    (965, {"log1NCU_Angle": -3.5, "log1NCU_AngleRef": 0, "log1NCU_FiltVel": 0, "log1NCU_DrvVel": 0},
     "FE A2 00 00 00 00 00 00"),
])
def test_reference_encoding_vectors(frame_id, values, expected):
    assert dbc.encode(frame_id, values) == bytes.fromhex(expected)


def test_fast_encoders_reproduce_the_reference_vectors():
    assert dbc.encode_steering(100, 0, 22) == bytes.fromhex("271000000898")
    assert dbc.encode_steering(0, 0, -22) == bytes.fromhex("00000000F768")
    assert dbc.encode_steering(50, 0, 0) == bytes.fromhex("138800000000")
    assert dbc.encode_s8(-1) == b"\xff"
    assert dbc.encode_system_time(45296) == bytes.fromhex("0000B0F0")
    assert dbc.scenario_config_frame(7, 3, "WP_NAV") == bytes.fromhex("3757505F4E415600")
    assert dbc.encode_log1ncu(-3.5, 0) == bytes.fromhex("FEA2000000000000")


def test_fast_steering_codec_matches_cantools_including_rounding(ours):
    rng = random.Random(2)
    message = ours.get_message_by_frame_id(33)
    cases = [(rng.uniform(0, 100), rng.uniform(0, 100), rng.uniform(-327, 327)) for _ in range(2000)]
    cases += [(0.005, 0.015, -3.456), (0.125, 99.995, 0.005), (100, 100, -327.68)]
    for aps, rps, angle in cases:
        data = dbc.encode_steering(aps, rps, angle)
        assert data == message.encode({"cmdSteeringACU_APS": aps, "cmdSteeringACU_RPS": rps,
                                       "cmdSteeringACU_Angle": angle})
        d = message.decode(data)
        assert dbc.decode_steering(data) == pytest.approx(
            (d["cmdSteeringACU_APS"], d["cmdSteeringACU_RPS"], d["cmdSteeringACU_Angle"]))


def test_fast_log1ncu_and_config_codecs_match_cantools(ours):
    rng = random.Random(3)
    for _ in range(500):
        a, r = rng.uniform(-300, 300), rng.uniform(-300, 300)
        assert dbc.encode_log1ncu(a, r) == ours.get_message_by_frame_id(965).encode(
            {"log1NCU_Angle": a, "log1NCU_AngleRef": r, "log1NCU_FiltVel": 0, "log1NCU_DrvVel": 0})
        kind, value = rng.randrange(3), rng.randrange(1 << 32)
        assert dbc.encode_config_ncu(kind, value) == ours.get_message_by_frame_id(641).encode(
            {"configNCU_Type": kind, "configNCU_Value": value})


def test_rounding_is_to_nearest_like_cantools_not_truncation():
    assert dbc.encode_steering(0, 0, -3.456)[4:] == bytes.fromhex("FEA6")


@pytest.mark.parametrize("args", [(-0.01, 0, 0), (100.01, 0, 0), (0, 0, 327.68), (float("nan"), 0, 0),
                                  (0, float("inf"), 0)])
def test_out_of_range_or_non_finite_commands_are_refused_with_a_reason(args):
    with pytest.raises(dbc.CodecError, match="outside|finite"):
        dbc.encode_steering(*args)


def test_wrong_dlc_and_unknown_id_are_codec_errors_not_crashes():
    with pytest.raises(dbc.CodecError, match="needs 2 bytes, got 1"):
        dbc.decode(1281, b"\x01")
    with pytest.raises(dbc.CodecError, match="not in the MARV DBC"):
        dbc.decode(0x7FF, b"")
    with pytest.raises(dbc.CodecError, match="needs 6 bytes"):
        dbc.decode_steering(b"\x00" * 5)
    with pytest.raises(dbc.CodecError):
        dbc.encode(33, {"cmdSteeringACU_APS": 1})


def test_difference_d1_node_comments_give_the_numbers_the_ids_use(real, ours):
    assert real.get_node_by_name("UCU").comment == "Node nr 7" and real.get_node_by_name("OCU").comment == "Node nr 8"
    for name, number in dbc.NODE.items():
        assert ours.get_node_by_name(name).comment.startswith(f"Node nr {number}:")
        assert dbc.HEARTBEAT[name] == 32 * 40 + number


def test_difference_d2_no_pseudo_message(real, ours):
    assert all(m.frame_id < 2048 for m in ours.messages)
    assert {m.frame_id for m in ours.messages} - {m.frame_id for m in real.messages} == {dbc.OCU_LOOP_TICK}


def test_difference_d3_config_type_signal_spelling(real, ours):
    assert [s.name for s in real.get_message_by_frame_id(641).signals][0] == "configNUC_Type"
    assert [s.name for s in ours.get_message_by_frame_id(641).signals][0] == "configNCU_Type"


def test_difference_d4_cycle_times_are_the_real_periods(real, ours):
    assert all(m.cycle_time in (None, 0) for m in real.messages)
    periods = {m.frame_id: m.cycle_time for m in ours.messages if m.cycle_time}
    assert periods[1281] == 100 and periods[673] == 100 and periods[737] == 200 and periods[39] == 100
    assert periods[769] == periods[801] == 500 and periods[965] == 34
    assert all(periods[i] == 500 for i in range(1282, 1288))


def test_difference_d5_ocu_loop_frame_is_described(ours):
    m = ours.get_message_by_frame_id(dbc.OCU_LOOP_TICK)
    assert m.length == 1 and m.decode(b"\x04") == {"ocuLoopTick_value": 4}


def test_difference_d6_receivers_named_without_changing_bytes(real, ours):
    assert all(s.receivers == [] or s.receivers == ["Vector__XXX"] for m in real.messages for s in m.signals)
    assert set(ours.get_message_by_frame_id(33).signals[0].receivers) == {"PDU", "NCU", "TCU"}


def test_notification_is_seventy_characters_in_ten_frames():
    frames = dbc.notification_frames("COULD NOT#START#")
    assert [f[0] for f in frames] == list(range(10)) and all(len(f) == 8 for f in frames)
    assert b"".join(f[1:] for f in frames) == b"COULD NOT#START#".ljust(70)
    assert b"".join(f[1:] for f in dbc.notification_frames("x" * 100)) == b"x" * 70


def test_statustext_is_wrapped_into_short_ocu_lines():
    text = dbc.format_notification("Mission: reached waypoint 12 of 28")
    assert text == "MISSION:#REACHED#WAYPOINT#12 OF 28#"
    assert len(dbc.format_notification("word " * 60)) <= 70
    assert dbc.format_notification("a#b") == "A B#"


def test_scenario_text_longer_than_seven_characters_is_refused():
    with pytest.raises(dbc.CodecError, match="longer than 7"):
        dbc.scenario_config_frame(7, 1, "123/4567")
