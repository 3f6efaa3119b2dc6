"""A log file written by its own thread, so that logging never blocks the control loop.

``put`` hands an item to the writer thread through a bounded queue and counts a drop when the
queue is full. A write error (a full disk) is kept in ``error`` and reported once through
``on_error``; the loop carries on and later items are counted as dropped. Subclasses say how
the file starts (``_begin``) and how one item is written (``_write_item``).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


class BackgroundWriter:
    binary = False

    def __init__(self, path: str | Path, queue_items: int, on_error: Callable[[str], None] | None = None,
                 what: str = "log") -> None:
        self.path = Path(path)
        self.what = what
        self._queue: queue.Queue = queue.Queue(maxsize=max(1, int(queue_items)))
        self._on_error = on_error
        self.error: str | None = None
        self.dropped = 0
        self.written = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"{what} {self.path.name}", daemon=True)
        self._thread.start()

    def put(self, item: Any) -> None:
        if self._closed or self.error is not None:
            self.dropped += 1
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued, flush and close the file (waits at most ``timeout_s``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            self._report(f"{self.what}: writer stuck; closing with items unwritten")
        self._thread.join(timeout_s)

    def __enter__(self) -> "BackgroundWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- for subclasses -----------------------------------------------------------------
    def _begin(self, f: IO) -> None:
        """Write the file's header, if it has one."""

    def _write_item(self, f: IO, item: Any) -> None:
        raise NotImplementedError

    # --- the writer thread ----------------------------------------------------------------
    def _report(self, message: str) -> None:
        if self.error is None:
            self.error = message
            if self._on_error is not None:
                self._on_error(message)

    def _run(self) -> None:
        f = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            f = self.path.open("wb") if self.binary else self.path.open("w", newline="")
            self._begin(f)
        except OSError as exc:
            self._report(f"{self.what} {self.path}: {exc.strerror or exc}")
        pending = 0                     # items in the file's buffer, not yet on disk
        while True:
            item = self._queue.get()
            if item is None:
                break
            if f is None or self.error is not None:
                self.dropped += 1
                continue
            pending += 1
            try:
                self._write_item(f, item)
                if self._queue.empty():
                    f.flush()
                    self.written, pending = self.written + pending, 0
            except OSError as exc:
                self.dropped, pending = self.dropped + pending, 0
                self._report(f"{self.what} {self.path}: {exc.strerror or exc}; logging stopped")
        if f is not None:
            try:
                f.close()
                self.written += pending
            except OSError as exc:
                self.dropped += pending
                self._report(f"{self.what} {self.path}: {exc.strerror or exc}")
