"""The one MAVLink dialect the vehicle speaks.

``all`` is ``ardupilotmega`` plus ``common``/``development`` (AVAILABLE_MODES, CURRENT_MODE);
every message shared with ``ardupilotmega`` has the same CRC, so MAVProxy and QGC decode us.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import all as mav

MAV_RESULT_CODES: dict[str, int] = {
    "ACCEPTED": 0, "TEMPORARILY_REJECTED": 1, "DENIED": 2, "UNSUPPORTED": 3, "FAILED": 4,
    "IN_PROGRESS": 5, "CANCELLED": 6, "COMMAND_LONG_ONLY": 7, "COMMAND_INT_ONLY": 8,
    "UNSUPPORTED_MAV_FRAME": 9, "NOT_IN_CONTROL": 10,
}

__all__ = ["mav", "MAV_RESULT_CODES"]
