"""The NCU: nozzle control, the stepper's motor configuration at every 12 V Auto rise (configNCU
641 honoured, unlike the boat's firmware), target from cmdSteering 33/34, log1NCU every 2nd loop."""

from __future__ import annotations

from typing import TYPE_CHECKING

from marv_autopilot.wire import dbc
from sitl.actuators import SteeringActuator
from sitl.dbw.base import DriveUnit

if TYPE_CHECKING:
    from sitl.dbw.simulation import DbwSimulation


class Ncu(DriveUnit):
    """Nozzle control: motor configuration at 12 V Auto rise, target from 33/34, log1NCU every 2nd loop."""

    name = "NCU"
    loop_s = 0.017
    logs_every_pass = True   # log1NCU on every second pass

    def __init__(self, sim: "DbwSimulation") -> None:
        self.actuator = SteeringActuator()
        super().__init__(sim)

    def reset(self, t: float) -> None:
        super().reset(t)
        self.target_deg = 0.0
        self.loop_count = 0
        self.motor_config = {"MAX_CURRENT": 255, "FULLSTEP_RESOLUTION": 200, "MAX_ACCELERATION": 25000}
        self.requested_config = dict(self.motor_config)
        self.configurations = 0

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 1 or (frame_id == dbc.CONFIG_NCU and self.sim.options.ncu_honours_config)

    def loop(self, t: float) -> None:
        for _, fid, data in self.rx:   # read in place: DriveUnit.loop drains the ring
            if fid == dbc.CONFIG_NCU and len(data) >= 5 and data[0] <= 2:
                key = ("MAX_CURRENT", "FULLSTEP_RESOLUTION", "MAX_ACCELERATION")[data[0]]
                self.requested_config[key] = int.from_bytes(data[1:5], "big")
        super().loop(t)

    def start(self, t: float) -> bool:
        """Motor configuration at 12 V Auto rise; the simulated driver always answers."""
        self.motor_config = dict(self.requested_config)
        self.actuator.configure(fullstep_resolution=max(self.motor_config["FULLSTEP_RESOLUTION"], 1),
                                max_acceleration=max(self.motor_config["MAX_ACCELERATION"], 1))
        self.configurations += 1
        self.target_deg = 0.0
        return True

    @property
    def motor_moves(self) -> bool:
        """The stepper is powered by 12 V Auto and driven only while RUNNING with some current."""
        return self.running and self.sim.line_on and self.motor_config["MAX_CURRENT"] > 0

    def transmit_logs(self, t: float) -> None:
        if self.running:
            self.target_deg = self.command[2]
        self.loop_count += 1
        if self.loop_count % 2 == 0:
            self.send(t, dbc.LOG1_NCU, dbc.encode_log1ncu(self.actuator.measured_deg, self.target_deg))
