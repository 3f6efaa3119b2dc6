"""The signal log again, as an ArduPilot DataFlash (``.bin``) log for the ground tools.

Why a second format: QGroundControl saves what the log protocol sends as ``.bin``, and
MAVExplorer and UAV Log Viewer open only that. The CSV stays the researcher's file; this one
carries the same rows, value for value (floats as doubles, so nothing is rounded away), split
into short messages (a DataFlash message has at most 16 fields with 64 characters of names).

The file format, as ArduPilot's ``AP_Logger/LogStructure.h`` describes it: every record is the
two bytes ``A3 95``, a message type and the packed little-endian fields. FMT records (type 128)
say, for each message type, its length, name, format characters and field names; UNIT and MULT
records name unit and multiplier letters, and one FMTU record per message gives each field's
letters, so the plots get their units. Timestamps are ``TimeUS`` (microseconds of vehicle time)
as the first field of every message. As in ArduPilot's logs, a MODE record marks every change of
flight mode (the tools shade the plot by mode), PARM records give every parameter at the start
and each change after, and MSG records the vehicle's status texts.

Rows are packed in the logging thread (``BackgroundWriter``), never in the control loop.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from marv_autopilot.files.background import BackgroundWriter

HEAD = b"\xa3\x95"
FMT_TYPE = 128
QUEUE_ROWS = 4096
STRUCT = {"b": "b", "B": "B", "M": "B", "h": "h", "H": "H", "i": "i", "I": "I", "f": "f", "d": "d",
          "q": "q", "Q": "Q", "n": "4s", "N": "16s", "Z": "64s"}
"""DataFlash format character -> ``struct`` code (the ones this writer uses)."""
INTEGER_FORMATS = frozenset("bBMhHiIqQ")

UNITS: dict[str, str] = {
    "-": "", "s": "s", "m": "m", "r": "rad", "n": "m/s", "E": "rad/s", "d": "deg",
    "D": "deglatitude", "U": "deglongitude", "%": "%",
}
"""Unit letters and names, ArduPilot's letters where it has one."""
MULTIPLIERS: dict[str, float] = {"-": 0.0, "0": 1.0, "F": 1e-6}
"""Multiplier letters: '-' not a number to scale, '0' base units, 'F' micro (TimeUS)."""


@dataclass(frozen=True)
class Field:
    """One field of a message: its label, the signal column it carries, format, unit, multiplier."""

    label: str
    column: str
    fmt: str = "d"
    unit: str = "-"
    mult: str = "0"


@dataclass(frozen=True)
class Message:
    name: str
    fields: tuple[Field, ...]


def _f(label: str, column: str, unit: str, fmt: str = "d") -> Field:
    return Field(label, column, fmt, unit, "-" if unit == "-" else "0")


SIGNAL_MESSAGES: tuple[Message, ...] = (
    Message("VSTA", (_f("Mode", "mode", "-", "B"), _f("Armed", "armed", "-", "B"), _f("FS", "failsafe", "-", "B"),
                     _f("MSeq", "mission_seq", "-", "I"), _f("MSt", "mission_state", "-", "B"),
                     _f("A12V", "auto_12v", "-", "B"), _f("LogM", "logging_marker", "-", "b"),
                     _f("Rej", "mavlink_rejected", "-", "I"))),
    Message("NAVE", (_f("Src", "source", "-"), _f("Trust", "trusted", "-"), _f("N", "north", "m"),
                     _f("E", "east", "m"), _f("Psi", "psi", "r"), _f("U", "u", "n"), _f("V", "v", "n"),
                     _f("R", "r", "E"), _f("Lat", "lat", "D"), _f("Lng", "lon", "U"))),
    Message("GUID", (_f("SpdRef", "speed_ref", "n"), _f("PsiRef", "psi_ref", "r"), _f("XTrack", "xtrack", "m"),
                     _f("WpDist", "wp_dist", "m"))),
    Message("CTRL", (_f("ThrCmd", "throttle_cmd_pct", "%"), _f("StrCmd", "steering_cmd_deg", "d"),
                     _f("StrMeas", "steering_measured_deg", "d"))),
    Message("ADPT", (_f("Scale", "thrust_scale", "-"), _f("Est", "thrust_est", "-"), _f("Sig", "thrust_sigma", "-"),
                     _f("Frz", "adapt_frozen", "-"))),
    Message("SIMT", (_f("N", "true_north", "m"), _f("E", "true_east", "m"), _f("Psi", "true_psi", "r"),
                     _f("U", "true_u", "n"), _f("V", "true_v", "n"), _f("R", "true_r", "E"),
                     _f("Thr", "throttle_actual_pct", "%"), _f("Str", "steering_actual_deg", "d"))),
    Message("SIML", (_f("N", "true_lead_north", "m"), _f("E", "true_lead_east", "m"), _f("Psi", "true_lead_psi", "r"),
                     _f("U", "true_lead_u", "n"), _f("EAl", "foll_true_along", "m"),
                     _f("ECr", "foll_true_across", "m"), _f("Sep", "foll_true_sep", "m"),
                     _f("Age", "lead_heard_age", "s"))),
)
"""The signal log's columns as DataFlash messages (``t`` is every message's TimeUS). SIMT, the
simulator's true state, is written only when it has a value (a SITL run); SIML, the simulated lead
boat (``marv sitl --lead``), likewise."""

