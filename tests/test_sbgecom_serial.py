"""The serial edge: a real pseudo-terminal stands in for the Ellipse's RS-232 port."""

from __future__ import annotations

import os
import time

from marv_autopilot.app.sbg_serial import SbgSerialReader
from marv_autopilot.wire import sbgecom as sbg

NAV = bytes.fromhex("FF5A0800480040420F00000020400000A0BF0000803DCDCC4C3DCDCC4C3DCDCCCC3D9757AEB7CDDC4C40FB5DD89AAD4C2740"
                    "0000000000002940000019420000003F0000003F0000803FF42D0008AC3233")
UTC = bytes.fromhex("FF5A0200150040420F00A700E507060F0C1E2D0065CD1D4C55FC0C3AD833")


def poll_until(reader: SbgSerialReader, n: int, timeout: float = 2.0) -> list:
    logs: list = []
    deadline = time.monotonic() + timeout
    while len(logs) < n and time.monotonic() < deadline:
        logs += reader.poll()
        time.sleep(0.005)
    return logs


def test_frames_written_to_the_port_in_pieces_come_out_as_logs():
    master, slave = os.openpty()
    reader = SbgSerialReader.open(os.ttyname(slave))
    try:
        assert reader.poll() == []  # nothing there: returns at once, never blocks
        stream = b"\x00\x13garbage" + NAV + UTC
        os.write(master, stream[:20])
        os.write(master, stream[20:])
        logs = poll_until(reader, 2)
        assert [type(x) for x in logs] == [sbg.EkfNav, sbg.UtcTime]
        assert reader.parser.dropped_bytes == 9 and reader.bytes_read == len(stream)
    finally:
        reader.close()
        os.close(master)
        os.close(slave)


def test_the_info_request_goes_out_as_the_reference_frame():
    master, slave = os.openpty()
    reader = SbgSerialReader.open(os.ttyname(slave))
    try:
        reader.request_info()
        time.sleep(0.05)
        assert os.read(master, 64) == bytes.fromhex("FF5A0410000079F733")
    finally:
        reader.close()
        os.close(master)
        os.close(slave)
