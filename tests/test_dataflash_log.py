"""The DataFlash (.bin) signal log: pymavlink's DFReader reads it back with the signal log's numbers and units."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.DFReader import DFReader_binary

from marv_autopilot.app.stack import SIGNAL_COLUMNS
from marv_autopilot.files.dataflash import SIGNAL_MESSAGES, TIME, DataFlashLog, Field, Message
from marv_autopilot.files.signals import SignalLog, read_signal_log

pytestmark = pytest.mark.timeout(60)


def rows(n: int, sitl: bool = True):
    rng = np.random.default_rng(4)
    for i in range(n):
        row = {"t": i * 0.02, "mode": 10 if i > n // 2 else 4, "armed": i > 3, "failsafe": False,
               "mission_seq": i // 10, "mission_state": 2, "auto_12v": True, "logging_marker": -1 if i < 5 else 3,
               "mavlink_rejected": i // 7, "source": 1, "trusted": True,
               "north": float(rng.normal()) * 100, "east": float(rng.normal()), "psi": float(rng.uniform(-3, 3)),
               "u": 3.0 + i * 1e-3, "v": -0.01, "r": 1 / 3, "lat": 57.6667 + i * 1e-9, "lon": 11.8333,
               "speed_ref": 4.0, "psi_ref": 0.25, "xtrack": 1e-12, "wp_dist": 123.456,
               "throttle_cmd_pct": 33.3, "steering_cmd_deg": -7.25,
               "steering_measured_deg": None if i % 5 == 0 else -7.0,
               "thrust_scale": 0.9, "thrust_est": 0.88 - i * 1e-4, "thrust_sigma": 0.02, "adapt_frozen": i % 128}
        if sitl:
            row.update({"true_north": row["north"] + 0.5, "true_east": 0.0, "true_psi": 0.1, "true_u": 3.0,
                        "true_v": 0.0, "true_r": 0.0, "throttle_actual_pct": 33.0, "steering_actual_deg": -6.9,
                        "true_lead_north": 30.0 + i, "true_lead_east": 0.0, "true_lead_psi": 0.0, "true_lead_u": 8.0,
                        "foll_true_along": None if i < 3 else 1.5, "foll_true_across": None if i < 3 else -0.2,
                        "foll_true_sep": 30.0, "lead_heard_age": 0.3})
        yield row


def read_bin(path):
    """Every non-format message of the log as {name: [message dicts]}, and the reader."""
    log = DFReader_binary(str(path), zero_time_base=True)
    got: dict[str, list] = {}
    while (m := log.recv_msg()) is not None:
        if m.get_type() not in ("FMT", "FMTU", "UNIT", "MULT"):
            got.setdefault(m.get_type(), []).append(m)
    return got, log


def csv_columns(path) -> dict[str, list[float]]:
    """The signal log's columns as written (no replay aliases), empty cells as NaN."""
    lines = path.read_text().splitlines()[1:]
    header, cells = lines[0].split(","), [line.split(",") for line in lines[1:]]
    return {name: [float(row[j]) if row[j] else math.nan for row in cells] for j, name in enumerate(header)}


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def test_every_signal_column_is_one_dataflash_field():
    fields = [f.column for m in SIGNAL_MESSAGES for f in m.fields] + [TIME.column]
    assert sorted(fields) == sorted(SIGNAL_COLUMNS)


def test_dfreader_reads_the_same_numbers_as_the_signal_log(tmp_path):
    csv_log, bin_log = SignalLog(tmp_path / "signals.csv", SIGNAL_COLUMNS), DataFlashLog(tmp_path / "signals.bin")
    for row in rows(500):
        csv_log.write(row)
        bin_log.write(row)
    csv_log.close()
    bin_log.close()
    assert bin_log.error is None and bin_log.dropped == 0 and bin_log.bad_rows == 0
    signals = csv_columns(tmp_path / "signals.csv")
    assert len(read_signal_log(tmp_path / "signals.csv").t) == 500
    got, _ = read_bin(tmp_path / "signals.bin")
    for message in SIGNAL_MESSAGES:
        records = got[message.name]
        assert len(records) == len(signals["t"])
        assert [r.TimeUS for r in records] == [round(t * 1e6) for t in signals["t"]]
        for f in message.fields:
            csv_values = signals[f.column]
            bin_values = [float(getattr(r, f.label)) for r in records]
            assert all(same(a, b) for a, b in zip(csv_values, bin_values)), f"{message.name}.{f.label}"
    assert [(m.TimeUS, m.ModeNum) for m in got["MODE"]] == [(0, 4), (251 * 20000, 10)]


