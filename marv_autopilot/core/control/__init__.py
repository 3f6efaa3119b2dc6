"""Control: LQR synthesis from the vessel model, the surge and heading regulators, prefilters."""

from marv_autopilot.core.control.autopilot import Autopilot
from marv_autopilot.core.control.synthesis import (BOAT_HEADING_GAINS, BOAT_SURGE_GAINS, heading_gains,
                                              heading_plant, surge_gains, surge_plant)

__all__ = ["Autopilot", "BOAT_HEADING_GAINS", "BOAT_SURGE_GAINS", "heading_gains", "heading_plant",
           "surge_gains", "surge_plant"]
