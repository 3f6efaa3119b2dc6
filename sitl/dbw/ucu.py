"""The UCU: the buzzer, CAN-silent on the boat, playing the ACU's and the OCU's patterns."""

from __future__ import annotations

import math

from marv_autopilot.wire import dbc
from sitl.dbw.base import Unit


class Ucu(Unit):
    """Buzzer: plays 705 (ACU) and 711 (OCU) patterns; an OCU FAULT tone overrides a playing one."""

    name = "UCU"
    loop_s = 0.010
    rx_size = 16
    DURATION_S = {1: 0.15, 2: 1.0, 3: 0.45, 4: 4.0}

    def reset(self, t: float) -> None:
        super().reset(t)
        self.played: list[tuple[float, int, str]] = []
        self.busy_until = -1.0
        self.errored = False

    def accepts(self, frame_id: int) -> bool:
        return frame_id >> 5 == 22

    def heartbeat_payload(self) -> bytes:
        return bytes((0 if self.errored else 1, 0))

    def enter_error(self, t: float) -> None:
        self.errored = True

    def loop(self, t: float) -> None:
        if self.rx:   # mostly empty: a buzzer request is rare
            for _, fid, data in list(self.rx):
                if len(data) < 1 or data[0] not in self.DURATION_S:
                    continue
                source = "OCU" if fid == dbc.BUZZER_OCU else "ACU"
                if t < self.busy_until and not (source == "OCU" and data[0] == 2):
                    continue
                self.played.append((t, data[0], source))
                self.busy_until = t + self.DURATION_S[data[0]]
            self.rx.clear()
        if self.sim.options.ucu_transmits:
            if t >= self.next_hb - 1e-9:
                self.send_heartbeat(t)
            self.sleep_until(self.next_hb)
        else:
            self.sleep_until(math.inf)   # until a buzzer request
