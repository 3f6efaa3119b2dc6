"""MAVFTP, read-only, as far as QGroundControl, MAVProxy and MAVSDK need it.

What it serves (nothing else exists for it):
- ``@PARAM/param.pck``: every parameter in the packed format ArduPilot serves and QGC and
  MAVProxy read for a fast parameter download (``?withdefaults=1`` adds the defaults);
- ``/logs/<run>/<file>``: the run folders of ``--log DIR`` and their files (``signals.bin``,
  ``signals.csv``, ``mavlink.tlog``, ``can.log``...), never the signing store ``signing.json``.
Paths are taken apart name by name, never joined to a disk path as given: ``..``, a symlink or
anything outside those roots is refused (FileProtected), a missing file is FileNotFound.

Operations: ListDirectory, OpenFileRO, ReadFile, BurstReadFile, CalcFileCRC32, TerminateSession,
ResetSessions. Writes, removes, renames and directories are NAKed FileProtected: the boat's files
are the boat's. A session is the number the client asks for (ArduPilot's rule, which MAVProxy's
parallel sessions rely on); an idle one expires after ``SESSION_IDLE_S``. A request repeated with
the same sequence number, session and contents gets the same reply again (the client lost ours);
a client's sessions each count their own sequence numbers, so each has its own last reply.

Why paced: like a log download, a burst is the link's lowest priority. ``tick`` sends a burst at
most ``NETWORK_RATE_HZ`` packets per second (``RADIO_RATE_HZ`` on a telemetry radio) and reads
files in 239-byte pieces; a CRC over a large file
is summed ``CRC_BYTES_PER_TICK`` at a time, so the control loop never waits for the disk.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from marv_autopilot.core.params import INT, ParamStore, definition
from mavlink.core import Out, Sender, reply
from mavlink.dialect import mav
from mavlink.logs import Pacer, RunLogs
from mavlink.signing import STORE_NAME

OP_NONE, OP_TERMINATE, OP_RESET, OP_LIST, OP_OPEN_RO, OP_READ = 0, 1, 2, 3, 4, 5
OP_CREATE, OP_WRITE, OP_REMOVE_FILE, OP_CREATE_DIR, OP_REMOVE_DIR, OP_OPEN_WO = 6, 7, 8, 9, 10, 11
OP_TRUNCATE, OP_RENAME, OP_CRC32, OP_BURST_READ = 12, 13, 14, 15
OP_ACK, OP_NAK = 128, 129
WRITE_OPS = frozenset({OP_CREATE, OP_WRITE, OP_REMOVE_FILE, OP_CREATE_DIR, OP_REMOVE_DIR, OP_OPEN_WO,
                       OP_TRUNCATE, OP_RENAME})
ERR_FAIL, ERR_FAIL_ERRNO, ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS = 1, 2, 3, 4, 5
ERR_EOF, ERR_UNKNOWN_COMMAND, ERR_FILE_EXISTS, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 6, 7, 8, 9, 10
_HEADER = struct.Struct("<HBBBBBBI")   # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
PAYLOAD_LEN = 251
DATA_LEN = PAYLOAD_LEN - _HEADER.size  # 239
MAX_SESSIONS = 8
SESSION_IDLE_S = 20.0
BURST_BYTES = 80 * DATA_LEN            # one burst, then the client asks for the next
NETWORK_RATE_HZ = 400.0                # burst packets per second on a network link (95 kB/s)
RADIO_RATE_HZ = 5.0                    # on a telemetry radio (11 kbit/s of 57.6 with framing)
CRC_BYTES_PER_TICK = 1 << 20
PARAM_FILE = "@PARAM/param.pck"
LOGS = "logs"

PCK_MAGIC, PCK_MAGIC_DEFAULTS = 0x671B, 0x671C
PCK_INT32, PCK_FLOAT = 3, 4            # AP_Param types


def ftp_payload(seq: int, session: int, opcode: int, req_opcode: int, data: bytes = b"", offset: int = 0,
                burst_complete: bool = False) -> list[int]:
    """A FILE_TRANSFER_PROTOCOL payload as the 251-int list pymavlink wants."""
    raw = _HEADER.pack(seq & 0xFFFF, session, opcode, len(data), req_opcode, int(burst_complete), 0, offset) + data
    return list(raw.ljust(PAYLOAD_LEN, b"\0"))


def parse_ftp(payload: Any) -> tuple[int, int, int, int]:
    """seq, session, opcode, offset of a request payload."""
    raw = bytes(payload)[:_HEADER.size].ljust(_HEADER.size, b"\0")
    seq, session, opcode, _size, _req, _burst, _pad, offset = _HEADER.unpack(raw)
    return seq, session, opcode, offset


def crc32(data: bytes, crc: int = 0) -> int:
    """ArduPilot's and MAVSDK's file CRC: the CRC-32 table without zlib's pre/post inversion."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def param_pck(store: ParamStore, with_defaults: bool = False) -> bytes:
    """The parameters packed as ArduPilot's ``@PARAM/param.pck``: a header (magic, count, count),
    then per parameter a type byte (low nibble; high nibble bit 0 = a default follows), a byte
    with the name's length in common with the previous name (low nibble) and the length of the
    rest less one (high nibble), the rest of the name, the value and perhaps the default."""
    out = bytearray()
    previous = b""
    params = list(store)
    for p in params:
        name = p.name.encode("ascii")
        common = 0
        while common < min(len(name) - 1, len(previous), 15) and name[common] == previous[common]:
            common += 1
        rest = name[common:]
        is_int = definition(p.name).type == INT
        code, fmt = (PCK_INT32, "<i") if is_int else (PCK_FLOAT, "<f")
        value = store[p.name]
        has_default = with_defaults and value != p.default
        out += bytes([code | (0x10 if has_default else 0), common | ((len(rest) - 1) << 4)]) + rest
        out += struct.pack(fmt, int(value) if is_int else value)
        if has_default:
            out += struct.pack(fmt, int(p.default) if is_int else p.default)
        previous = name
    header = struct.pack("<HHH", PCK_MAGIC_DEFAULTS if with_defaults else PCK_MAGIC, len(params), len(params))
    return header + bytes(out)


