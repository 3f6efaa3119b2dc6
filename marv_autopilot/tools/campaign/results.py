"""The results table: one CSV row per finished run, appended and fsynced as each run completes.

CSV rather than Parquet parts: a row is a few hundred bytes and runs finish at most a few per
second even on a large cluster, so an append plus fsync per row costs nothing, and a kill at
any instant loses at most the row being written (a torn last line, which ``open`` drops). A
Parquet part per batch would lose the whole unwritten batch, and per-row parts would mean
thousands of files. The table stays readable with any tool, and pyarrow reads it back fast.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

from marv_autopilot.tools.campaign.design import Run

RESULTS_FILE = "results.csv"
RUN_COLUMNS = ["run_id", "index", "status", "error", "mission", "model", "guidance", "sea_state",
               "seed_index", "seed"]
DISTURBANCE_COLUMNS = ["current", "wind", "waves"]
REPORT_COLUMNS = ["completed", "waypoints_reached", "waypoints_total", "sim_time_s", "completion_time_s",
                  "wall_time_s", "xte_rms_m", "xte_p95_m", "xte_max_m", "speed_err_rms_mps",
                  "min_wp_distance_m", "failure", "version", "options"]
FOLLOW_COLUMNS = ["follow_time_s", "follow_err_rms_m", "follow_err_p95_m", "follow_err_max_m", "follow_along_rms_m",
                  "follow_across_rms_m", "follow_sep_min_m", "follow_age_mean_s", "follow_age_max_s"]
"""A FOLLOW campaign's figures (``sitl.follow_scoring``), after the report's own."""
TAIL_COLUMNS = ["report_extra", "command"]
OK, FAILED = "ok", "failed"


class ResultsError(ValueError):
    """The results table in DIR cannot be continued; the message says why."""


def lead_columns(runs: list[Run]) -> list[str]:
    """``lead.mission`` and ``lead.<option>`` of a FOLLOW campaign's runs (none without a lead)."""
    names = sorted({n for r in runs for n in r.lead if n != "mission"})
    return (["lead.mission"] + [f"lead.{n}" for n in names]) if any(r.lead for r in runs) else []


def columns_for(runs: list[Run]) -> list[str]:
    names = sorted({n for r in runs for n in r.params})
    following = any(r.lead for r in runs)
    return (RUN_COLUMNS + lead_columns(runs) + [f"param.{n}" for n in names] + DISTURBANCE_COLUMNS + REPORT_COLUMNS
            + (FOLLOW_COLUMNS if following else []) + TAIL_COLUMNS)


def encode(value: object) -> str:
    """One CSV cell, always on one line: lists and mappings as JSON, None as empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    return " | ".join(str(value).splitlines())


def row_for(run: Run, command: str, status: str, error: str | None, report: dict | None) -> dict[str, str]:
    """The flattened row: the run's factors and seed, then every figure of its report."""
    row: dict[str, object] = {"run_id": run.run_id, "index": run.index, "status": status, "error": error,
                              "mission": run.mission, "model": run.model, "guidance": run.guidance,
                              "sea_state": run.sea_state, "seed_index": run.seed_index, "seed": run.seed}
    row.update({f"lead.{n}": v for n, v in run.lead.items()})
    row.update({f"param.{n}": v for n, v in run.params.items()})
    row.update({k: run.disturbances.get(k) for k in DISTURBANCE_COLUMNS})
    known = REPORT_COLUMNS + (FOLLOW_COLUMNS if run.lead else [])
    row.update(dict.fromkeys(known))
    extra = {}
    for key, value in (report or {}).items():
        if key in known:
            row[key] = value
        elif key != "seed":
            extra[key] = value
    row["report_extra"] = extra or None
    row["command"] = command
    return {k: encode(v) for k, v in row.items()}


class ResultsTable:
    """Appends rows durably; on reopening drops a torn last row and refuses a different header."""

    def __init__(self, directory: Path, columns: list[str]) -> None:
        self.path = Path(directory) / RESULTS_FILE
        self.columns = columns
        self.rows: dict[str, dict[str, str]] = {}
        self.dropped_torn_row = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists() and self.path.stat().st_size:
            self._load()
        else:
            with open(self.path, "w", newline="") as f:
                self._writer(f).writerow(columns)
                f.flush()
                os.fsync(f.fileno())

    @staticmethod
    def _writer(f: io.TextIOBase) -> "csv._writer":
        return csv.writer(f, lineterminator="\n")

    def _load(self) -> None:
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):   # killed in the middle of a row: that run was not recorded
            with open(self.path, "r+b") as f:
                f.truncate(end)
                os.fsync(f.fileno())
            self.dropped_torn_row = True
            data = data[:end]
        reader = csv.reader(io.StringIO(data.decode()))
        header = next(reader, None)
        if header != self.columns:
            raise ResultsError(f"{self.path}: its columns are not this spec's (the factors changed); "
                               f"continue it with the spec that made it, or choose another --out")
        for lineno, cells in enumerate(reader, 2):
            if len(cells) != len(header):
                raise ResultsError(f"{self.path}:{lineno}: {len(cells)} cells, expected {len(header)}")
            row = dict(zip(header, cells))
            self.rows[row["run_id"]] = row

    def append(self, row: dict[str, str]) -> None:
        """Write one row and fsync it: once this returns, the run survives a kill or power loss."""
        with open(self.path, "a", newline="") as f:
            self._writer(f).writerow([row.get(c, "") for c in self.columns])
            f.flush()
            os.fsync(f.fileno())
        self.rows[row["run_id"]] = row


def read_results(directory: Path) -> list[dict[str, str]]:
    """The rows of DIR's results table as strings (torn last row left out)."""
    path = Path(directory) / RESULTS_FILE
    data = path.read_bytes()
    data = data[:data.rfind(b"\n") + 1]
    reader = csv.DictReader(io.StringIO(data.decode()))
    return list(reader)
