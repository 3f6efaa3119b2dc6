"""The RCU: radio control, its heartbeat and cmdSteeringRCU on every second S.BUS frame."""

from __future__ import annotations

from marv_autopilot.wire import dbc
from sitl.dbw.base import Unit


class Rcu(Unit):
    """Radio control: heartbeat, and cmdSteeringRCU on every second S.BUS frame while the link is up."""

    name = "RCU"
    loop_s = 0.014   # S.BUS frame period

    def reset(self, t: float) -> None:
        super().reset(t)
        self.link = False
        self.had_frames = False
        self.last_frame_t = -1.0
        self.frame_count = 0
        self.status = 1
        self.errored = False

    def accepts(self, frame_id: int) -> bool:
        return False  # only legacy id 1 passes its filter

    def heartbeat_payload(self) -> bytes:
        return bytes((self.status,))

    def enter_error(self, t: float) -> None:
        self.errored = True

    def loop(self, t: float) -> None:
        if self.link:
            self.had_frames, self.last_frame_t = True, t
            self.frame_count += 1
            if self.frame_count % 2 == 0:
                self.send(t, dbc.CMD_STEERING_RCU, dbc.encode_steering(*self.sim.options.rc_sticks))
        status = 0 if self.errored or (self.had_frames and t - self.last_frame_t > 0.25) else 1
        if t >= self.next_hb - 1e-9 or status != self.status:
            self.status = status
            self.send_heartbeat(t)
        if not self.link:   # only heartbeats now, and the status drop 0.25 s after the last S.BUS frame
            self.sleep_until(min(self.next_hb, self.last_frame_t + 0.25) if self.had_frames and status
                             else self.next_hb)
