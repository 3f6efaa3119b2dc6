"""Parameter protocol: stable index order, C-cast encoding with the type echoed, checked sets."""

from __future__ import annotations

import pytest

from marv_autopilot.core.params import PARAMETERS, ParamStore

from marv_autopilot.files.storage import CheckedFile
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.params import ParamService

GCS = Sender(255, 190)
INT32, REAL32 = mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_REAL32
pytestmark = pytest.mark.timeout(10)


def msgs(outs, kind=None):
    return [o.msg for o in outs if kind is None or o.msg.get_type() == kind]


def list_all(service: ParamService, t0: float = 0.0):
    service.handle(mav.MAVLink_param_request_list_message(1, 1), GCS, t0)
    got, t = [], t0
    while len(got) < len(PARAMETERS) and t < t0 + 5:
        t += 0.02
        got += msgs(service.tick(t), "PARAM_VALUE")
    return got, t - t0


def test_list_streams_every_parameter_once_in_declaration_order_quickly():
    got, took = list_all(ParamService(ParamStore()))
    assert [m.param_id for m in got] == [p.name for p in PARAMETERS]
    assert [m.param_index for m in got] == list(range(len(PARAMETERS)))
    assert {m.param_count for m in got} == {len(PARAMETERS)}
    assert took < 0.5


def test_integers_are_c_cast_floats_of_type_int32_and_floats_real32():
    got, _ = list_all(ParamService(ParamStore()))
    by_name = {m.param_id: m for m in got}
    assert by_name["SYSID_MYGCS"].param_value == 255.0 and by_name["SYSID_MYGCS"].param_type == INT32
    assert by_name["MARV_NCU_ACCEL"].param_value == 25000.0
    assert by_name["WP_SPEED"].param_type == REAL32


def test_read_by_name_and_by_index_give_the_real_index():
    service = ParamService(ParamStore())
    index = [p.name for p in PARAMETERS].index("WP_RADIUS")
    by_name = msgs(service.handle(mav.MAVLink_param_request_read_message(1, 1, b"WP_RADIUS", -1), GCS, 0))[0]
    by_index = msgs(service.handle(mav.MAVLink_param_request_read_message(1, 1, b"", index), GCS, 0))[0]
    assert by_name.param_index == by_index.param_index == index
    assert by_name.param_id == by_index.param_id == "WP_RADIUS"


def test_a_sixteen_character_name_is_matched_on_all_sixteen_bytes():
    name = next(p.name for p in PARAMETERS if len(p.name) == 16) if any(len(p.name) == 16 for p in PARAMETERS) else None
    if name is None:
        pytest.fail("the table has no 16-character parameter name to exercise the full id field")
    service = ParamService(ParamStore())
    got = msgs(service.handle(mav.MAVLink_param_request_read_message(1, 1, name.encode(), -1), GCS, 0))
    assert got[0].param_id == name
    assert msgs(service.handle(mav.MAVLink_param_request_read_message(1, 1, name[:15].encode(), -1), GCS, 0),
                "PARAM_ERROR")


def test_unknown_names_and_indices_get_param_error():
    service = ParamService(ParamStore())
    assert msgs(service.handle(mav.MAVLink_param_request_read_message(1, 1, b"NO_SUCH", -1), GCS, 0), "PARAM_ERROR")
    assert msgs(service.handle(mav.MAVLink_param_request_read_message(1, 1, b"", 9999), GCS, 0), "PARAM_ERROR")


def test_set_stores_persists_and_echoes_value_and_type(tmp_path):
    store = ParamStore(CheckedFile(tmp_path / "params.json"))
    service = ParamService(store)
    echo = msgs(service.handle(mav.MAVLink_param_set_message(1, 1, b"WP_SPEED", 3.5, REAL32), GCS, 0))
    assert (echo[0].param_id, echo[0].param_value, echo[0].param_type) == ("WP_SPEED", 3.5, REAL32)
    echo = msgs(service.handle(mav.MAVLink_param_set_message(1, 1, b"FS_GCS_ENABLE", 1.0, INT32), GCS, 0))
    assert (echo[0].param_value, echo[0].param_type) == (1.0, INT32)
    reloaded = ParamStore(CheckedFile(tmp_path / "params.json"))
    assert reloaded["WP_SPEED"] == 3.5 and reloaded["FS_GCS_ENABLE"] == 1


@pytest.mark.parametrize("name,value", [("WP_SPEED", 99.0), ("WP_SPEED", float("nan")), ("FS_GCS_ENABLE", 1.5),
                                        ("WP_RADIUS", float("inf")), ("FS_ACTION", -3.0)])
def test_a_refused_set_answers_the_unchanged_value_and_says_why(name, value):
    store = ParamStore()
    before = store[name]
    out = ParamService(store).handle(mav.MAVLink_param_set_message(1, 1, name.encode(), value, REAL32), GCS, 0)
    echo = msgs(out, "PARAM_VALUE")[0]
    assert echo.param_value == before and store[name] == before
    assert any(name in m.text for m in msgs(out, "STATUSTEXT"))


def test_setting_an_unknown_parameter_is_refused_with_a_reason():
    out = ParamService(ParamStore()).handle(mav.MAVLink_param_set_message(1, 1, b"NOT_A_PARAM", 1, REAL32), GCS, 0)
    assert msgs(out, "PARAM_ERROR") and "NOT_A_PARAM" in msgs(out, "STATUSTEXT")[0].text


def test_a_new_list_request_restarts_the_stream():
    service = ParamService(ParamStore())
    service.handle(mav.MAVLink_param_request_list_message(1, 1), GCS, 0)
    first = msgs(service.tick(0.01))
    service.handle(mav.MAVLink_param_request_list_message(1, 1), GCS, 0.01)
    again = msgs(service.tick(0.02))
    assert first[0].param_index == 0 and again[0].param_index == 0


def test_a_read_or_set_asked_again_soon_is_answered_twice_as_the_link_is_losing():
    service = ParamService(ParamStore())
    read = mav.MAVLink_param_request_read_message(1, 1, b"WP_RADIUS", -1)
    assert len(msgs(service.handle(read, GCS, 0.0), "PARAM_VALUE")) == 1
    assert len(msgs(service.handle(read, GCS, 0.6), "PARAM_VALUE")) == 2    # the client retried
    assert len(msgs(service.handle(read, GCS, 10.0), "PARAM_VALUE")) == 1   # a fresh read much later
    set_ = mav.MAVLink_param_set_message(1, 1, b"WP_RADIUS", 7.5, REAL32)
    assert len(msgs(service.handle(set_, GCS, 11.0), "PARAM_VALUE")) == 1
    again = msgs(service.handle(set_, GCS, 11.5), "PARAM_VALUE")
    assert len(again) == 2 and {m.param_value for m in again} == {7.5}
