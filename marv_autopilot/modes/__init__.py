"""Vehicle modes with ArduPilot Rover numbering, one small class each."""

from marv_autopilot.modes.auto import Auto
from marv_autopilot.modes.base import IDLE, Demand, Idle, LoiterBehaviour, Mode, Steer
from marv_autopilot.modes.guided import Guided
from marv_autopilot.modes.hold import Hold
from marv_autopilot.modes.initialising import Initialising
from marv_autopilot.modes.loiter import Loiter
from marv_autopilot.modes.manual import Manual
from marv_autopilot.modes.rtl import Rtl

MANUAL, HOLD, LOITER, AUTO, RTL, GUIDED, INITIALISING = 0, 4, 5, 10, 11, 15, 16


def make_modes() -> dict[int, Mode]:
    """One instance of each mode, by custom_mode number."""
    return {m.number: m for m in (Manual(), Hold(), Loiter(), Auto(), Rtl(), Guided(), Initialising())}


__all__ = ["AUTO", "GUIDED", "HOLD", "IDLE", "INITIALISING", "LOITER", "MANUAL", "RTL", "Auto", "Demand",
           "Guided", "Hold", "Idle", "Initialising", "Loiter", "LoiterBehaviour", "Manual", "Mode", "Rtl",
           "Steer", "make_modes"]
