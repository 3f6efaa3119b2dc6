"""Vehicle modes with ArduPilot Rover numbering, one small class each."""

from marv_autopilot.core.modes.auto import Auto
from marv_autopilot.core.modes.base import IDLE, Demand, Idle, LoiterBehaviour, Mode, ModeNumber, Steer
from marv_autopilot.core.modes.guided import Guided
from marv_autopilot.core.modes.hold import Hold
from marv_autopilot.core.modes.initialising import Initialising
from marv_autopilot.core.modes.loiter import Loiter
from marv_autopilot.core.modes.manual import Manual
from marv_autopilot.core.modes.rtl import Rtl


def make_modes() -> dict[ModeNumber, Mode]:
    """One instance of each mode, by custom_mode number."""
    return {m.number: m for m in (Manual(), Hold(), Loiter(), Auto(), Rtl(), Guided(), Initialising())}


__all__ = ["IDLE", "Auto", "Demand", "Guided", "Hold", "Idle", "Initialising", "Loiter", "LoiterBehaviour",
           "Manual", "Mode", "ModeNumber", "Rtl", "Steer", "make_modes"]
