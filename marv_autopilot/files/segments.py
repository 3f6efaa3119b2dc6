"""Sea-trial segments: the 20 Hz CSV + JSON pairs of ``data/sea-trials`` (see its README).

Empty fields become NaN. The segment is returned as named numpy columns so that replay,
estimation and system identification read the same thing.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REVERSE_DEADBAND_PCT = 5.0
"""The logged reverse lever idles at 0.1-0.6 %; only a pull past this engages the bucket."""


@dataclass
class Segment:
    name: str
    columns: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    def __contains__(self, key: str) -> bool:
        return key in self.columns

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def window(self, start: float | None, end: float | None) -> "Segment":
        """The rows with start <= t <= end, time re-based to start at 0."""
        t = self.t
        keep = np.ones(len(t), bool)
        if start is not None:
            keep &= t >= start
        if end is not None:
            keep &= t <= end
        cols = {k: v[keep] for k, v in self.columns.items()}
        if len(cols["t"]):
            cols["t"] = cols["t"] - cols["t"][0]
        return Segment(self.name, cols, self.meta)


def load_segment(path: str | Path) -> Segment:
    """Read ``<id>.csv`` (and ``<id>.json`` beside it, if present)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such segment")
    with path.open(newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file") from None
        rows = list(reader)
    if "t" not in header:
        raise ValueError(f"{path}: not a sea-trial segment (no 't' column)")
    data = np.full((len(rows), len(header)), np.nan)
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"{path}:{i + 2}: {len(row)} fields, expected {len(header)}")
        for j, cell in enumerate(row):
            if cell:
                try:
                    data[i, j] = float(cell)
                except ValueError:
                    raise ValueError(f"{path}:{i + 2}: column {header[j]!r}: {cell!r} is not a number") from None
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    return Segment(path.stem, {name: data[:, j] for j, name in enumerate(header)}, meta)
