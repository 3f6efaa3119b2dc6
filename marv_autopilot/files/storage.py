"""Atomic, checksummed files: parameters and missions survive a power cut mid-write.

Write to a temporary file in the same folder, fsync, rename over the target, fsync the
folder. ``write_checked`` adds a SHA-256 so that a half-written or corrupted store is detected
and the previous good copy (kept as ``<name>.bak``) is used instead.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path


class CorruptStore(ValueError):
    """A stored file failed its checksum or could not be parsed."""


_umask_lock = threading.Lock()


def _umask() -> int:
    """The process's umask (only readable by setting it, so set it straight back)."""
    with _umask_lock:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str, mode: int | None = None) -> None:
    """``path`` holds ``text`` or its previous content, never half of it. Its mode is ``mode``
    where given (a secret: 0600), else what ``open`` would give (an existing file's own, else
    0666 less the umask), not ``mkstemp``'s private 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if mode is None:
        try:
            mode = stat.S_IMODE(path.stat().st_mode)
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            os.fchmod(f.fileno(), mode)
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def atomic_save(path: Path, save: Callable[[Path], None]) -> None:
    """``save(tmp)`` writes the file (e.g. a figure's ``savefig``) beside ``path``, which it then
    replaces: a reader never sees half a file, and a failure leaves the previous one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        save(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _digest(payload: str) -> str:
    return hashlib.sha256(payload.encode()).hexdigest()


def write_checked(path: Path, data: object) -> None:
    """Store ``data`` as JSON with its checksum; the previous good copy becomes ``.bak``."""
    path = Path(path)
    payload = json.dumps(data, sort_keys=True)
    if path.exists():
        try:
            read_checked(path)
            os.replace(path, path.with_name(path.name + ".bak"))
        except CorruptStore:
            pass
    atomic_write_text(path, json.dumps({"sha256": _digest(payload), "data": json.loads(payload)}, indent=1))


def read_checked(path: Path) -> object:
    """Read a checked store; raises ``CorruptStore`` if its checksum or JSON is bad."""
    path = Path(path)
    try:
        wrapper = json.loads(path.read_text())
        payload = json.dumps(wrapper["data"], sort_keys=True)
        ok = wrapper["sha256"] == _digest(payload)
    except (ValueError, KeyError, TypeError) as exc:
        raise CorruptStore(f"{path}: unreadable ({exc})") from exc
    if not ok:
        raise CorruptStore(f"{path}: checksum mismatch")
    return wrapper["data"]


def read_checked_or_backup(path: Path) -> tuple[object | None, str | None]:
    """The stored data, or the backup's if the main copy is corrupt; plus a warning if so."""
    path = Path(path)
    bak = path.with_name(path.name + ".bak")
    if not path.exists():
        if not bak.exists():
            return None, None
        # write_checked moves the good copy aside before writing: a power cut there leaves only it
        try:
            return read_checked(bak), f"{path}: missing; using the last good copy"
        except CorruptStore as exc:
            return None, f"{path}: missing and {exc}; using defaults"
    try:
        return read_checked(path), None
    except CorruptStore as exc:
        if bak.exists():
            try:
                return read_checked(bak), f"{exc}; using the last good copy"
            except CorruptStore:
                pass
        return None, f"{exc}; no good copy, using defaults"


class CheckedFile:
    """One checksummed JSON file with its ``.bak``: what a store in the core persists through
    (``ParamStore(CheckedFile(path))``), so that the core itself opens no file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __str__(self) -> str:
        return str(self.path)

    def load(self) -> tuple[object | None, str | None]:
        return read_checked_or_backup(self.path)

    def save(self, data: object) -> None:
        write_checked(self.path, data)
