"""The log protocol: the boat's run logs home over MAVLink, as ArduPilot serves its DataFlash logs.

Every ``--log DIR`` run folder holding a DataFlash signal log (``signals.bin``) is one log,
numbered 1, 2, ... oldest first (ArduPilot's numbering, so a new run is the highest number).
LOG_REQUEST_LIST answers LOG_ENTRY per log (or one with ``num_logs`` 0 when there is none);
LOG_REQUEST_DATA queues a byte range of a log, sent as LOG_DATA of 90 bytes; several requests
(MAVProxy re-asks up to 20 missing ranges at once) are served in order; a range that starts at or
after the end, or a transfer ending on a full packet, ends with an empty LOG_DATA, which the
clients take for the end. LOG_REQUEST_END stops the transfers of whoever sent it; LOG_ERASE
removes every finished run folder, never the one being written, and only while disarmed.

Why paced: a download is the lowest priority on the link. ``tick`` sends each transfer at most
``NETWORK_RATE_HZ`` LOG_DATA per second, or ``RADIO_RATE_HZ`` when it goes out on a telemetry
radio (a bounded number per control tick, file reads of 90 bytes each), so the 50 Hz loop and
the CAN frames it drives never wait for it, and a radio keeps room for telemetry.
"""

from __future__ import annotations

import shutil
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from marv_autopilot.files.runs import DATAFLASH_LOG, run_folders, run_started
from mavlink.core import Out, Sender, reply, statustext
from mavlink.dialect import mav

CHUNK = 90                    # LOG_DATA payload
NETWORK_RATE_HZ = 1000.0      # LOG_DATA per second on a network link (90 kB/s)
RADIO_RATE_HZ = 10.0          # on a telemetry radio: 10 kbit/s of 57.6 with framing, room left for telemetry
MAX_RANGES = 64               # queued LOG_REQUEST_DATA per requester
ENTRIES_PER_TICK = 20


