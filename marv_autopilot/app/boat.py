"""The boat's scheduler: a real-time control loop around the autopilot stack.

The control tick runs at ``MARV_LOOP_HZ`` off the real-time clock; cmdSteeringACU is kept on
the bus by the bridge's own sender thread, so a slow tick (a parameter save, a mission upload)
never opens a gap the PDU would punish.
"""

from __future__ import annotations

from pathlib import Path

import can

from canbridge.sender import CommandSender
from marv_autopilot import PRODUCT_NAME, __version__
from marv_autopilot.app.clock import RealTimeClock
from marv_autopilot.app.stack import AutopilotStack
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import Severity
from marv_autopilot.files.modelfile import describe_identity, load_model, model_identity
from marv_autopilot.files.storage import CheckedFile

DEFAULT_MAVLINK = ["udpout:127.0.0.1:14550", "udpin:0.0.0.0:14540"]


class BoatError(RuntimeError):
    """The boat app cannot start; the message says why."""


class BoatApp:
    def __init__(self, bus: can.BusABC, ref: tuple[float, float], ins_port: str | None, ins_baud: int = 460800,
                 mavlink: list[str] | None = None, state_dir: Path | None = None,
                 model_file: str | None = None, ins_stream=None, log_dir: Path | None = None,
                 signing_key: bytes | None = None) -> None:
        from marv_autopilot.app.sbg_serial import SbgSerialReader

        self.bus = bus
        self.state_dir = state_dir
        params = ParamStore(CheckedFile(state_dir / "params.json") if state_dir else None)
        try:
            model = load_model(model_file) if model_file else THESIS_MODEL
            self.model_identity = model_identity(model_file)
        except (OSError, ValueError) as exc:
            raise BoatError(f"--model: {exc}") from None
        self.ins = None
        try:
            if ins_stream is not None:
                self.ins = SbgSerialReader(ins_stream)
            elif ins_port:
                self.ins = SbgSerialReader.open(ins_port, ins_baud)
        except Exception as exc:  # pyserial raises SerialException (an OSError) or ValueError
            raise BoatError(f"cannot open the INS on {ins_port}: {exc}") from None
        self.sender = CommandSender(bus).start()
        try:
            self.stack = AutopilotStack(params, model, ref, bus, DEFAULT_MAVLINK if mavlink is None else mavlink,
                                        state_dir, sender=self.sender, log_dir=log_dir, signing_key=signing_key)
        except (OSError, ValueError) as exc:
            self.sender.stop()
            raise BoatError(f"--mavlink: {exc}") from None
        for warning in self.stack.load_missions({}):
            self.stack.vehicle.report(warning, severity=Severity.WARNING)
        self.clock = RealTimeClock(1.0)
        self.period = 1.0 / params["MARV_LOOP_HZ"]
        self.ticks = 0

    def describe(self) -> str:
        ins = "no INS" if self.ins is None else "INS on serial"
        return f"{PRODUCT_NAME} {__version__} on {self.bus.channel_info}, {ins}; {describe_identity(self.model_identity)}"

    def run(self, duration: float | None = None) -> None:
        clock, stack = self.clock, self.stack
        t_next = clock.now()
        while (duration is None or clock.now() < duration) and not stack.reboot_requested:
            t = clock.now()
            if self.ins is not None:
                stack.feed_logs(self.ins.poll(), t)
            stack.control(t)
            stack.log_signals(t)
            stack.communicate(t)
            self.ticks += 1
            t_next += self.period
            if t_next < clock.now():          # overran: skip ahead rather than burst
                t_next = clock.now()
            clock.wait_until(t_next)

    def close(self) -> None:
        self.sender.stop()
        self.stack.close()
        if self.ins is not None:
            self.ins.close()
        self.bus.shutdown()
