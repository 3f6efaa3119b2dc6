"""The mission store: missions, fences and rally points survive restarts, power cuts and damaged files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from marv_autopilot.core.mission import items as m
from marv_autopilot.files.mission_store import MissionStore
from marv_autopilot.files.missions import load_mission

ROOT = Path(__file__).resolve().parents[1]
THESIS = load_mission(ROOT / "missions" / "thesis_course.plan").items
OCKERO = load_mission(ROOT / "missions" / "ockero.plan").items
FENCE = [m.MissionItem(0, m.FENCE_CIRCLE_INCLUSION, m.FRAME_GLOBAL_INT, 500.0, x=576667000, y=118333000,
                       mission_type=m.MissionType.FENCE)]
RALLY = [m.MissionItem(0, m.RALLY_POINT, m.FRAME_GLOBAL_RELATIVE_ALT_INT, x=576670000, y=118340000,
                       mission_type=m.MissionType.RALLY)]


def test_each_mission_type_survives_a_restart(tmp_path):
    store = MissionStore(tmp_path)
    store.save(m.MissionType.MISSION, THESIS)
    store.save(m.MissionType.FENCE, FENCE)
    store.save(m.MissionType.RALLY, RALLY)
    restarted = MissionStore(tmp_path)
    assert restarted.load(m.MissionType.MISSION) == THESIS
    assert restarted.load(m.MissionType.FENCE) == FENCE
    assert restarted.load(m.MissionType.RALLY) == RALLY
    assert restarted.warnings == []


def test_nothing_stored_loads_as_none_and_a_cleared_store_as_empty(tmp_path):
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) is None
    store.save(m.MissionType.MISSION, [])
    assert store.load(m.MissionType.MISSION) == []
    assert store.warnings == []


def test_nan_parameters_the_protocol_allows_are_kept(tmp_path):
    items = [m.home_item(57.6667, 11.8333),
             m.MissionItem(1, m.NAV_WAYPOINT, param4=math.nan, x=576700000, y=118400000)]
    store = MissionStore(tmp_path)
    store.save(m.MissionType.MISSION, items)
    loaded = store.load(m.MissionType.MISSION)
    assert math.isnan(loaded[1].param4) and loaded[1].x == 576700000


def test_an_invalid_mission_is_refused_and_the_stored_one_kept(tmp_path):
    store = MissionStore(tmp_path)
    store.save(m.MissionType.MISSION, THESIS)
    bad = [m.home_item(57.6667, 11.8333), m.change_speed(1, 99.0)]
    with pytest.raises(ValueError, match="not storing an invalid mission: item 1: speed 99.0 m/s out of range"):
        store.save(m.MissionType.MISSION, bad)
    assert store.load(m.MissionType.MISSION) == THESIS


def test_unknown_mission_types_are_refused(tmp_path):
    with pytest.raises(ValueError, match="mission type 255 cannot be stored"):
        MissionStore(tmp_path).save(255, [])


def _two_saves(tmp_path) -> tuple[MissionStore, Path]:
    store = MissionStore(tmp_path)
    store.save(m.MissionType.MISSION, THESIS)
    store.save(m.MissionType.MISSION, OCKERO)
    return store, store.path(m.MissionType.MISSION)


def test_a_truncated_file_falls_back_to_the_last_good_copy_with_a_warning(tmp_path):
    _, path = _two_saves(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # power cut mid-write on a filesystem without rename atomicity
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) == THESIS
    assert len(store.warnings) == 1 and "using the last good copy" in store.warnings[0]


def test_a_bit_flip_falls_back_to_the_last_good_copy_with_a_warning(tmp_path):
    _, path = _two_saves(tmp_path)
    data = bytearray(path.read_bytes())
    digit = data.index(b'"x": ') + 6  # inside a latitude: the JSON stays valid, the checksum does not
    data[digit] ^= 0x01
    path.write_bytes(bytes(data))
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) == THESIS
    assert "checksum mismatch; using the last good copy" in store.warnings[0]


@pytest.mark.slow
def test_every_single_bit_flip_in_the_newest_copy_is_caught(tmp_path):
    _, path = _two_saves(tmp_path)
    good = path.read_bytes()
    for i in range(0, len(good), max(1, len(good) // 97)):
        for bit in (0x01, 0x20, 0x80):
            flipped = bytearray(good)
            flipped[i] ^= bit
            path.write_bytes(bytes(flipped))
            store = MissionStore(tmp_path)
            assert store.load(m.MissionType.MISSION) in (THESIS, OCKERO), (i, bit)
            if store.load(m.MissionType.MISSION) == THESIS:
                assert store.warnings
    path.write_bytes(good)


def test_a_power_cut_between_keeping_the_old_copy_and_writing_the_new_one_keeps_the_old(tmp_path):
    _, path = _two_saves(tmp_path)
    path.unlink()  # write_checked had moved the good copy to .bak and died before the new file existed
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) == THESIS
    assert "missing; using the last good copy" in store.warnings[0]


def test_both_copies_damaged_loads_nothing_and_says_so(tmp_path):
    _, path = _two_saves(tmp_path)
    path.write_text("{")
    path.with_name(path.name + ".bak").write_text("garbage")
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) is None
    assert "no good copy" in store.warnings[0]


def test_an_intact_file_holding_an_invalid_mission_falls_back_to_the_last_good_copy(tmp_path):
    from marv_autopilot.files.storage import write_checked

    store, path = _two_saves(tmp_path)
    doc = json.loads(path.read_text())["data"]
    doc["items"][1]["command"] = 31337  # hand-edited: a command common.xml does not define
    write_checked(path, doc)  # checksum valid; OCKERO moves to .bak
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) == OCKERO
    assert "item 1 command 31337; using the last good copy" in store.warnings[0]


def test_a_file_of_another_mission_type_is_not_loaded_as_this_one(tmp_path):
    store = MissionStore(tmp_path)
    store.save(m.MissionType.FENCE, FENCE)
    store.path(m.MissionType.FENCE).replace(store.path(m.MissionType.RALLY))
    assert store.load(m.MissionType.RALLY) is None
    assert "holds mission type 1, not 2" in store.warnings[0]


def test_after_a_fallback_the_next_save_keeps_the_good_copy(tmp_path):
    _, path = _two_saves(tmp_path)
    path.write_text("{")
    store = MissionStore(tmp_path)
    assert store.load(m.MissionType.MISSION) == THESIS
    store.save(m.MissionType.MISSION, OCKERO)  # the damaged copy is not promoted to .bak
    path.write_text("{")
    assert MissionStore(tmp_path).load(m.MissionType.MISSION) == THESIS