TIME = Field("TimeUS", "t", "Q", "s", "F")
MODE_COLUMN = "mode"


class _Type:
    """A message type ready to pack: id, struct, field columns."""

    def __init__(self, type_id: int, name: str, fmt: str, labels: Sequence[str], units: str, mults: str) -> None:
        if not 0 <= type_id <= 255 or type_id == FMT_TYPE and name != "FMT":
            raise ValueError(f"DataFlash message id {type_id} not free")
        if len(name) > 4 or len(fmt) > 16 or len(",".join(labels)) > 64 or len(labels) != len(fmt):
            raise ValueError(f"DataFlash message {name}: at most 4 letters of name, 16 fields, 64 of labels")
        self.type_id, self.name, self.fmt, self.labels, self.units, self.mults = type_id, name, fmt, labels, units, mults
        self.struct = struct.Struct("<" + "".join(STRUCT[c] for c in fmt))
        self.length = 3 + self.struct.size

    def pack(self, *values: Any) -> bytes:
        return HEAD + bytes([self.type_id]) + self.struct.pack(*values)


def _text(s: str) -> bytes:
    return s.encode("ascii")


FMT = _Type(FMT_TYPE, "FMT", "BBnNZ", ("Type", "Length", "Name", "Format", "Columns"), "-----", "-----")
UNIT = _Type(129, "UNIT", "QbZ", ("TimeUS", "Id", "Label"), "s--", "F--")
MULT = _Type(130, "MULT", "Qbd", ("TimeUS", "Id", "Mult"), "s--", "F--")
FMTU = _Type(131, "FMTU", "QBNN", ("TimeUS", "FmtType", "UnitIds", "MultIds"), "s---", "F---")
MODE = _Type(132, "MODE", "QMBB", ("TimeUS", "Mode", "ModeNum", "Rsn"), "s---", "F---")
PARM = _Type(133, "PARM", "QNff", ("TimeUS", "Name", "Value", "Default"), "s---", "F---")
MSG = _Type(134, "MSG", "QZ", ("TimeUS", "Message"), "s-", "F-")
FIRST_DATA_TYPE = 140


