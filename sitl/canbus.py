"""The simulator's CAN bus: a python-can back end for buses that meet in one process.

The SITL puts the simulated DbW units on one bus and the autopilot's bridge on another, on the
same channel, and the bridge sees nothing but ``can.BusABC``. python-can's ``virtual`` interface
would do, and gives the same messages (a test holds the two equal), but it deep-copies every
message for every receiver (about 20 us), which at the lockstep SITL's thousands of frames per
wall second would be most of its budget. This back end follows python-can's rule for
one: it implements ``send`` and ``_recv_internal`` and leaves ``recv``, filtering and the rest to
``BusABC``. Each receiver gets its own message, built once by the constructor, in a deque of its
own; no lock is taken unless a reader is blocked waiting.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import can


class _Inbox:
    """One bus's received frames, and the condition a reader blocked in ``recv`` waits on. The
    channel holds inboxes rather than buses, so a bus nobody shut down can still be collected
    (``BusABC.__del__`` shuts it down and its inbox leaves the channel).

    Appending to a deque needs no lock; the condition is taken only when a reader waits (it says
    so under the condition, before it looks at the frames, so no frame can slip past it).
    """

    __slots__ = ("frames", "arrived", "waiting", "open")

    def __init__(self) -> None:
        self.frames: deque[can.Message] = deque()
        self.arrived = threading.Condition()
        self.waiting = False
        self.open = True

    def put(self, msg: can.Message) -> None:
        self.frames.append(msg)
        if self.waiting:
            with self.arrived:
                self.arrived.notify()

    def wait(self, timeout: float | None) -> None:
        """Until a frame is here, the bus is closed or ``timeout`` has passed."""
        with self.arrived:
            self.waiting = True
            try:
                self.arrived.wait_for(lambda: self.frames or not self.open, timeout)
            finally:
                self.waiting = False


# channel name -> the inboxes of the buses open on it; replaced (never changed in place) under
# the lock, so a sender iterates over a tuple no other thread can alter
_channels: dict[str, tuple[_Inbox, ...]] = {}
_channels_lock = threading.Lock()


class SimBus(can.BusABC):
    """A bus on a named in-process channel; every other bus on the channel receives what it sends.

    ``receive_own_messages`` and ``preserve_timestamps`` mean what they mean on python-can's
    ``virtual`` bus: a bus hears itself only when asked to, and a received message carries the
    sender's timestamp only when asked to (otherwise the time it was sent).
    """

    def __init__(self, channel: str = "marv-sitl", receive_own_messages: bool = False,
                 preserve_timestamps: bool = False, **kwargs: Any) -> None:
        self.channel_id = channel
        self.channel_info = f"MARV SITL bus {channel!r}"
        self.receive_own_messages = receive_own_messages
        self.preserve_timestamps = preserve_timestamps
        self._inbox = _Inbox()
        with _channels_lock:
            _channels[channel] = _channels.get(channel, ()) + (self._inbox,)
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a copy of ``msg`` to every other bus on the channel; never blocks."""
        own = self._inbox
        if not own.open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        for inbox in _channels.get(self.channel_id, ()):
            if inbox is own and not self.receive_own_messages:
                continue
            # positional, in Message's documented order: keywords cost twice as much per frame;
            # the receiver's own bytearray, which Message keeps as it is
            inbox.put(can.Message(timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                                  msg.is_error_frame, self.channel_id, msg.dlc, bytearray(msg.data), msg.is_fd,
                                  inbox is not own, msg.bitrate_switch, msg.error_state_indicator))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """The oldest frame waiting, if any; ``BusABC.recv`` applies the filters. One reader per
        bus, as on python-can's other back ends (``can.ThreadSafeBus`` is for more)."""
        inbox = self._inbox
        if inbox.open and not inbox.frames and timeout != 0:
            inbox.wait(timeout)
        if not inbox.open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        return (inbox.frames.popleft() if inbox.frames else None), False

    def shutdown(self) -> None:
        """Leave the channel; a reader waiting in ``recv`` is woken and told the bus is closed."""
        inbox = self._inbox
        if inbox.open:
            with _channels_lock:
                rest = tuple(other for other in _channels.get(self.channel_id, ()) if other is not inbox)
                if rest:
                    _channels[self.channel_id] = rest
                else:
                    _channels.pop(self.channel_id, None)
            with inbox.arrived:
                inbox.open = False
                inbox.arrived.notify_all()
        super().shutdown()