class FtpRefused(Exception):
    """A request that gets a NAK with ``code``."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


@dataclass
class _Session:
    owner: tuple[int, int]
    size: int
    data: bytes | None = None          # a generated file (param.pck)
    file: IO[bytes] | None = None      # a file on disk
    last_used: float = 0.0

    def read(self, offset: int, n: int) -> bytes:
        if self.data is not None:
            return self.data[offset:min(offset + n, self.size)]
        assert self.file is not None
        self.file.seek(offset)
        return self.file.read(max(0, min(n, self.size - offset)))

    def close(self) -> None:
        if self.file is not None:
            self.file.close()


@dataclass
class _Burst:
    sender: Sender
    session_id: int
    seq: int
    offset: int
    end: int
    chunk: int
    pacer: Pacer


@dataclass
class _Crc:
    sender: Sender
    seq: int
    session_id: int
    file: IO[bytes]
    crc: int = 0


class FtpService:
    """FILE_TRANSFER_PROTOCOL over the parameters and the run logs; see the module doc."""

    def __init__(self, params: ParamStore | None = None, logs: RunLogs | None = None,
                 on_radio: Callable[[Sender], bool] = lambda sender: False) -> None:
        """``on_radio(sender)``: whether replies to ``sender`` go out on a telemetry radio."""
        self.params = params
        self.logs = logs or RunLogs(None)
        self.on_radio = on_radio
        self._sessions: dict[int, _Session] = {}
        self._last: dict[tuple, tuple[bytes, Any]] = {}   # (requester, session) -> (request header, reply)
        self._bursts: dict[tuple[int, int], _Burst] = {}           # (requester, session) -> burst
        self._crcs: list[_Crc] = []
        self._now = 0.0

    # --- requests -----------------------------------------------------------------------------
    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        if msg.get_type() != "FILE_TRANSFER_PROTOCOL" or msg.target_network != 0:
            return []
        self._now = t
        raw = bytes(msg.payload).ljust(PAYLOAD_LEN, b"\0")
        seq, session, opcode, size, _req, _burst, _pad, offset = _HEADER.unpack(raw[:_HEADER.size])
        data = raw[_HEADER.size:_HEADER.size + min(size, DATA_LEN)]
        key = (sender.sysid, sender.compid)
        request = raw[:_HEADER.size] + data      # a retry repeats all of it: seq, opcode, offset, path
        cached = self._last.get((key, session))
        if cached and cached[0] == request:
            return [self._out(cached[1], sender)]
        self._expire(t)
        try:
            payload = self._answer(seq, session, opcode, size, offset, data, sender, key, t)
        except FtpRefused as refused:
            payload = ftp_payload(seq + 1, session, OP_NAK, opcode, bytes([refused.code]), offset)
        if payload is None:          # answered later by ``tick`` (a burst, a CRC)
            self._last.pop((key, session), None)
            return []
        self._last[(key, session)] = (request, payload)
        return [self._out(payload, sender)]

    def _answer(self, seq: int, session: int, opcode: int, size: int, offset: int, data: bytes,
                sender: Sender, key: tuple[int, int], t: float) -> list[int] | None:
        def ack(body: bytes = b"", ofs: int = offset) -> list[int]:
            return ftp_payload(seq + 1, session, OP_ACK, opcode, body, ofs)

        if opcode == OP_TERMINATE:
            self._close(session, key)
            return ack()
        if opcode == OP_RESET:
            for sid in [s for s, sess in self._sessions.items() if sess.owner == key]:
                self._close(sid, key)
            return ack()
        if opcode == OP_LIST:
            return ack(self._listing(_text(data), offset))
        if opcode == OP_OPEN_RO:
            if session in self._sessions:
                raise FtpRefused(ERR_FAIL)         # ArduPilot's answer to a session already open
            if len(self._sessions) >= MAX_SESSIONS:
                raise FtpRefused(ERR_NO_SESSIONS)
            opened = self._open(_text(data), key, t)
            self._sessions[session] = opened
            return ack(struct.pack("<I", opened.size), 0)
        if opcode == OP_READ:
            sess = self._session(session, key, t)
            if offset >= sess.size:
                raise FtpRefused(ERR_EOF)
            return ack(self._read(sess, offset, min(size or DATA_LEN, DATA_LEN)))
        if opcode == OP_BURST_READ:
            sess = self._session(session, key, t)
            if offset >= sess.size:
                raise FtpRefused(ERR_EOF)
            chunk = min(size, DATA_LEN) if size else DATA_LEN
            pacer = Pacer(RADIO_RATE_HZ if self.on_radio(sender) else NETWORK_RATE_HZ)
            self._bursts[(key, session)] = _Burst(sender, session, seq + 1, offset,
                                                  min(sess.size, offset + BURST_BYTES), chunk, pacer)
            return None
        if opcode == OP_CRC32:
            opened = self._open(_text(data), key, t)
            if opened.data is not None:
                return ack(struct.pack("<I", crc32(opened.data)))
            assert opened.file is not None
            self._crcs.append(_Crc(sender, seq, session, opened.file))
            return None
        if opcode in WRITE_OPS:
            raise FtpRefused(ERR_FILE_PROTECTED)
        raise FtpRefused(ERR_UNKNOWN_COMMAND)

    def _session(self, session: int, key: tuple[int, int], t: float) -> _Session:
        sess = self._sessions.get(session)
        if sess is None or sess.owner != key:
            raise FtpRefused(ERR_INVALID_SESSION)
        sess.last_used = t
        return sess

    @staticmethod
    def _read(sess: _Session, offset: int, n: int) -> bytes:
        try:
            return sess.read(offset, n)
        except OSError:
            raise FtpRefused(ERR_FAIL) from None

    def _close(self, session: int, key: tuple[int, int]) -> None:
        sess = self._sessions.get(session)
        if sess is not None and sess.owner == key:
            sess.close()
            del self._sessions[session]
        self._bursts.pop((key, session), None)

    def _expire(self, t: float) -> None:
        for sid, sess in list(self._sessions.items()):
            if t - sess.last_used > SESSION_IDLE_S:
                self._close(sid, sess.owner)

    # --- the file system ---------------------------------------------------------------------------
    def _parts(self, path: str) -> list[str]:
        """The names along ``path``; FileProtected for anything that could climb out of a root."""
        parts = [p for p in path.split("/") if p not in ("", ".")]
        if any(p == ".." or "\\" in p or "\0" in p for p in parts):
            raise FtpRefused(ERR_FILE_PROTECTED)
        return parts

    def _run_folder(self, name: str) -> Path:
        for folder in self.logs.runs():
            if folder.name == name:
                return folder
        raise FtpRefused(ERR_FILE_NOT_FOUND)

    def _open(self, path: str, owner: tuple[int, int], t: float) -> _Session:
        name, _q, query = path.partition("?")
        parts = self._parts(name)
        if parts == PARAM_FILE.split("/"):
            if self.params is None:
                raise FtpRefused(ERR_FILE_NOT_FOUND)
            body = param_pck(self.params, with_defaults="withdefaults=1" in query.split("&"))
            return _Session(owner, len(body), data=body, last_used=t)
        if len(parts) != 3 or parts[0] != LOGS:
            raise FtpRefused(ERR_FILE_NOT_FOUND if parts[:1] == [LOGS] else ERR_FILE_PROTECTED)
        file = self._run_folder(parts[1]) / parts[2]
        if parts[2] == STORE_NAME or file.is_symlink():
            raise FtpRefused(ERR_FILE_PROTECTED)
        try:
            handle = file.open("rb")
            size = file.stat().st_size
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
            raise FtpRefused(ERR_FILE_NOT_FOUND) from None
        except OSError:
            raise FtpRefused(ERR_FAIL) from None
        return _Session(owner, size, file=handle, last_used=t)

    def _entries(self, path: str) -> list[bytes]:
        parts = self._parts(path)
        if not parts:
            return [b"D@PARAM"] + ([b"D" + LOGS.encode()] if self.logs.root is not None else [])
        if parts == ["@PARAM"]:
            if self.params is None:
                raise FtpRefused(ERR_FILE_NOT_FOUND)
            return [f"Fparam.pck\t{len(param_pck(self.params))}".encode()]
        if parts[0] != LOGS or self.logs.root is None:
            raise FtpRefused(ERR_FILE_NOT_FOUND if parts[0] in ("@PARAM", LOGS) else ERR_FILE_PROTECTED)
        if len(parts) == 1:
            return [b"D" + f.name.encode() for f in self.logs.runs()]
        if len(parts) > 2:
            raise FtpRefused(ERR_FILE_NOT_FOUND)
        out = []
        try:
            files = sorted(self._run_folder(parts[1]).iterdir())
        except OSError:
            raise FtpRefused(ERR_FILE_NOT_FOUND) from None
        for f in files:
            try:
                if f.name != STORE_NAME and not f.is_symlink() and f.is_file():
                    out.append(f"F{f.name}\t{f.stat().st_size}".encode("utf-8", "replace"))
            except OSError:
                continue
        return out

    def _listing(self, path: str, offset: int) -> bytes:
        entries = self._entries(path)
        if offset >= len(entries):
            raise FtpRefused(ERR_EOF)
        body = b""
        for entry in entries[offset:]:
            if len(body) + len(entry) + 1 > DATA_LEN:
                break
            body += entry + b"\0"
        return body

    # --- what goes out over time ------------------------------------------------------------------
    def tick(self, t: float) -> list[Out]:
        """Burst packets as each burst's pace allows, CRCs a slice at a time."""
        self._now = t
        if not (self._crcs or self._bursts):
            return []   # no CRC or burst under way: the usual idle tick
        out: list[Out] = []
        for job in list(self._crcs):
            out += self._crc_step(job)
        for key, burst in list(self._bursts.items()):
            for _ in range(burst.pacer.allow(t)):
                out.append(self._out(self._burst_packet(key, burst), burst.sender))
                if key not in self._bursts:
                    break
        return out

    def _burst_packet(self, key: tuple[tuple[int, int], int], burst: _Burst) -> list[int]:
        sess = self._sessions.get(burst.session_id)
        seq, burst.seq = burst.seq, burst.seq + 1
        try:
            if sess is None:
                raise FtpRefused(ERR_INVALID_SESSION)
            sess.last_used = self._now
            data = self._read(sess, burst.offset, min(burst.chunk, burst.end - burst.offset))
            if not data:
                raise FtpRefused(ERR_EOF)
        except FtpRefused as refused:
            del self._bursts[key]
            return ftp_payload(seq, burst.session_id, OP_NAK, OP_BURST_READ, bytes([refused.code]), burst.offset)
        offset = burst.offset
        burst.offset += len(data)
        complete = burst.offset >= burst.end or len(data) < burst.chunk
        if complete:
            del self._bursts[key]
        return ftp_payload(seq, burst.session_id, OP_ACK, OP_BURST_READ, data, offset, burst_complete=complete)

    def _crc_step(self, job: _Crc) -> list[Out]:
        try:
            piece = job.file.read(CRC_BYTES_PER_TICK)
        except OSError:
            piece, job.crc = b"", -1
        if piece:
            job.crc = crc32(piece, job.crc)
            if len(piece) == CRC_BYTES_PER_TICK:
                return []            # more next tick
        job.file.close()
        self._crcs.remove(job)
        if job.crc < 0:
            payload = ftp_payload(job.seq + 1, job.session_id, OP_NAK, OP_CRC32, bytes([ERR_FAIL]))
        else:
            payload = ftp_payload(job.seq + 1, job.session_id, OP_ACK, OP_CRC32, struct.pack("<I", job.crc))
        return [self._out(payload, job.sender)]

    @staticmethod
    def _out(payload: list[int], sender: Sender) -> Out:
        return reply(mav.MAVLink_file_transfer_protocol_message(0, 0, 0, payload), sender)

    def close(self) -> None:
        for sid, sess in list(self._sessions.items()):
            self._close(sid, sess.owner)
        for job in self._crcs:
            job.file.close()
        self._crcs = []


def _text(data: bytes) -> str:
    return data.split(b"\0", 1)[0].decode("utf-8", "replace")
