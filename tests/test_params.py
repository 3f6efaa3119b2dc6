"""The parameter table, ParamStore and parameter files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from marv_autopilot.cli import main as marv
from marv_autopilot.commands.params import markdown_document
from marv_autopilot.core.params import (
    FLOAT, INT, PARAMETERS, ParamStore, definition, markdown_table,
)
from marv_autopilot.files.paramfile import load_param_file, write_defaults_file
from marv_autopilot.files.storage import CheckedFile, read_checked, write_checked

ROOT = Path(__file__).resolve().parents[1]


# --- the table ---------------------------------------------------------------------------

def test_every_parameter_has_a_unique_mavlink_name_a_type_and_its_default_in_range():
    names = [p.name for p in PARAMETERS]
    assert len(set(names)) == len(names)
    for p in PARAMETERS:
        assert 1 <= len(p.name) <= 16 and p.name.isascii() and p.name == p.name.upper(), p.name
        assert p.type in (INT, FLOAT)
        assert p.min <= p.default <= p.max
        assert p.description
        if p.type == INT:
            assert p.default == int(p.default) and abs(p.max) <= 2 ** 24  # C-cast float keeps integers exact


def test_the_index_is_the_declaration_order():
    store = ParamStore()
    assert [store.index(p.name) for p in PARAMETERS] == list(range(len(PARAMETERS)))
    assert [p.name for p in store] == [p.name for p in PARAMETERS] and len(store) == len(PARAMETERS)


# --- ParamStore --------------------------------------------------------------------------

def test_a_value_outside_the_range_is_refused_and_the_old_value_kept():
    store = ParamStore()
    with pytest.raises(ValueError, match=r"WP_RADIUS: 0.1 outside 0.5..100 m"):
        store.set("WP_RADIUS", 0.1)
    with pytest.raises(ValueError, match="outside"):
        store.set("WP_RADIUS", 101)
    assert store["WP_RADIUS"] == definition("WP_RADIUS").default
    assert store.set("WP_RADIUS", 100) == 100.0


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan", "inf"])
def test_nan_and_infinity_are_refused(value):
    store = ParamStore()
    with pytest.raises(ValueError, match="is not finite"):
        store.set("WP_SPEED", value)
    assert store["WP_SPEED"] == definition("WP_SPEED").default


def test_a_value_that_is_not_a_number_is_refused():
    with pytest.raises(ValueError, match="WP_SPEED: 'fast' is not a number"):
        ParamStore().set("WP_SPEED", "fast")
    with pytest.raises(ValueError, match="is not a number"):
        ParamStore().set("WP_SPEED", None)


def test_an_integer_parameter_takes_only_whole_numbers():
    store = ParamStore()
    with pytest.raises(ValueError, match="MARV_LOOP_HZ: 20.5 is not an integer"):
        store.set("MARV_LOOP_HZ", 20.5)
    assert store.set("MARV_LOOP_HZ", 20.0) == 20.0
    assert store.get_int("MARV_LOOP_HZ") == 20 and isinstance(store.get_int("MARV_LOOP_HZ"), int)


def test_an_unknown_name_is_a_key_error_naming_it():
    with pytest.raises(KeyError, match="unknown parameter 'NO_SUCH'"):
        ParamStore().set("NO_SUCH", 1)


def test_listeners_hear_changes_but_not_refusals_or_repeats():
    store = ParamStore()
    heard = []
    store.subscribe(lambda name, value: heard.append((name, value)))
    store.set("CRUISE_SPEED", 6.0)
    store.set("CRUISE_SPEED", 6.0)
    with pytest.raises(ValueError):
        store.set("CRUISE_SPEED", -1.0)
    assert heard == [("CRUISE_SPEED", 6.0)]


def test_a_view_holds_the_current_values_and_its_version_moves_only_with_them():
    store = ParamStore()
    view = store.view(("CRUISE_SPEED", "WP_RADIUS"))
    assert view["CRUISE_SPEED"] == definition("CRUISE_SPEED").default
    before = view.version
    store.set("LOIT_RADIUS", 7.0)                 # not in the view
    assert view.version == before
    store.set("CRUISE_SPEED", 6.0)
    store.set("CRUISE_SPEED", 6.0)                # a repeat is no change
    with pytest.raises(ValueError):
        store.set("WP_RADIUS", -1.0)              # nor is a refusal
    assert view["CRUISE_SPEED"] == 6.0 and view.version == before + 1
    assert "LOIT_RADIUS" not in view
    with pytest.raises(TypeError, match="read-only"):
        view["CRUISE_SPEED"] = 7.0
    with pytest.raises(KeyError, match="NO_SUCH"):
        store.view(("NO_SUCH",))


def test_a_view_of_everything_follows_every_parameter():
    store = ParamStore()
    view = store.view()
    assert dict(view) == store.as_dict()
    store.set_many({"CRUISE_SPEED": 6.0, "WP_RADIUS": 3.0})
    assert dict(view) == store.as_dict()


def test_set_many_applies_all_or_nothing():
    store = ParamStore()
    with pytest.raises(ValueError):
        store.set_many({"CRUISE_SPEED": 6.0, "WP_RADIUS": -1.0})
    assert store["CRUISE_SPEED"] == definition("CRUISE_SPEED").default
    store.set_many({"CRUISE_SPEED": 6.0, "WP_RADIUS": 8.0})
    assert (store["CRUISE_SPEED"], store["WP_RADIUS"]) == (6.0, 8.0)


def test_values_persist_across_a_restart(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(CheckedFile(path))
    store.set("WP_RADIUS", 8.0)
    store.set("MARV_LOOP_HZ", 25)
    restarted = ParamStore(CheckedFile(path))
    assert (restarted["WP_RADIUS"], restarted["MARV_LOOP_HZ"]) == (8.0, 25.0)
    assert restarted["WP_SPEED"] == definition("WP_SPEED").default
    assert restarted.warnings == []


def test_a_corrupt_file_falls_back_to_the_last_good_copy_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(CheckedFile(path))
    store.set("WP_RADIUS", 8.0)
    store.set("WP_RADIUS", 9.0)
    text = path.read_text()
    path.write_text(text.replace("9.0", "7.0"))  # a flipped bit in the value: checksum mismatch
    restarted = ParamStore(CheckedFile(path))
    assert restarted["WP_RADIUS"] == 8.0
    assert any("checksum mismatch; using the last good copy" in w for w in restarted.warnings)


def test_a_corrupt_file_without_a_good_copy_gives_defaults_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    path.write_text('{"sha256": "00", "da')
    store = ParamStore(CheckedFile(path))
    assert store.as_dict() == {p.name: p.default for p in PARAMETERS}
    assert any("no good copy, using defaults" in w for w in store.warnings)


def test_stored_values_the_table_refuses_are_ignored_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    write_checked(path, {"WP_RADIUS": 5000.0, "GONE_PARAM": 1.0, "WP_SPEED": 4.0})
    store = ParamStore(CheckedFile(path))
    assert store["WP_RADIUS"] == definition("WP_RADIUS").default and store["WP_SPEED"] == 4.0
    assert any("WP_RADIUS: 5000 outside" in w for w in store.warnings)
    assert any("unknown parameter 'GONE_PARAM'" in w for w in store.warnings)


def test_a_stored_file_that_is_not_a_table_gives_defaults_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    write_checked(path, [1, 2, 3])
    store = ParamStore(CheckedFile(path))
    assert store["WP_SPEED"] == definition("WP_SPEED").default
    assert any("not a parameter table" in w for w in store.warnings)


def test_only_changed_values_are_stored_so_new_defaults_reach_old_stores(tmp_path):
    path = tmp_path / "params.json"
    store = ParamStore(CheckedFile(path))
    store.set("WP_RADIUS", 8.0)
    store.set("WP_SPEED", definition("WP_SPEED").default + 1)
    store.set("WP_SPEED", definition("WP_SPEED").default)
    assert read_checked(path) == {"WP_RADIUS": 8.0}


# --- parameter files ---------------------------------------------------------------------

def test_mavproxy_mission_planner_and_qgc_files_are_read(tmp_path):
    mavproxy = tmp_path / "a.parm"
    mavproxy.write_text("# saved by MAVProxy\nWP_RADIUS        8.000000\n\nMARV_LOOP_HZ 25  # faster\n")
    planner = tmp_path / "b.param"
    planner.write_text("WP_RADIUS,8\r\nMARV_LOOP_HZ,25\r\n")
    qgc = tmp_path / "c.params"
    qgc.write_text("# Onboard parameters for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value Type\n"
                   "1\t1\tWP_RADIUS\t8.000000000000000000\t9\n1\t1\tMARV_LOOP_HZ\t25\t6\n")
    for path in (mavproxy, planner, qgc):
        assert load_param_file(path) == {"WP_RADIUS": 8.0, "MARV_LOOP_HZ": 25.0}, path.name


def test_every_bad_line_of_a_parameter_file_is_reported_with_its_line(tmp_path):
    path = tmp_path / "bad.parm"
    path.write_text("WP_RADIUS 8\nNO_SUCH 1\nWP_SPEED nan\nMARV_LOOP_HZ 20.5\nWP_SPEED 99\nWP_SPEED\n"
                    "WP_SPEED 3 extra\n1 1 WP_SPEED 3 real\nWP_SPEED fast\n")
    with pytest.raises(ValueError) as exc:
        load_param_file(path)
    lines = str(exc.value).splitlines()
    assert lines == [
        f"{path}:2: unknown parameter 'NO_SUCH'",
        f"{path}:3: WP_SPEED: nan is not finite",
        f"{path}:4: MARV_LOOP_HZ: 20.5 is not an integer",
        f"{path}:5: WP_SPEED: 99 outside 0..15 m/s",
        f"{path}:6: expected 'NAME VALUE' or 'sysid compid NAME VALUE TYPE', got 'WP_SPEED'",
        f"{path}:7: expected 'NAME VALUE' or 'sysid compid NAME VALUE TYPE', got 'WP_SPEED 3 extra'",
        f"{path}:8: expected 'sysid compid NAME VALUE TYPE' with integer ids and a MAV_PARAM_TYPE 1..10, "
        "got '1 1 WP_SPEED 3 real'",
        f"{path}:9: WP_SPEED: 'fast' is not a number",
    ]


def test_unreadable_parameter_files_give_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="missing.parm: No such file"):
        load_param_file(tmp_path / "missing.parm")
    blob = tmp_path / "blob.parm"
    blob.write_bytes(b"\xff\x00\x81")
    with pytest.raises(ValueError, match="not a text file"):
        load_param_file(blob)


def test_the_defaults_file_reads_back_as_every_default(tmp_path):
    path = tmp_path / "defaults.parm"
    write_defaults_file(path)
    assert load_param_file(path) == {p.name: p.default for p in PARAMETERS}


def test_the_shipped_defaults_and_docs_are_generated_from_the_current_table(tmp_path):
    fresh = tmp_path / "defaults.parm"
    write_defaults_file(fresh)
    stale = "regenerate with `marv params write-defaults` and `marv params markdown docs/parameters.md`"
    assert (ROOT / "params" / "defaults.parm").read_text() == fresh.read_text(), stale
    assert (ROOT / "docs" / "parameters.md").read_text() == markdown_document(), stale


def test_the_markdown_table_has_one_row_per_parameter_with_plain_numbers():
    rows = markdown_table().splitlines()[2:]
    assert len(rows) == len(PARAMETERS)
    assert rows[0].startswith("| 0 | `SYSID_THISMAV` | int | 1 | 1 .. 254 |")
    assert "e+" not in markdown_table()


def test_marv_params_list_checks_a_file_and_marks_changed_values(tmp_path, capsys):
    good = tmp_path / "good.parm"
    good.write_text("WP_RADIUS 8\n")
    assert marv(["params", "list", str(good)]) == 0
    out = capsys.readouterr().out
    assert any(line.startswith("WP_RADIUS") and "8*" in line for line in out.splitlines())
    assert "1 values read, 1 differ from the defaults" in out
    bad = tmp_path / "bad.parm"
    bad.write_text("WP_RADIUS 800\n")
    assert marv(["params", "list", str(bad)]) == 1
    assert f"{bad}:1: WP_RADIUS: 800 outside 0.5..100 m" in capsys.readouterr().err


def test_marv_params_writes_the_defaults_and_the_docs(tmp_path, capsys):
    parm, doc = tmp_path / "d.parm", tmp_path / "p.md"
    assert marv(["params", "write-defaults", str(parm)]) == 0
    assert marv(["params", "markdown", str(doc)]) == 0
    assert load_param_file(parm)["WP_RADIUS"] == definition("WP_RADIUS").default
    assert doc.read_text() == markdown_document()
    capsys.readouterr()
    assert marv(["params", "markdown"]) == 0
    assert capsys.readouterr().out == markdown_document()
