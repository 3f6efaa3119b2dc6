"""Opening the DbW bus through python-can, the only way this project touches CAN.

``virtual`` in tests and the SITL, ``socketcan`` on the boat, anything python-can supports
otherwise. Traffic can be logged with python-can's own writers (the format follows the file
extension: ``.log`` candump, ``.asc`` Vector ASC, ``.blf`` Vector BLF).
"""

from __future__ import annotations

import queue
import time
from typing import Callable

import can
from can.interfaces.virtual import VirtualBus

LOG_EXTENSIONS = (".log", ".asc", ".blf")

# A receiver's copy of a frame is built by setting these slots on a bare Message, at half the
# cost of Message.__init__; only while they are all the slots python-can's Message has.
_MESSAGE_SLOTS = frozenset(("__weakref__", "arbitration_id", "bitrate_switch", "channel", "data", "dlc",
                            "error_state_indicator", "is_error_frame", "is_extended_id", "is_fd",
                            "is_remote_frame", "is_rx", "timestamp"))
_BARE_MESSAGES = frozenset(can.Message.__slots__) == _MESSAGE_SLOTS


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


def standard_frame(timestamp: float, frame_id: int, data: bytes) -> can.Message:
    """A data frame with an 11-bit id, as every DbW frame is.

    Positional arguments (python-can's documented order) because the SITL builds a few hundred
    of these per simulated second and keyword passing costs twice as much.
    """
    return can.Message(timestamp, frame_id, False, False, False, None, None, data)


def frame_sender(bus: can.BusABC) -> Callable[[float, int, bytes], None]:
    """``put(timestamp, frame_id, data)``: a standard data frame onto ``bus`` without waiting
    (``send(..., timeout=0)``); on a ``LightVirtualBus`` without building the sender's message."""
    if isinstance(bus, LightVirtualBus):
        return bus.send_standard

    def put(timestamp: float, frame_id: int, data: bytes) -> None:
        bus.send(standard_frame(timestamp, frame_id, data), timeout=0)

    return put


def frame_drainer(bus: can.BusABC) -> Callable[[], list[can.Message]]:
    """``drain()``: every message waiting on ``bus`` (``recv(timeout=0)`` until nothing is left)."""
    if isinstance(bus, LightVirtualBus):
        return bus.drain
    return lambda: list(iter(lambda: bus.recv(timeout=0), None))


class LightVirtualBus(VirtualBus):
    """python-can's virtual bus with a cheaper copy per receiver and a cheaper poll.

    ``VirtualBus.send`` deep-copies the message for every receiver (about 20 us), which at the
    lockstep SITL's ~25 000 frames per wall second is most of its budget; a plain constructor
    copy gives each receiver the same independent message for a tenth of that. Same channels,
    so it talks to ordinary ``virtual`` buses too.

    The bridge and the simulated units poll with ``recv(timeout=0)`` every tick, mostly finding
    nothing; through ``BusABC.recv`` and ``Queue.get`` that costs a lock, a condition and an
    ``Empty`` exception each time. With no filters set and an unbounded queue (the defaults, so
    no sender can be waiting for room) the poll takes the frame straight from the queue under its
    lock instead, and ``send`` appends to an unbounded receiver's queue the same way (waking a
    reader only if one is waiting). Anything else takes python-can's own path. An empty queue
    is seen without taking its lock (a frame appended meanwhile is read at the next poll, as if
    it had come a moment later), and python-can's ``_check_if_open`` runs only on a closed bus.
    """

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        self._deliver(msg.timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                      msg.is_error_frame, msg.dlc, bytes(msg.data), msg.is_fd, msg.bitrate_switch,
                      msg.error_state_indicator, timeout)

    def send_standard(self, timestamp: float, frame_id: int, data: bytes) -> None:
        """``send(standard_frame(timestamp, frame_id, data), timeout=0)`` without building the
        sender's message first: the receivers get the very same copies. The simulated DbW units
        and the bridge send ~250 frames a simulated second this way."""
        if not self._open:
            self._check_if_open()
        data = bytes(data)   # no copy for bytes; each receiver's message must own its bytearray
        self._deliver(timestamp, frame_id, False, False, False, len(data), data, False, False, False, 0)

    def drain(self) -> list[can.Message]:
        """Every message waiting, oldest first, as repeated ``recv(timeout=0)`` would give them
        (python-can's own path when filters or a bounded queue are set)."""
        rx = self.queue
        if self._filters is not None or rx.maxsize > 0:
            return list(iter(lambda: self.recv(timeout=0), None))
        if not self._open:
            self._check_if_open()
        if not rx.queue:
            return []
        with rx.mutex:
            got = list(rx.queue)
            rx.queue.clear()
            return got

    def _deliver(self, timestamp: float, frame_id: int, is_extended_id: bool, is_remote_frame: bool,
                 is_error_frame: bool, dlc: int, data: bytes, is_fd: bool, bitrate_switch: bool,
                 error_state_indicator: bool, timeout: float | None) -> None:
        if not self.preserve_timestamps:
            timestamp = time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            if _BARE_MESSAGES:   # what Message.__init__ sets (check=False, dlc given)
                copy = object.__new__(can.Message)
                copy.timestamp = timestamp
                copy.arbitration_id = frame_id
                copy.is_extended_id = is_extended_id
                copy.is_remote_frame = is_remote_frame
                copy.is_error_frame = is_error_frame
                copy.channel = self.channel_id
                copy.is_fd = is_fd
                copy.is_rx = bus_queue is not self.queue
                copy.bitrate_switch = bitrate_switch
                copy.error_state_indicator = error_state_indicator
                copy.data = bytearray() if is_remote_frame else bytearray(data)
                copy.dlc = dlc
            else:   # positional, in Message's documented order
                copy = can.Message(timestamp, frame_id, is_extended_id, is_remote_frame, is_error_frame,
                                   self.channel_id, dlc, data, is_fd, bus_queue is not self.queue,
                                   bitrate_switch, error_state_indicator)
            if bus_queue.maxsize > 0:
                try:
                    bus_queue.put(copy, block=True, timeout=timeout)
                except queue.Full:
                    all_sent = False
            else:   # Queue.put without its bounded-queue machinery: unbounded never blocks
                with bus_queue.mutex:
                    bus_queue.queue.append(copy)
                    bus_queue.unfinished_tasks += 1
                    if bus_queue.not_empty._waiters:   # read under the mutex that waiters register under
                        bus_queue.not_empty.notify()
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        rx = self.queue
        if timeout != 0 or self._filters is not None or rx.maxsize > 0:
            return super().recv(timeout)
        if not self._open:
            self._check_if_open()
        if not rx.queue:
            return None
        with rx.mutex:
            return rx.queue.popleft() if rx.queue else None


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
        if interface == "virtual":
            bus = LightVirtualBus(channel=channel, **kwargs)
        else:
            bus = can.Bus(interface=interface, channel=channel, **kwargs)
    except Exception as exc:  # python-can raises CanInitializationError, ValueError, ImportError, OSError
        raise CanBusError(f"cannot open CAN bus {interface}:{channel}: {exc}") from None
    if log_path is None:
        return bus
    try:
        writer = can.Logger(str(log_path))
    except Exception as exc:
        bus.shutdown()
        raise CanBusError(f"cannot open CAN log {log_path!r}: {exc}") from None
    return LoggedBus(bus, writer, str(log_path))
