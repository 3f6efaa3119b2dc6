"""The signal log: every internal signal at the control rate, one CSV row per tick.

Why CSV with a header: it is readable by everything a researcher reaches for (a spreadsheet,
pandas, MATLAB, ``marv plot``), it streams (rows go out as they happen, no index to finish), and
it is append-safe: a power cut loses at most the rows still buffered, and what is on disk up to
the last newline is a valid file. The first line ``# marv-signal-log 1`` says what the file is;
the second is the header. Empty field = not available (e.g. no estimate yet).

The writer never blocks the control loop (``marv_autopilot.files.background``): rows go to a
thread through a bounded queue, drops are counted, a full disk is reported once, not fatal.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from marv_autopilot.files.background import BackgroundWriter
from marv_autopilot.files.segments import Segment

MAGIC = "# marv-signal-log 1"
QUEUE_ROWS = 4096
"""Rows the queue holds: 80 s at 50 Hz, far beyond any disk stall worth riding out."""

STATE_ALIASES: dict[str, tuple[str, ...]] = {
    "north": ("true_north", "north"),
    "east": ("true_east", "east"),
    "yaw": ("true_psi", "true_yaw", "psi", "yaw"),
    "u": ("true_u", "u"),
    "v": ("true_v", "v"),
    "r": ("true_r", "r"),
}
"""Replay/sysid state column <- log columns, first present wins. The true simulated state
(SITL) is preferred: it is the hull the model should match; the estimate is used otherwise.
When a true column replaces an estimate column of the same name, the estimate stays as
``est_<name>``."""

INPUT_ALIASES: dict[str, tuple[str, ...]] = {
    "throttle_cmd": ("throttle_actual_pct", "throttle_cmd_pct", "throttle_pct"),
    "steering_angle": ("steering_actual_deg", "steering_measured_deg"),
    "steering_cmd": ("steering_cmd_deg",),
    "t": ("time_s",),
}
"""Input columns as the sea-trial segments name them <- log columns (what drove the jet first)."""


class SignalLog(BackgroundWriter):
    """Background CSV writer of rows with fixed ``columns``; see the module doc."""

    def __init__(self, path: str | Path, columns: Sequence[str], queue_rows: int = QUEUE_ROWS,
                 on_error: Callable[[str], None] | None = None) -> None:
        columns = [str(c) for c in columns]
        if not columns:
            raise ValueError("a signal log needs at least one column")
        if len(set(columns)) != len(columns):
            raise ValueError(f"duplicate column names in {columns}")
        if any(not c or "," in c or "\n" in c for c in columns):
            raise ValueError("column names must be non-empty and contain no comma or newline")
        self.columns = columns
        self._index = {c: i for i, c in enumerate(columns)}
        self._csv = None
        super().__init__(path, queue_rows, on_error, what="signal log")

    @property
    def rows_written(self) -> int:
        return self.written

    def write(self, row: Mapping[str, object] | Sequence[object]) -> None:
        """Queue one row (a mapping by column name, missing = empty, or a full sequence)."""
        if isinstance(row, Mapping):
            unknown = [k for k in row if k not in self._index]
            if unknown:
                raise ValueError(f"unknown signal-log column(s) {unknown}")
            values = [row.get(c) for c in self.columns]
        else:
            values = list(row)
            if len(values) != len(self.columns):
                raise ValueError(f"row has {len(values)} values, the log has {len(self.columns)} columns")
        self.put(values)

    def _begin(self, f) -> None:
        f.write(MAGIC + "\n" + ",".join(self.columns) + "\n")
        self._csv = csv.writer(f)

    def _write_item(self, f, values) -> None:
        self._csv.writerow([_cell(v) for v in values])


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, np.floating):
        return _cell(float(value))
    return str(value)


def is_signal_log(path: str | Path) -> bool:
    """True if ``path`` starts with the signal-log magic line."""
    try:
        with Path(path).open() as f:
            return f.readline().rstrip("\r\n") == MAGIC
    except (OSError, UnicodeDecodeError):
        return False


def read_signal_log(path: str | Path) -> Segment:
    """The log as a ``Segment``: numeric columns as float arrays, text columns (e.g. a mode name)
    as object arrays, plus the replay/sysid names of ``STATE_ALIASES``/``INPUT_ALIASES``.

    A last line cut short by a power cut is dropped; any other malformed row is an error.
    """
    path = Path(path)
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    if not lines or lines[0].rstrip("\r\n") != MAGIC:
        raise ValueError(f"{path}: not a MARV signal log (no '{MAGIC}' first line)")
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]                      # interrupted mid-row
    rows = list(csv.reader(io.StringIO("".join(lines[1:]))))
    if not rows:
        raise ValueError(f"{path}: no header line")
    header, rows = rows[0], rows[1:]
    cols: dict[str, np.ndarray] = {}
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"{path}:{i + 3}: {len(row)} fields, expected {len(header)}")
    for j, name in enumerate(header):
        cells = [row[j] for row in rows]
        try:
            cols[name] = np.array([float(c) if c else np.nan for c in cells])
        except ValueError:
            cols[name] = np.array(cells, dtype=object)
    cols = map_signal_columns(cols)
    if "t" not in cols:
        raise ValueError(f"{path}: no time column ('t' or 'time_s')")
    return Segment(path.stem, cols, {"source": {"signal_log": str(path)}})


def map_signal_columns(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Add the sea-trial column names replay and sysid read (see the alias tables)."""
    out = dict(cols)
    for target, sources in STATE_ALIASES.items():
        src = next((s for s in sources if s in cols), None)
        if src is not None and src != target:
            if target in cols:
                out[f"est_{target}"] = cols[target]
            out[target] = cols[src]
    for target, sources in INPUT_ALIASES.items():
        if target not in cols:
            src = next((s for s in sources if s in cols), None)
            if src is not None:
                out[target] = cols[src]
    return out


def marker_intervals(t: np.ndarray, marker: np.ndarray) -> list[tuple[int, float, float]]:
    """The OCU's logging intervals: (marker value, t start, t end) of each run of one value >= 0."""
    out: list[tuple[int, float, float]] = []
    current, t0, t_last = None, 0.0, 0.0
    for ti, m in zip(np.asarray(t, float), np.asarray(marker, float)):
        value = int(m) if m == m and m >= 0 else None
        if value != current:
            if current is not None:
                out.append((current, t0, t_last))
            current, t0 = value, float(ti)
        t_last = float(ti)
    if current is not None:
        out.append((current, t0, t_last))
    return out