def test_the_plots_get_units_and_multipliers(tmp_path):
    with DataFlashLog(tmp_path / "signals.bin") as log:
        for row in rows(3):
            log.write(row)
    _, reader = read_bin(tmp_path / "signals.bin")
    nave = reader.formats[reader.name_to_id["NAVE"]]
    units = dict(zip(nave.columns, nave.units))
    assert units["N"] == "m" and units["Psi"] == "rad" and units["U"] == "m/s" and units["Lat"] == "deglatitude"
    assert units["TimeUS"] == "\u03bcs" or units["TimeUS"].endswith("s")   # micro-seconds via MULT 'F'
    assert dict(zip(reader.formats[reader.name_to_id["CTRL"]].columns,
                    reader.formats[reader.name_to_id["CTRL"]].units))["ThrCmd"] == "%"


def test_the_simulators_true_state_is_left_out_on_the_boat(tmp_path):
    with DataFlashLog(tmp_path / "signals.bin") as log:
        for row in rows(10, sitl=False):
            log.write(row)
    got, _ = read_bin(tmp_path / "signals.bin")
    assert "SIMT" not in got and len(got["NAVE"]) == 10


def test_bad_rows_are_refused_or_counted_never_fatal(tmp_path):
    errors: list[str] = []
    with DataFlashLog(tmp_path / "signals.bin", on_error=errors.append) as log:
        with pytest.raises(ValueError, match="unknown DataFlash column"):
            log.write({"t": 0.0, "nonsense": 1})
        with pytest.raises(ValueError, match="need a value"):
            log.write({"t": 0.0, "mode": None})
        row = next(rows(1))
        log.write({**row, "mission_seq": -1})   # cannot be a uint32: counted and reported, logging goes on
        log.write(row)
    assert log.bad_rows == 1 and len(errors) == 1 and log.error is None
    got, _ = read_bin(tmp_path / "signals.bin")
    assert len(got["VSTA"]) == 1


def test_a_message_layout_that_does_not_fit_dataflash_is_refused(tmp_path):
    too_many = Message("WIDE", tuple(Field(f"F{i}", f"c{i}") for i in range(16)))
    with pytest.raises(ValueError, match="16 fields"):
        DataFlashLog(tmp_path / "x.bin", (too_many,))
    with pytest.raises(ValueError, match="two DataFlash fields"):
        DataFlashLog(tmp_path / "x.bin", (Message("A", (Field("X", "x"),)), Message("B", (Field("Y", "x"),))))


def test_parameters_and_status_texts_are_logged_as_ardupilot_does(tmp_path):
    with DataFlashLog(tmp_path / "signals.bin", params={"WP_SPEED": (4.0, 3.0), "FS_GCS_ENABLE": (1.0, 0.0)},
                      title="MARV Autopilot 0.1.0, Rover modes") as log:
        rows_ = list(rows(3))
        log.write(rows_[0])
        log.write(rows_[1])
        log.parameter("WP_SPEED", 4.5, 3.0)
        log.message("Mission: 3 Waypoint reached " + "x" * 80)
        log.write(rows_[2])
    got, reader = read_bin(tmp_path / "signals.bin")
    assert reader.flightmode == "AUTO"                # MODE 10 read as Rover's AUTO
    assert [(m.TimeUS, m.Name, m.Value, m.Default) for m in got["PARM"]] == [
        (0, "WP_SPEED", 4.0, 3.0), (0, "FS_GCS_ENABLE", 1.0, 0.0), (20000, "WP_SPEED", 4.5, 3.0)]
    title, msg = got["MSG"]
    assert (title.TimeUS, title.Message) == (0, "MARV Autopilot 0.1.0, Rover modes")
    assert msg.TimeUS == 20000 and msg.Message.startswith("Mission: 3 Waypoint reached") and len(msg.Message) == 64
