"""MAVFTP stub: every request answered at once so clients fall back to PARAM_* immediately."""

from __future__ import annotations

import pytest

from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.ftp import ERR_FILE_NOT_FOUND, ERR_UNKNOWN_COMMAND, OP_ACK, OP_NAK, FtpService, ftp_payload, parse_ftp

GCS = Sender(255, 190)
pytestmark = pytest.mark.timeout(10)


def request(seq: int, opcode: int, data: bytes = b"", session: int = 0):
    return mav.MAVLink_file_transfer_protocol_message(0, 1, 1, ftp_payload(seq, session, opcode, 0, data))


def answer(service, msg):
    out = service.handle(msg, GCS, 0.0)
    assert len(out) == 1 and out[0].to == GCS
    m = out[0].msg
    assert (m.target_system, m.target_component) == (255, 190)
    payload = bytes(m.payload)
    return payload, parse_ftp(m.payload)


def test_opening_the_parameter_file_is_answered_file_not_found():
    payload, (seq, session, opcode, _off) = answer(FtpService(), request(7, 4, b"@PARAM/param.pck?withdefaults=1", 3))
    assert (seq, session, opcode) == (8, 3, OP_NAK)
    assert payload[4] == 1 and payload[5] == 4 and payload[12] == ERR_FILE_NOT_FOUND


@pytest.mark.parametrize("opcode", [1, 2])
def test_terminate_and_reset_are_acknowledged(opcode):
    payload, (seq, _s, op, _o) = answer(FtpService(), request(1, opcode))
    assert op == OP_ACK and payload[4] == 0 and payload[5] == opcode and seq == 2


@pytest.mark.parametrize("opcode", [3, 5, 6, 7, 8, 250])
def test_anything_else_is_unknown_command(opcode):
    payload, (_seq, _s, op, _o) = answer(FtpService(), request(10, opcode))
    assert op == OP_NAK and payload[12] == ERR_UNKNOWN_COMMAND


def test_a_repeated_request_gets_the_same_reply():
    service = FtpService()
    first, _ = answer(service, request(65535, 4, b"x"))
    again, _ = answer(service, request(65535, 4, b"x"))
    assert first == again and parse_ftp(list(first))[0] == 0   # seq wraps


def test_requests_for_another_network_are_ignored():
    msg = mav.MAVLink_file_transfer_protocol_message(3, 1, 1, ftp_payload(0, 0, 4, 0))
    assert FtpService().handle(msg, GCS, 0.0) == []
