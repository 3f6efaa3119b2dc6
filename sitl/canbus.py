"""The simulator's CAN bus: a python-can back end for buses that meet in one process.

The SITL puts the simulated DbW units on one bus and the autopilot's bridge on another, on the
same channel, and the bridge sees nothing but ``can.BusABC``. python-can's ``virtual`` interface
would do, and gives the same messages (a test holds the two equal), but it deep-copies every
message for every receiver (about 20 us), which at the lockstep SITL's tens of thousands of
frames per wall second would be most of its budget. This back end follows python-can's rule for
one: it implements ``send`` and ``_recv_internal`` and leaves ``recv``, filtering and the rest to
``BusABC``. Each receiver gets its own message, built once by the constructor, in a deque of its
own; a poll that finds the deque empty takes no lock.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import can

# channel name -> the buses open on it; replaced (never changed in place) under the lock, so a
# sender iterates over a tuple no other thread can alter
_channels: dict[str, tuple["SimBus", ...]] = {}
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
        self._frames: deque[can.Message] = deque()
        self._arrived = threading.Condition()
        self._open = True
        with _channels_lock:
            _channels[channel] = _channels.get(channel, ()) + (self,)
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a copy of ``msg`` to every other bus on the channel; never blocks."""
        self._check_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        data = bytes(msg.data)
        for bus in _channels.get(self.channel_id, ()):
            if bus is self and not self.receive_own_messages:
                continue
            # positional, in Message's documented order: keywords cost twice as much per frame
            bus._arrive(can.Message(timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                                    msg.is_error_frame, self.channel_id, msg.dlc, data, msg.is_fd,
                                    bus is not self, msg.bitrate_switch, msg.error_state_indicator))

    def _arrive(self, msg: can.Message) -> None:
        with self._arrived:
            self._frames.append(msg)
            self._arrived.notify()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._check_open()
        frames = self._frames
        if not frames and timeout != 0:
            with self._arrived:
                self._arrived.wait_for(lambda: frames or not self._open, timeout)
            self._check_open()
        try:
            return frames.popleft(), False   # BusABC.recv applies the filters
        except IndexError:
            return None, False

    def _check_open(self) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")

    def shutdown(self) -> None:
        """Leave the channel; a reader waiting in ``recv`` is woken and told the bus is closed."""
        if self._open:
            with _channels_lock:
                rest = tuple(bus for bus in _channels.get(self.channel_id, ()) if bus is not self)
                if rest:
                    _channels[self.channel_id] = rest
                else:
                    _channels.pop(self.channel_id, None)
            with self._arrived:
                self._open = False
                self._arrived.notify_all()
        super().shutdown()
