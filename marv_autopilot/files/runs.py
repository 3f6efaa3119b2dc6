"""One folder per run inside a ``--log DIR``, so that no run's logs ever overwrite another's.

A run folder is named after the run's start (local time) ``YYYY-MM-DDTHH-MM-SS``, with ``-2``,
``-3``... for runs started in the same second. Tools that read logs take DIR itself too and
resolve it to its newest run (``signal_log_in``).
"""

from __future__ import annotations

import time
from pathlib import Path

STAMP_FORMAT = "%Y-%m-%dT%H-%M-%S"
STAMP_LENGTH = len("2026-12-24T10-31-05")
SIGNAL_LOG = "signals.csv"
DATAFLASH_LOG = "signals.bin"
"""The signal log as an ArduPilot DataFlash log (``marv_autopilot.files.dataflash``), which the log
protocol and MAVFTP serve."""


def new_run_folder(parent: Path, now: float | None = None) -> Path:
    """Create and return a run folder in ``parent`` that did not exist before (OSError if it cannot)."""
    stamp = time.strftime(STAMP_FORMAT, time.localtime(time.time() if now is None else now))
    n = 1
    while True:
        folder = Path(parent) / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            n += 1


def _run_key(folder: Path) -> tuple[str, int] | None:
    """Sort key of a run folder's name, None if the name is not one."""
    stamp, suffix = folder.name[:STAMP_LENGTH], folder.name[STAMP_LENGTH:]
    try:
        time.strptime(stamp, STAMP_FORMAT)
    except ValueError:
        return None
    if not suffix:
        return stamp, 1
    if suffix[0] == "-" and suffix[1:].isdigit():
        return stamp, int(suffix[1:])
    return None


def run_folders(parent: str | Path) -> list[Path]:
    """The run folders inside ``parent``, oldest first (none if it cannot be read)."""
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return []
    runs = [(key, p) for p in entries if not p.is_symlink() and p.is_dir() and (key := _run_key(p)) is not None]
    return [p for _key, p in sorted(runs)]


def run_started(folder: Path) -> float:
    """The run's start (unix seconds) from its folder's name."""
    return time.mktime(time.strptime(folder.name[:STAMP_LENGTH], STAMP_FORMAT))


def latest_run_folder(parent: str | Path) -> Path | None:
    """The newest run folder inside ``parent`` (None if it holds none)."""
    runs = run_folders(parent)
    return runs[-1] if runs else None


def signal_log_in(folder: str | Path) -> Path | None:
    """The signal log of a run folder, or of the newest run in a ``--log DIR``; None if neither."""
    folder = Path(folder)
    if (folder / SIGNAL_LOG).is_file():
        return folder / SIGNAL_LOG
    latest = latest_run_folder(folder)
    if latest is not None and (latest / SIGNAL_LOG).is_file():
        return latest / SIGNAL_LOG
    return None
