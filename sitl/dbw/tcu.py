"""The TCU: throttle, APS/RPS outputs to the WaveRunner while RUNNING and log2TCU every 50 ms."""

from __future__ import annotations

from marv_autopilot.wire import dbc
from sitl.dbw.base import DriveUnit

TCU_CALIBRATION = 1.03


class Tcu(DriveUnit):
    """Throttle: APS/RPS outputs (x1.03 calibration) while RUNNING, minimum outputs otherwise."""

    name = "TCU"
    loop_s = 0.010

    def reset(self, t: float) -> None:
        super().reset(t)
        self.next_log = t
        self._log_cache: dict[int, bytes] = {}

    @property
    def aps_pct(self) -> float:
        """APS the WaveRunner sees, in % of the 658..4165 mV span."""
        if not self.running:
            return 0.0
        return min(self.command[0] * TCU_CALIBRATION, 100.0)

    @property
    def rps_pct(self) -> float:
        if not self.running:
            return 0.0
        return min(self.command[1] * TCU_CALIBRATION, 100.0)

    def logs_due(self) -> float:
        return self.next_log

    def transmit_logs(self, t: float) -> None:
        if t < self.next_log - 1e-9:
            return
        self.next_log = t + 0.05
        status = int(not self.running)
        if status not in self._log_cache:
            # Handles at rest: APS 658 mV, RPS 689 mV, switch 595 mV (logged OPEN).
            self._log_cache[status] = dbc.encode(dbc.LOG2_TCU, {
                "log2TCU_ApsRawIn": 658, "log2TCU_RpsRawIn": 688, "log2TCU_FcRawIn": 594, "log2TCU_ApsIn": 0,
                "log2TCU_RpsIn": 0, "log2TCU_FcIn": 1, "log2TCU_Status": status})
        self.send(t, dbc.LOG2_TCU, self._log_cache[status])