class DataFlashLog(BackgroundWriter):
    """Background writer of signal rows (mappings by column name) as a DataFlash log."""

    binary = True

    def __init__(self, path: str | Path, messages: Sequence[Message] = SIGNAL_MESSAGES,
                 queue_rows: int = QUEUE_ROWS, on_error: Callable[[str], None] | None = None,
                 params: Mapping[str, tuple[float, float]] | None = None, title: str = "") -> None:
        """``params``: name -> (value, default) of every parameter at the start; ``title``: the
        first MSG, naming the vehicle (the readers name MODE numbers after the word "Rover" in it)."""
        self.types: list[tuple[_Type, tuple[Field, ...]]] = []
        columns: set[str] = {TIME.column}
        for i, message in enumerate(messages):
            fields = (TIME,) + tuple(message.fields)
            for f in message.fields:
                if f.column in columns:
                    raise ValueError(f"signal column {f.column!r} in two DataFlash fields")
                if f.unit not in UNITS or f.mult not in MULTIPLIERS:
                    raise ValueError(f"{message.name}.{f.label}: unknown unit {f.unit!r} or multiplier {f.mult!r}")
                columns.add(f.column)
            t = _Type(FIRST_DATA_TYPE + i, message.name, "".join(f.fmt for f in fields),
                      tuple(f.label for f in fields), "".join(f.unit for f in fields), "".join(f.mult for f in fields))
            self.types.append((t, fields))
        self.columns = frozenset(columns)
        self._required = frozenset(f.column for _t, fields in self.types for f in fields if f.fmt in INTEGER_FORMATS)
        self._mode: int | None = None
        self._params = dict(params or {})
        self._title = title
        self._time_us = 0       # of the last row, for the records that come between rows
        self.bad_rows = 0       # rows with a value a field cannot hold (e.g. a negative count)
        super().__init__(path, queue_rows, on_error, what="DataFlash log")

    def write(self, row: Mapping[str, object]) -> None:
        """Queue one row; integer fields must have a value, floats may be missing (NaN)."""
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise ValueError(f"unknown DataFlash column(s) {unknown}")
        missing = [c for c in self._required if row.get(c) is None]
        if missing:
            raise ValueError(f"DataFlash integer column(s) {sorted(missing)} need a value")
        self.put(dict(row))

    def parameter(self, name: str, value: float, default: float) -> None:
        """Queue a PARM record: a parameter changed."""
        self.put((PARM, name, float(value), float(default)))

    def message(self, text: str) -> None:
        """Queue a MSG record (at most 64 characters are kept)."""
        self.put((MSG, text))

    def _begin(self, f: IO) -> None:
        header = [FMT.pack(FMT_TYPE, FMT.length, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")]
        all_types = [UNIT, MULT, FMTU, MODE, PARM, MSG] + [t for t, _ in self.types]
        header += [FMT.pack(t.type_id, t.length, _text(t.name), _text(t.fmt), _text(",".join(t.labels)))
                   for t in all_types]
        header += [UNIT.pack(0, ord(k), _text(v)) for k, v in UNITS.items()]
        header += [MULT.pack(0, ord(k), v) for k, v in MULTIPLIERS.items()]
        header += [FMTU.pack(0, t.type_id, _text(t.units), _text(t.mults)) for t in all_types]
        if self._title:
            header.append(MSG.pack(0, self._title.encode("ascii", "replace")[:64]))
        header += [PARM.pack(0, _text(name), value, default) for name, (value, default) in self._params.items()]
        f.write(b"".join(header))

    def _write_item(self, f: IO, row: dict | tuple) -> None:
        try:
            records = self._event(row) if isinstance(row, tuple) else self._records(row)
        except (struct.error, ValueError, TypeError, OverflowError) as exc:
            self.bad_rows += 1
            if self.bad_rows == 1 and self._on_error is not None:
                self._on_error(f"{self.what} {self.path}: a record not written: {exc}")
            return
        f.write(records)

    def _event(self, item: tuple) -> bytes:
        kind, *values = item
        if kind is PARM:
            name, value, default = values
            return PARM.pack(self._time_us, _text(name), value, default)
        return MSG.pack(self._time_us, values[0].encode("ascii", "replace")[:64])

    def _records(self, row: dict) -> bytes:
        time_us = round(float(row[TIME.column]) * 1e6)
        self._time_us = time_us
        out = []
        mode = row.get(MODE_COLUMN)
        if mode is not None and int(mode) != self._mode:
            self._mode = int(mode)
            out.append(MODE.pack(time_us, self._mode, self._mode, 0))
        for t, fields in self.types:
            values = [row.get(fl.column) for fl in fields[1:]]
            if all(v is None for v in values):
                continue          # e.g. the simulator's true state on the boat
            out.append(t.pack(time_us, *(_value(v, fl.fmt) for v, fl in zip(values, fields[1:]))))
        return b"".join(out)


def _value(v: object, fmt: str) -> Any:
    if fmt in INTEGER_FORMATS:
        return int(v)  # type: ignore[call-overload]
    if v is None:
        return math.nan
    return float(v)  # type: ignore[arg-type]
