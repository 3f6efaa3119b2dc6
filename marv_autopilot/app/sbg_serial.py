"""The INS at the edge: bytes from the Ellipse's serial port (or any byte stream) into the parser.

On the boat the Ellipse sits on RS-232 at 460800 baud 8N1 without flow control behind a
USB-serial adapter (``/dev/ttyUSB2``). Reads never block: ``poll`` takes what has arrived, so the
scheduler's tick rate, not the INS, sets the loop's pace.
"""

from __future__ import annotations

from typing import Protocol

from marv_autopilot.wire.sbgecom import CLASS_CMD_0, SbgParser, UnknownFrame, encode_frame

BAUDRATE = 460800
CMD_INFO = 4
READ_CHUNK = 4096


class ByteStream(Protocol):
    def read(self, size: int) -> bytes: ...
    def write(self, data: bytes) -> int | None: ...


class SbgSerialReader:
    """Reads sbgECom frames from ``stream``; ``poll()`` returns the logs that completed."""

    def __init__(self, stream: ByteStream, parser: SbgParser | None = None) -> None:
        self.stream = stream
        self.parser = parser or SbgParser()
        self.bytes_read = 0

    @classmethod
    def open(cls, port: str, baudrate: int = BAUDRATE) -> "SbgSerialReader":
        """Open the serial port raw, non-blocking, no flow control (the ROS driver's settings)."""
        import serial

        ser = serial.Serial(port, baudrate=baudrate, bytesize=8, parity="N", stopbits=1, timeout=0,
                            xonxoff=False, rtscts=False, dsrdtr=False)
        return cls(ser)

    def poll(self) -> list:
        """Everything parsed from the bytes available now (empty if none)."""
        logs = []
        while True:
            data = self.stream.read(READ_CHUNK)
            if not data:
                return logs
            self.bytes_read += len(data)
            logs += self.parser.feed(data)
            if len(data) < READ_CHUNK:
                return logs

    def request_info(self) -> None:
        """Ask for the device INFO (what the ROS driver sends once at start); the answer arrives as
        an :class:`UnknownFrame` of class 0x10 id 4."""
        self.stream.write(encode_frame(CLASS_CMD_0, CMD_INFO, b""))

    def close(self) -> None:
        close = getattr(self.stream, "close", None)
        if close:
            close()


__all__ = ["BAUDRATE", "SbgSerialReader", "UnknownFrame"]
