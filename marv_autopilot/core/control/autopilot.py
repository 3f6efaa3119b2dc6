"""Surge and heading control together, kept in step with the parameters and the model.

Turns (speed_ref, heading_ref) and the navigation state into throttle and steering. Gains come
from the model by LQR (MARV_CTRL_GAINS=0) or are the ones the boat flew (=1). A parameter
change only marks the synthesis stale; it is redone at the next step and handed over
bumplessly, so a PARAM_SET over MAVLink never kicks the actuators.
"""

from __future__ import annotations

import math

import numpy as np

from marv_autopilot.core.control.regulators import HeadingRegulator, SurgeRegulator
from marv_autopilot.core.control.synthesis import (BOAT_HEADING_GAINS, BOAT_SURGE_GAINS, heading_gains,
                                              surge_gains)
from marv_autopilot.core.limits import clamp
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, NavState

# parameters whose change calls for a new synthesis or new filters
CONTROL_PARAMS = frozenset({
    "MARV_LOOP_HZ", "MARV_CTRL_GAINS", "MARV_LQR_QU1", "MARV_LQR_QU2", "MARV_LQR_RU", "MARV_LQR_QH1",
    "MARV_LQR_QH2", "MARV_LQR_QH3", "MARV_LQR_RH", "MARV_U_SS", "MARV_GAIN_SCHED", "MARV_KAW_U",
    "MARV_KAW_H", "MARV_U_REF_W", "MARV_U_REF_Z", "MARV_U_RATE", "MARV_H_REF_W", "MARV_H_REF_Z",
    "MARV_H_RATE", "MARV_YAW_LPF",
})
SCHEDULE_SPEEDS = np.arange(2.0, 15.0, 1.0)  # m/s grid of the gain schedule


class Autopilot:
    """Both regulators; ``update`` once per tick while the autopilot steers, ``applied`` after limits."""

    def __init__(self, params: ParamStore, model: VesselModel) -> None:
        self.params = params
        self.model = model
        self.resyntheses = 0
        self._control = params.view(CONTROL_PARAMS)
        self._build()

    # --- synthesis ---------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return 1.0 / self.params["MARV_LOOP_HZ"]

    @property
    def _stale(self) -> bool:
        return self._control.version != self._built_at

    def _weights(self) -> tuple[tuple[float, float], float, tuple[float, float, float], float]:
        p = self.params
        return ((p["MARV_LQR_QU1"], p["MARV_LQR_QU2"]), p["MARV_LQR_RU"],
                (p["MARV_LQR_QH1"], p["MARV_LQR_QH2"], p["MARV_LQR_QH3"]), p["MARV_LQR_RH"])

    def _synthesise(self) -> tuple[tuple[float, float], tuple[float, float, float]]:
        if self.params.get_int("MARV_CTRL_GAINS") == 1:
            self.schedule = None
            return BOAT_SURGE_GAINS, BOAT_HEADING_GAINS
        qu, ru, qh, rh = self._weights()
        surge = surge_gains(self.model, qu, ru, self.dt)
        u_ss = self.params["MARV_U_SS"]
        heading = heading_gains(self.model, qh, rh, self.dt, u_ss=u_ss)
        if self.params.get_int("MARV_GAIN_SCHED") == 1:
            self.schedule = np.array([heading_gains(self.model, qh, rh, self.dt, u_ss=float(u))
                                      for u in SCHEDULE_SPEEDS])
        else:
            self.schedule = None
        return surge, heading

    def _build(self) -> None:
        self._built_at = self._control.version   # a change of CONTROL_PARAMS since: synthesise again
        p = self.params
        surge, heading = self._synthesise()
        self.surge_gains, self.heading_gains = surge, heading
        self.surge = SurgeRegulator(surge, p["MARV_KAW_U"], self.dt, p["MARV_U_REF_W"], p["MARV_U_REF_Z"],
                                    p["MARV_U_RATE"])
        self.heading = HeadingRegulator(heading, p["MARV_KAW_H"], self.dt, p["MARV_H_REF_W"], p["MARV_H_REF_Z"],
                                        math.radians(p["MARV_H_RATE"]), p["MARV_YAW_LPF"],
                                        rate_feedforward=p.get_int("MARV_CTRL_GAINS") == 0)

    def _rebuild_bumpless(self) -> None:
        """New gains and filters, carrying the shaped references and the outputs across."""
        old_s, old_h = self.surge, self.heading
        self._build()
        self.resyntheses += 1
        self.surge.take_over(old_s)
        self.heading.take_over(old_h)

    def _scheduled_heading_gains(self, u: float) -> tuple[float, float, float]:
        assert self.schedule is not None
        uc = float(clamp(u, SCHEDULE_SPEEDS[0], SCHEDULE_SPEEDS[-1]))
        return tuple(float(np.interp(uc, SCHEDULE_SPEEDS, self.schedule[:, i])) for i in range(3))

    # --- running -----------------------------------------------------------------------
    def engage(self, nav: NavState, command: ActuatorCommand) -> None:
        """Start steering from the current state and the command now on the actuators."""
        if self._stale:
            self._build()
        self.surge.reset(nav.u, command.throttle_pct)
        self.heading.reset(nav.psi, nav.r, command.steering_deg)

    def update(self, speed_ref: float, heading_ref: float, nav: NavState) -> ActuatorCommand:
        """Throttle and steering for the references, before ``limits``."""
        if self._stale:
            self._rebuild_bumpless()
        if self.schedule is not None:
            self.heading.set_gains(self._scheduled_heading_gains(nav.u))
        throttle = self.surge.update(speed_ref, nav.u)
        steering = self.heading.update(heading_ref, nav.psi, nav.r)
        return ActuatorCommand(throttle_pct=throttle, steering_deg=steering)

    def applied(self, command: ActuatorCommand) -> None:
        """The command after ``limits``: the anti-windup acts on the difference."""
        self.surge.applied(command.throttle_pct)
        self.heading.applied(command.steering_deg)
