"""Vehicle modes with ArduPilot Rover numbering, one small class each."""

from marv_autopilot.core.modes.acro import Acro
from marv_autopilot.core.modes.auto import Auto
from marv_autopilot.core.modes.base import IDLE, Brake, Demand, Direct, Idle, Mode, ModeNumber, Steer
from marv_autopilot.core.modes.circle import Circle
from marv_autopilot.core.modes.follow import Follow
from marv_autopilot.core.modes.guided import Guided
from marv_autopilot.core.modes.hold import Hold
from marv_autopilot.core.modes.initialising import Initialising
from marv_autopilot.core.modes.loiter import Loiter
from marv_autopilot.core.modes.manual import Manual
from marv_autopilot.core.modes.rtl import Rtl
from marv_autopilot.core.modes.simple import Simple
from marv_autopilot.core.modes.smart_rtl import SmartRtl
from marv_autopilot.core.modes.station import StationKeeper
from marv_autopilot.core.modes.steering import Steering


def make_modes() -> dict[ModeNumber, Mode]:
    """One instance of each mode, by custom_mode number."""
    return {m.number: m for m in (Manual(), Acro(), Steering(), Hold(), Loiter(), Follow(), Simple(), Circle(),
                                  Auto(), Rtl(), SmartRtl(), Guided(), Initialising())}


__all__ = ["IDLE", "Acro", "Auto", "Brake", "Circle", "Demand", "Direct", "Follow", "Guided", "Hold", "Idle", "Initialising",
           "Loiter", "Manual", "Mode", "ModeNumber", "Rtl", "Simple", "SmartRtl", "StationKeeper", "Steer", "Steering",
           "make_modes"]
