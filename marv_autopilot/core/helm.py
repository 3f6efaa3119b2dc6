"""The helm: a mode's demand turned into the one actuator command that leaves the vehicle.

Apart from the mode machine as ArduPilot keeps AR_AttitudeControl and AP_MotorsUGV apart from its
modes: a ``Steer`` runs the speed and heading regulators (engaged bumplessly from the last command
when steering starts), a ``Direct`` or a ``Brake`` is passed on, anything else, or a demand the
vehicle may not act on, is zero throttle; every command leaves through ``limits.Limiter``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from marv_autopilot.core.control import Autopilot
from marv_autopilot.core.geo import wrap_pi
from marv_autopilot.core.limits import Limiter
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.modes import Brake, Demand, Direct, Steer
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ZERO_COMMAND, ActuatorCommand, NavState


class Helmed(NamedTuple):
    """This tick's command and, while steering, the references the regulators tracked (one per
    tick, read once: a NamedTuple as ``NavState`` is)."""

    command: ActuatorCommand
    speed_ref: float = 0.0        # m/s, after the Limiter's speed limit
    heading_ref: float = 0.0      # rad
    speed_tracked: float = 0.0    # m/s, the surge regulator's (rate-limited) reference


class Helm:
    """The regulators and the Limiter, and whether the regulators are running."""

    def __init__(self, params: ParamStore, model: VesselModel) -> None:
        self.autopilot = Autopilot(params, model)
        self.limiter = Limiter(params)
        self._engaged = False                       # regulators running
        self._last: ActuatorCommand = ZERO_COMMAND  # what the helm last commanded, to engage from

    def command(self, demand: Demand, nav: NavState | None, allowed: bool, dt: float) -> Helmed:
        """The command for ``demand``; ``allowed`` False (disarmed, or a failsafe's zero throttle): none."""
        if allowed and isinstance(demand, Steer):
            speed_ref = self.limiter.speed_ref(demand.speed_ref)
            heading_ref = wrap_pi(demand.heading_ref) if math.isfinite(demand.heading_ref) else nav.psi
            if not self._engaged:
                self.autopilot.engage(nav, self._last)
                self._engaged = True
            command = self.limiter.apply(self.autopilot.update(speed_ref, heading_ref, nav), dt)
            self.autopilot.applied(command)
            out = Helmed(command, speed_ref, heading_ref, self.autopilot.surge.reference)
        else:
            self._engaged = False
            if allowed and isinstance(demand, Direct):
                wanted = demand.command
            elif allowed and isinstance(demand, Brake):
                wanted = ActuatorCommand(0.0, 0.0, demand.reverse_pct)
            else:
                wanted = ZERO_COMMAND
            out = Helmed(self.limiter.apply(wanted, dt))
        self._last = out.command
        return out
