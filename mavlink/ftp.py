"""MAVFTP answered at once with NAK so QGC and MAVProxy fall back to PARAM_* without waiting.

Both first try to read ``@PARAM/param.pck`` over FILE_TRANSFER_PROTOCOL; silence costs 5-18 s
per connect. This vehicle serves no files: open → FileNotFound, terminate/reset → ACK, the rest
→ UnknownCommand. A repeated request (same seq) gets the same reply again.
"""

from __future__ import annotations

import struct
from typing import Any

from mavlink.core import Out, Sender, reply
from mavlink.dialect import mav

OP_TERMINATE, OP_RESET, OP_OPEN_RO = 1, 2, 4
OP_ACK, OP_NAK = 128, 129
ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 7, 10
_HEADER = struct.Struct("<HBBBBBBI")   # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
PAYLOAD_LEN = 251


def ftp_payload(seq: int, session: int, opcode: int, req_opcode: int, data: bytes = b"", offset: int = 0) -> list[int]:
    """A FILE_TRANSFER_PROTOCOL payload as the 251-int list pymavlink wants."""
    raw = _HEADER.pack(seq & 0xFFFF, session, opcode, len(data), req_opcode, 0, 0, offset) + data
    return list(raw.ljust(PAYLOAD_LEN, b"\0"))


def parse_ftp(payload: Any) -> tuple[int, int, int, int]:
    """seq, session, opcode, offset of a request payload."""
    raw = bytes(payload)[:_HEADER.size].ljust(_HEADER.size, b"\0")
    seq, session, opcode, _size, _req, _burst, _pad, offset = _HEADER.unpack(raw)
    return seq, session, opcode, offset


class FtpService:
    def __init__(self) -> None:
        self._last: dict[tuple[int, int], tuple[int, Any]] = {}   # requester -> (seq, reply payload)

    def handle(self, msg: Any, sender: Sender, t: float) -> list[Out]:
        if msg.get_type() != "FILE_TRANSFER_PROTOCOL" or msg.target_network != 0:
            return []
        seq, session, opcode, _offset = parse_ftp(msg.payload)
        key = (sender.sysid, sender.compid)
        cached = self._last.get(key)
        if cached and cached[0] == seq:
            payload = cached[1]
        else:
            if opcode in (OP_TERMINATE, OP_RESET):
                payload = ftp_payload(seq + 1, session, OP_ACK, opcode)
            elif opcode == OP_OPEN_RO:
                payload = ftp_payload(seq + 1, session, OP_NAK, opcode, bytes([ERR_FILE_NOT_FOUND]))
            else:
                payload = ftp_payload(seq + 1, session, OP_NAK, opcode, bytes([ERR_UNKNOWN_COMMAND]))
            self._last[key] = (seq, payload)
        return [reply(mav.MAVLink_file_transfer_protocol_message(0, 0, 0, payload), sender)]

    def tick(self, t: float) -> list[Out]:
        return []
