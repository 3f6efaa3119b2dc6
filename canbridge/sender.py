"""A small real-time thread that keeps cmdSteeringACU (33) on the bus between control ticks.

The PDU, NCU and TCU latch ERROR after 300 ms without a command from the latched source, so a
slow control tick (a parameter save, a mission upload, the GIL held by a burst of work) must
not open a gap. The thread sends the latest payload it was handed at the command rate; a payload
older than ``stale_s`` is replaced by zeros (throttle off, nozzle centred) rather than repeated
blindly; it stops only when told (``update(..., active=False)`` or ``stop()``), which on the boat
leads the PDU to its 300 ms timeout on purpose.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import can

from marv_autopilot.wire import dbc

ZERO_PAYLOAD = dbc.encode_steering(0.0, 0.0, 0.0)


class CommandSender:
    """Send the latest 33 payload at ``rate_hz`` from a daemon thread."""

    def __init__(self, bus: can.BusABC, stale_s: float = 0.2,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        if not 0 < stale_s < 0.3:
            raise ValueError("stale_s must be between 0 and the units' 300 ms timeout")
        self.bus = bus
        self.stale_s = stale_s
        self._monotonic = monotonic
        self._lock = threading.Lock()
        self._payload = ZERO_PAYLOAD
        self._rate_hz = 0.0
        self._active = False
        self._stamp = -1e9
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent = 0
        self.stale_sends = 0
        self.send_errors = 0

    def update(self, payload: bytes, rate_hz: float, active: bool) -> None:
        """Hand over the latest command (already encoded) and whether to keep sending it."""
        if active and (len(payload) != 6 or rate_hz <= 0):
            raise ValueError("an active sender needs a 6-byte payload and a positive rate")
        with self._lock:
            was_active = self._active
            self._payload, self._rate_hz, self._active = payload, rate_hz, active
            self._stamp = self._monotonic()
        if active and not was_active:
            self._wake.set()  # send the first frame now rather than at the next idle poll

    def start(self) -> "CommandSender":
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="cmdSteeringACU", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 1.0) -> None:
        """Stop sending (the PDU times out 300 ms later if it had latched the ACU)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def __enter__(self) -> "CommandSender":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        due = self._monotonic()
        while not self._stop.is_set():
            with self._lock:
                payload, rate, active, stamp = self._payload, self._rate_hz, self._active, self._stamp
            now = self._monotonic()
            if active:
                if now - stamp > self.stale_s:
                    payload = ZERO_PAYLOAD
                    self.stale_sends += 1
                try:
                    self.bus.send(can.Message(arbitration_id=dbc.CMD_STEERING_ACU, data=payload,
                                              is_extended_id=False), timeout=0)
                    self.sent += 1
                except (can.CanError, OSError):
                    self.send_errors += 1
                due += 1.0 / rate
                if due < now:
                    due = now + 1.0 / rate  # fell behind: no burst of catch-up frames
                wait_s = due - self._monotonic()
            else:
                due, wait_s = now, 0.05
            self._wake.wait(max(0.0, wait_s))
            self._wake.clear()
