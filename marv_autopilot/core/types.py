"""Plain data passed between the rooms: navigation state, actuator commands, DbW status.

Conventions (Fossen/SNAME, as the thesis): NED world frame, psi clockwise from north in rad,
body u forward, v to starboard, r positive turning to starboard. Steering angle positive to
port (handlebar left), which turns the boat to port (negative r).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple


def finite(*values: object) -> bool:
    """Every value a real, finite number: what any input from outside (MAVLink, the bus, a
    file, the sticks) must be before it reaches a law or a state."""
    for x in values:
        if not (isinstance(x, (int, float)) and math.isfinite(x)):
            return False
    return True


class NavSource(enum.IntEnum):
    """Which estimator the published state comes from."""

    NONE = 0
    INS = 1
    EKF = 2


class NavState(NamedTuple):
    """The navigation state the vehicle acts on, in local NED about the reference position.

    Immutable; a NamedTuple rather than a frozen dataclass because the navigator builds one per
    control tick and a frozen dataclass's ``__init__`` sets each of the 15 fields through
    ``object.__setattr__`` (five times the cost)."""

    t: float
    north: float
    east: float
    psi: float
    u: float
    v: float
    r: float
    lat: float
    lon: float
    vel_n: float = 0.0
    vel_e: float = 0.0
    source: NavSource = NavSource.INS
    trusted: bool = True
    pos_sigma_m: float = 0.5
    heading_sigma_rad: float = 0.01

    @property
    def sog(self) -> float:
        return (self.vel_n**2 + self.vel_e**2) ** 0.5


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """What goes to the DbW units: throttle (APS) in percent and steering angle in degrees (+ port)."""

    throttle_pct: float = 0.0
    steering_deg: float = 0.0
    reverse_pct: float = 0.0


ZERO_COMMAND = ActuatorCommand()


class UnitState(enum.IntEnum):
    """DbW unit heartbeat status as on the bus (NC is the receiver's verdict for silence)."""

    ER = 0
    OK = 1
    NC = 2


class CommandSource(enum.IntEnum):
    NONE = 0
    RCU = 1
    ACU = 2
    TESTING = 3


class Severity(enum.IntEnum):
    """MAVLink MAV_SEVERITY: how a STATUSTEXT is shown (WARNING and worse also pop up on the OCU)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


WP_NAV_SCENARIO = 7   # the OCU's startScenario slot of waypoint navigation, the one scenario the ACU runs


class ScenarioState(enum.IntEnum):
    """stateScenario 673 values (the DBC's value table), as the ROS scenario handler used them."""

    WAITING = 0
    EXECUTING = 1
    FAULT = 2
    STOPPED = 3
    FINISHED = 4
    REQ_SENT = 5  # OCU-local; never sent by an ACU

    @classmethod
    def of(cls, want_control: bool, armed: bool, failsafe: bool, finished: bool) -> "ScenarioState":
        """The state the real handler would show: the one mapping, for the vehicle and any stand-in.

        STOPPED whenever the ACU is not driving (every manual period after a run included); FAULT
        while a failsafe is active, also while still waiting for 12 V Auto; FINISHED (still in
        external mode, commanding zero throttle) once the mission ended or a disarm left 12 V Auto
        on; EXECUTING once armed (12 V Auto on, NCU and TCU on the ACU); WAITING until then.
        """
        if not want_control:
            return cls.STOPPED
        if failsafe:
            return cls.FAULT
        if finished:
            return cls.FINISHED
        return cls.EXECUTING if armed else cls.WAITING


@dataclass(frozen=True, slots=True)
class PduPower:
    """What the PDU measures (log1PDU): the current of each 12 V branch it feeds, and its own temperature.
    It measures no voltage. ``t`` is when the frame came (the bridge's clock)."""

    t: float
    acu_ma: float
    db_int_ma: float
    db_ext_ma: float
    db_int_auto_ma: float
    db_ext_auto_ma: float
    temperature_c: float

    @property
    def total_ma(self) -> float:
        return self.acu_ma + self.db_int_ma + self.db_ext_ma + self.db_int_auto_ma + self.db_ext_auto_ma


@dataclass(slots=True)
class DbwStatus:
    """What the CAN bridge knows about the drive-by-wire system at one instant."""

    auto_12v: bool = False
    units: dict[str, UnitState] = field(
        default_factory=lambda: {n: UnitState.NC for n in ("RCU", "PDU", "TCU", "NCU", "UCU", "OCU")}
    )
    sources: dict[str, CommandSource] = field(default_factory=dict)
    bus_ok: bool = True
    steering_measured_deg: float | None = None
    pdu_power: PduPower | None = None   # the last log1PDU while they keep coming (the boat's PDU sends none)
    start_requested: int | None = None  # OCU startScenario id, consumed by the vehicle
    reset_requested: bool = False
