"""Surge and heading control together, kept in step with the parameters and the model.

Turns (speed_ref, heading_ref) and the navigation state into throttle and steering. Gains come
from the model by LQR (MARV_CTRL_GAINS=0) or are the ones the boat flew (=1). A parameter
change only marks the synthesis stale; it is redone at the next step and handed over
bumplessly, so a PARAM_SET over MAVLink never kicks the actuators. So does a new thrust scale
(``set_thrust_scale``, from ``adaptation``): the surge LQR and the feed-forward (MARV_U_FF) are
synthesised from the model with its jet thrust so scaled. The heading design is not: it uses
the thrust that holds the design speed, which is the drag there, whatever the jet's strength.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Callable, Sequence

import numpy as np

from marv_autopilot.core.control.regulators import HeadingRegulator, SurgeRegulator
from marv_autopilot.core.control.synthesis import (BOAT_HEADING_GAINS, BOAT_SURGE_GAINS, heading_gains,
                                              holding_throttle, surge_gains)
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, NavState

# parameters whose change calls for a new synthesis or new filters
CONTROL_PARAMS = frozenset({
    "MARV_LOOP_HZ", "MARV_CTRL_GAINS", "MARV_LQR_QU1", "MARV_LQR_QU2", "MARV_LQR_RU", "MARV_LQR_QH1",
    "MARV_LQR_QH2", "MARV_LQR_QH3", "MARV_LQR_RH", "MARV_U_SS", "MARV_GAIN_SCHED", "MARV_KAW_U",
    "MARV_KAW_H", "MARV_U_REF_W", "MARV_U_REF_Z", "MARV_U_RATE", "MARV_H_REF_W", "MARV_H_REF_Z",
    "MARV_H_RATE", "MARV_YAW_LPF", "MARV_U_FF",
})
SCHEDULE_SPEEDS = np.arange(2.0, 15.0, 1.0)  # m/s grid of the gain schedule
FF_SPEEDS = np.linspace(0.0, 20.0, 81)       # m/s grid of the feed-forward table (MARV_SPEED_MAX <= 20)


class Table:
    """y(x) linear between the rows of a table made once, the end values beyond its ends (numpy's
    ``interp`` rule), read in plain floats: a table is read at every control step, one value at a time."""

    def __init__(self, xs: Sequence[float], ys: Sequence[float]) -> None:
        self.xs, self.ys = [float(x) for x in xs], [float(y) for y in ys]

    def __call__(self, x: float) -> float:
        xs, ys = self.xs, self.ys
        if x <= xs[0]:
            return ys[0]
        if x >= xs[-1]:
            return ys[-1]
        j = min(bisect_right(xs, x), len(xs) - 1) - 1   # xs[j] <= x < xs[j + 1]
        return (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]) * (x - xs[j]) + ys[j]


class Autopilot:
    """Both regulators; ``update`` once per tick while the autopilot steers, ``applied`` after limits."""

    def __init__(self, params: ParamStore, model: VesselModel) -> None:
        self.params = params
        self.model = model
        self.resyntheses = 0
        self.thrust_scale = 1.0     # x the model's jet thrust, for the surge design
        self._control = params.view(CONTROL_PARAMS)
        self._build()

    # --- synthesis ---------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return 1.0 / self.params["MARV_LOOP_HZ"]

    @property
    def _stale(self) -> bool:
        return self._control.version != self._built_at or self.thrust_scale != self._built_scale

    def set_thrust_scale(self, scale: float) -> None:
        """Design the surge control for a jet ``scale`` x the model's, from the next step on."""
        self.thrust_scale = float(scale)

    def _weights(self) -> tuple[tuple[float, float], float, tuple[float, float, float], float]:
        p = self.params
        return ((p["MARV_LQR_QU1"], p["MARV_LQR_QU2"]), p["MARV_LQR_RU"],
                (p["MARV_LQR_QH1"], p["MARV_LQR_QH2"], p["MARV_LQR_QH3"]), p["MARV_LQR_RH"])

    def _synthesise(self) -> tuple[tuple[float, float], tuple[float, float, float]]:
        if self.params.get_int("MARV_CTRL_GAINS") == 1:
            self.schedule = None
            return BOAT_SURGE_GAINS, BOAT_HEADING_GAINS
        qu, ru, qh, rh = self._weights()
        surge = surge_gains(self._surge_model, qu, ru, self.dt)
        u_ss = self.params["MARV_U_SS"]
        heading = heading_gains(self.model, qh, rh, self.dt, u_ss=u_ss)
        if self.params.get_int("MARV_GAIN_SCHED") == 1:
            gains = [heading_gains(self.model, qh, rh, self.dt, u_ss=float(u)) for u in SCHEDULE_SPEEDS]
            self.schedule = [Table(SCHEDULE_SPEEDS, column) for column in zip(*gains)]
        else:
            self.schedule = None
        return surge, heading

    def _feedforward(self) -> Callable[[float], float] | None:
        """The throttle holding each speed, interpolated in a table made once; with the LQR's gains
        and MARV_U_FF = 1 only (the boat's gains, MARV_CTRL_GAINS = 1, flew without one)."""
        if self.params.get_int("MARV_U_FF") != 1 or self.params.get_int("MARV_CTRL_GAINS") != 0:
            return None
        return Table(FF_SPEEDS, [holding_throttle(self._surge_model, float(u)) for u in FF_SPEEDS])

    def _build(self) -> None:
        self._built_at = self._control.version   # a change of CONTROL_PARAMS since: synthesise again
        self._built_scale = self.thrust_scale
        self._surge_model = self.model if self.thrust_scale == 1.0 else self.model.thrust_scaled(self.thrust_scale)
        p = self.params
        surge, heading = self._synthesise()
        self.surge_gains, self.heading_gains = surge, heading
        self.surge = SurgeRegulator(surge, p["MARV_KAW_U"], self.dt, p["MARV_U_REF_W"], p["MARV_U_REF_Z"],
                                    p["MARV_U_RATE"], feedforward=self._feedforward())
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
        return tuple(gain(u) for gain in self.schedule)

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
