"""Opening the DbW bus through python-can, the only way this project touches CAN.

``socketcan`` on the boat, ``virtual`` in tests, anything python-can supports otherwise; the
SITL opens its own back end (``sitl.canbus``) and hands it in. The bridge knows ``can.BusABC``
and nothing more. Traffic can be logged with python-can's own writers (the format follows the file
extension: ``.log`` candump, ``.asc`` Vector ASC, ``.blf`` Vector BLF).
"""

from __future__ import annotations

import time
from typing import Callable

import can

LOG_EXTENSIONS = (".log", ".asc", ".blf")


class CanBusError(RuntimeError):
    """The bus cannot be opened (or logged); the message says why, so ``marv run`` can refuse."""


class LoggedBus(can.BusABC):
    """A bus that writes every frame sent and received to a python-can log writer.

    A wrapper rather than a Notifier because the bridge reads with ``recv(timeout=0)`` in its
    own loop, and a Notifier would start a second reader on the same bus. A write error (a full
    disk) stops the logging, never the bus: it is kept in ``error`` and reported once through
    ``on_error``.
    """

    def __init__(self, bus: can.BusABC, writer: can.Listener, path: str = "") -> None:
        self._bus = bus
        self._writer = writer
        self.path = path
        self.error: str | None = None
        self.on_error: Callable[[str], None] | None = None
        self.channel_info = f"logged {bus.channel_info}"
        super().__init__(channel=getattr(bus, "channel", None))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._bus.send(msg, timeout)
        msg.is_rx = False
        if not msg.timestamp:
            msg.timestamp = time.time()   # log writers keep times relative to the first frame
        self._log(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self._bus.recv(timeout)
        if msg is not None:
            self._log(msg)
        return msg, False

    def _log(self, msg: can.Message) -> None:
        """BLF stores the channel as a 16-bit number and reads one out of the channel's name
        (a virtual channel named ``sitl-140231`` would overflow it): log the bus as channel 1."""
        if isinstance(self._writer, can.BLFWriter):
            msg = can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                              is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                              is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=msg.data,
                              is_rx=msg.is_rx, channel=None, check=False)
        if self.error is not None:
            return
        try:
            self._writer.on_message_received(msg)
        except OSError as exc:
            self._failed(exc, "; logging stopped")

    def _failed(self, exc: OSError, what_next: str = "") -> None:
        if self.error is None:
            self.error = f"CAN log {self.path}: {exc.strerror or exc}{what_next}"
            if self.on_error is not None:
                self.on_error(self.error)

    def shutdown(self) -> None:
        try:
            self._writer.stop()
        except OSError as exc:     # the last flush onto a full disk
            self._failed(exc)
        finally:
            self._bus.shutdown()
            super().shutdown()


def open_bus(interface: str, channel: str, bitrate: int | None = None, log_path: str | None = None,
             **options) -> can.BusABC:
    """The bus, or CanBusError with the reason (missing interface, channel down, bad log path).

    ``options`` go to python-can unchanged (for example ``preserve_timestamps`` on ``virtual``).
    """
    if log_path is not None and not str(log_path).lower().endswith(LOG_EXTENSIONS):
        raise CanBusError(f"CAN log {log_path!r}: use one of {', '.join(LOG_EXTENSIONS)}")
    kwargs = dict(options)
    if bitrate is not None:
        if bitrate <= 0:
            raise CanBusError(f"CAN bitrate {bitrate} must be positive")
        kwargs["bitrate"] = bitrate
    try:
        bus = can.Bus(interface=interface, channel=channel, **kwargs)
    except Exception as exc:  # python-can raises CanInitializationError, ValueError, ImportError, OSError
        raise CanBusError(f"cannot open CAN bus {interface}:{channel}: {exc}") from None
    return logged(bus, log_path)


def logged(bus: can.BusABC, log_path: str | None) -> can.BusABC:
    """``bus`` itself, or with every frame logged to ``log_path`` (a bus the caller opened, such
    as the SITL's); CanBusError, with ``bus`` shut down, when the log cannot be written."""
    if log_path is None:
        return bus
    if not str(log_path).lower().endswith(LOG_EXTENSIONS):
        bus.shutdown()
        raise CanBusError(f"CAN log {log_path!r}: use one of {', '.join(LOG_EXTENSIONS)}")
    try:
        writer = can.Logger(str(log_path))
    except Exception as exc:
        bus.shutdown()
        raise CanBusError(f"cannot open CAN log {log_path!r}: {exc}") from None
    return LoggedBus(bus, writer, str(log_path))