class Pacer:
    """How many messages a transfer may send now: a budget that refills at ``rate_hz`` and holds
    at most a 20 ms tick's worth, so a late tick never turns into a burst."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        self._last: float | None = None
        self._budget = 0.0

    def allow(self, t: float) -> int:
        dt = 1.0 / self.rate_hz if self._last is None else max(0.0, t - self._last)
        self._last = t
        self._budget = min(self._budget + dt * self.rate_hz, max(1.0, self.rate_hz * 0.02))
        n = int(self._budget)
        self._budget -= n
        return n


@dataclass(frozen=True)
class LogEntry:
    id: int
    path: Path
    time_utc: int
    size: int


class RunLogs:
    """The run logs in ``root`` (the ``--log DIR``); ``current`` is the run being written."""

    def __init__(self, root: Path | None, current: Path | None = None) -> None:
        self.root = Path(root) if root is not None else None
        self.current = Path(current) if current is not None else None

    def runs(self) -> list[Path]:
        return run_folders(self.root) if self.root is not None else []

    def entries(self) -> list[LogEntry]:
        out = []
        for folder in self.runs():
            path = folder / DATAFLASH_LOG
            try:
                if path.is_symlink() or not path.is_file():
                    continue
                size = path.stat().st_size
            except OSError:
                continue
            out.append(LogEntry(len(out) + 1, path, int(run_started(folder)), size))
        return out

    def erase(self) -> int:
        """Remove every finished run folder; the number removed."""
        removed = 0
        for folder in self.runs():
            if self.current is not None and folder.resolve() == self.current.resolve():
                continue
            shutil.rmtree(folder, ignore_errors=True)
            removed += not folder.exists()
        return removed


@dataclass
class _Transfer:
    sender: Sender
    entry: LogEntry
    file: IO[bytes]
    ranges: deque            # (offset, end) still to send
    pacer: Pacer


class LogService:
    """LOG_REQUEST_LIST / LOG_REQUEST_DATA / LOG_REQUEST_END / LOG_ERASE over ``RunLogs``."""

    def __init__(self, logs: RunLogs, armed: Callable[[], bool],
                 on_radio: Callable[[Sender], bool] = lambda sender: False) -> None:
        """``on_radio(sender)``: whether replies to ``sender`` go out on a telemetry radio."""
        self.logs = logs
        self.armed = armed
        self.on_radio = on_radio
        self._entries: list[tuple[Sender, Any]] = []                 # LOG_ENTRY waiting to go
        self._transfers: dict[tuple[int, int], _Transfer] = {}       # requester -> transfer

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        kind = msg.get_type()
        key = (sender.sysid, sender.compid)
        if kind == "LOG_REQUEST_LIST":
            entries = self.logs.entries()
            if not entries:
                return [reply(mav.MAVLink_log_entry_message(0, 0, 0, 0, 0), sender)]
            last = len(entries)
            wanted = [e for e in entries if msg.start <= e.id <= msg.end]
            self._entries = [(s, m) for s, m in self._entries if (s.sysid, s.compid) != key]   # asked again
            self._entries += [(sender, mav.MAVLink_log_entry_message(e.id, last, last, e.time_utc, e.size))
                              for e in wanted]
            return []
        if kind == "LOG_REQUEST_DATA":
            return self._request_data(msg, sender, key)
        if kind == "LOG_REQUEST_END":
            self._stop(key)
            return []
        if kind == "LOG_ERASE":
            if self.armed():
                return [reply(m, sender) for m in statustext("Log erase refused: disarm first",
                                                            mav.MAV_SEVERITY_WARNING)]
            for k in list(self._transfers):
                self._stop(k)
            removed = self.logs.erase()
            return [reply(m, sender) for m in statustext(f"Erased {removed} logs")]
        return []

    def _request_data(self, msg: Any, sender: Sender, key: tuple[int, int]) -> list[Out]:
        entry = next((e for e in self.logs.entries() if e.id == msg.id), None)
        if entry is None:
            return [reply(m, sender) for m in statustext(f"No log {msg.id}", mav.MAV_SEVERITY_WARNING)]
        transfer = self._transfers.get(key)
        if transfer is not None and transfer.entry.path != entry.path:
            self._stop(key)
            transfer = None
        if transfer is None:
            try:
                pacer = Pacer(RADIO_RATE_HZ if self.on_radio(sender) else NETWORK_RATE_HZ)
                transfer = _Transfer(sender, entry, entry.path.open("rb"), deque(), pacer)
            except OSError as exc:
                return [reply(m, sender) for m in statustext(f"Log {msg.id}: {exc.strerror or exc}",
                                                            mav.MAV_SEVERITY_ERROR)]
            self._transfers[key] = transfer
        transfer.entry = entry   # a growing log (the current run) is served as far as it is now
        start, end = int(msg.ofs), min(int(msg.ofs) + int(msg.count), entry.size)
        if len(transfer.ranges) < MAX_RANGES:
            transfer.ranges.append((start, max(start, end)))
        return []

    def _stop(self, key: tuple[int, int]) -> None:
        transfer = self._transfers.pop(key, None)
        if transfer is not None:
            transfer.file.close()

    def tick(self, t: float) -> list[Out]:
        """LOG_ENTRY a few at a time, then LOG_DATA as each transfer's pace allows."""
        if not (self._entries or self._transfers):
            return []   # nothing listed or downloading: the usual idle tick
        out = [reply(msg, sender) for sender, msg in self._entries[:ENTRIES_PER_TICK]]
        del self._entries[:ENTRIES_PER_TICK]
        for transfer in list(self._transfers.values()):
            if not transfer.ranges:
                continue
            for _ in range(transfer.pacer.allow(t)):
                msg = self._next_data(transfer)
                if msg is None:
                    break
                out.append(reply(msg, transfer.sender))
        return out

    def _next_data(self, transfer: _Transfer) -> Any | None:
        """The next LOG_DATA of ``transfer``, None when it has nothing queued (file kept open)."""
        if not transfer.ranges:
            return None
        start, end = transfer.ranges[0]
        size = transfer.entry.size
        if start >= end:
            transfer.ranges.popleft()
            if start < size:
                return None              # an empty range inside the log: nothing to send
            return mav.MAVLink_log_data_message(transfer.entry.id, start, 0, bytes(CHUNK))
        try:
            transfer.file.seek(start)
            data = transfer.file.read(min(CHUNK, end - start))
        except OSError:
            data = b""
        if not data:                     # the file shrank under us: end the range
            transfer.ranges.popleft()
            return mav.MAVLink_log_data_message(transfer.entry.id, start, 0, bytes(CHUNK))
        start += len(data)
        if start >= end:
            transfer.ranges.popleft()
            if start >= size and len(data) == CHUNK:
                transfer.ranges.appendleft((start, start))   # the empty LOG_DATA that says "the end"
        else:
            transfer.ranges[0] = (start, end)
        return mav.MAVLink_log_data_message(transfer.entry.id, start - len(data), len(data), data.ljust(CHUNK, b"\0"))

    def close(self) -> None:
        for key in list(self._transfers):
            self._stop(key)
