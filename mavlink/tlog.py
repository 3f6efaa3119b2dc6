"""MAVLink telemetry logs (``.tlog``): every packet in and out, as pymavlink and MAVExplorer read them.

A record is the packet's time as a big-endian uint64 of microseconds since the Unix epoch,
then the packet's bytes. Written by a background thread so the control loop never waits on it.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from marv_autopilot.files.background import BackgroundWriter

QUEUE_PACKETS = 20000


class TlogWriter(BackgroundWriter):
    binary = True

    def __init__(self, path: str | Path, on_error: Callable[[str], None] | None = None) -> None:
        super().__init__(path, QUEUE_PACKETS, on_error, what="tlog")

    def record(self, msg: Any, unix_time: float) -> None:
        """Log one packed or received pymavlink message."""
        buf = msg.get_msgbuf()
        if buf:
            self.put((int(unix_time * 1e6), bytes(buf)))

    def _write_item(self, f: IO, item: tuple[int, bytes]) -> None:
        f.write(struct.pack(">Q", item[0]) + item[1])
