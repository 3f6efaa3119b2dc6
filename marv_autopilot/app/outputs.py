"""Output paths, checked before the work starts, so that no run or fit is lost to one.

Every ``marv`` subcommand that writes (``--report``, ``--log``, ``--out``, a convert or write
target) asks here first: the folder exists or can be created and can be written to, or the
command stops at once with a one-line ``OutputError`` naming the path, exit status 2. Only then
does the work begin. ``--log DIR`` never overwrites: each run gets a folder of its own inside DIR
(``run_folder``), named after its start time.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from marv_autopilot.files.runs import new_run_folder


class OutputError(ValueError):
    """An output path cannot be written; the message names it and says why."""


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_folder(path: str | Path, what: str) -> Path:
    """``path`` as a folder that exists (created if need be) and can be written to."""
    folder = Path(path)
    _writable(folder, f"{what} {folder}")
    return folder


def check_file(path: str | Path, what: str) -> Path:
    """``path`` as a file that can be written (atomically, beside itself): not a folder, and
    its folder exists or can be created and is writable. An existing file is replaced later."""
    target = Path(path)
    name = f"{what} {target}"
    if target.is_dir():
        raise OutputError(f"{name}: is a folder, expected a file name")
    if target.exists() and not os.access(target, os.W_OK):
        raise OutputError(f"{name}: file is not writable")
    _writable(target.parent, name)
    return target


def _writable(folder: Path, name: str) -> None:
    """Create ``folder`` if need be and probe it with a file created and removed: a mode check
    says nothing for root or on a read-only mount (``os.access`` is asked first all the same)."""
    folder_ = "the folder" if name.endswith(str(folder)) else f"the folder {folder}"
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{name}: {folder} is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{name}: cannot create {folder_}: {_reason(exc)}") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{name}: {folder_} is not writable")
    try:
        fd, probe = tempfile.mkstemp(prefix=".marv-write-check.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{name}: {folder_} is not writable: {_reason(exc)}") from None


def run_folder(parent: str | Path) -> Path:
    """A new folder for one run's logs inside ``parent`` (see ``marv_autopilot.files.runs``):
    never an existing one, so a run never overwrites another's logs."""
    base = check_folder(parent, "--log")
    try:
        return new_run_folder(base)
    except OSError as exc:
        raise OutputError(f"--log {base}: cannot create a run folder: {_reason(exc)}") from None
