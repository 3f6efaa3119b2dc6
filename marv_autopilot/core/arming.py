"""Pre-arm checks, each a named function returning the reasons it fails ("PreArm: ...").

After ArduPilot's AP_Arming: every check looks at one concern and says why in the words the GCS
shows; the vehicle runs them all for ``prearm_failures()`` (STATUSTEXT, SYS_STATUS PREARM_CHECK)
and before arming unless ARMING_CHECK is 0. Pure: the checks read an ``ArmingState`` snapshot.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Mapping

from scipy.optimize import brentq

from marv_autopilot.core.fence import Fence
from marv_autopilot.core.guidance.base import Point
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.types import CommandSource, DbwStatus, UnitState

CONTROL_UNITS = ("NCU", "TCU")
SPEED_PARAMS = ("CRUISE_SPEED", "WP_SPEED", "RTL_SPEED", "LOIT_SPEED")
U_SEARCH_MAX = 60.0   # m/s: far above any jet ski, the bracket for the thrust/drag balance


@dataclass(frozen=True, slots=True)
class ArmingState:
    """What the checks look at, taken from the vehicle at one instant."""

    position_ok: bool
    dbw: DbwStatus
    auto_selected: bool
    mission_loaded: bool
    params: Mapping[str, float]
    model: VesselModel
    fence: Fence
    position: Point | None


@lru_cache(maxsize=32)
def steady_state_speed(model: VesselModel, throttle_pct: float) -> float:
    """Surge speed (m/s) where jet thrust at ``throttle_pct`` balances the hull drag."""
    def surplus(u: float) -> float:
        return model.thrust(throttle_pct, u) - model.surge_drag(u)

    if surplus(0.0) <= 0.0:
        return 0.0
    if surplus(U_SEARCH_MAX) > 0.0:
        return U_SEARCH_MAX
    return float(brentq(surplus, 0.0, U_SEARCH_MAX, xtol=1e-3))


def dbw_problems(dbw: DbwStatus) -> list[str]:
    """Each DbW condition that forbids control: any unit in ER, NCU or TCU silent (NC), the bus down."""
    problems = []
    for name, state in sorted(dbw.units.items()):
        if state == UnitState.ER or (state == UnitState.NC and name in CONTROL_UNITS):
            problems.append(f"{name} {state.name}")
    if not dbw.bus_ok:
        problems.append("CAN bus down")
    return problems


def check_navigation(s: ArmingState) -> list[str]:
    return [] if s.position_ok else ["PreArm: navigation state not trusted"]


def check_dbw_units(s: ArmingState) -> list[str]:
    return [f"PreArm: DbW {p}" for p in dbw_problems(s.dbw)]


def check_command_source(s: ArmingState) -> list[str]:
    """Another source (RCU, testing) latched in NCU or TCU would ignore the ACU's commands."""
    out = []
    for name in CONTROL_UNITS:
        source = s.dbw.sources.get(name, CommandSource.NONE)
        if source not in (CommandSource.NONE, CommandSource.ACU):
            out.append(f"PreArm: {name} commanded by {source.name}")
    return out


def check_mission(s: ArmingState) -> list[str]:
    return ["PreArm: no valid mission for AUTO"] if s.auto_selected and not s.mission_loaded else []


def check_parameters(s: ArmingState) -> list[str]:
    """Speeds the boat cannot reach at MARV_THR_MAX would leave the surge loop saturated for good."""
    p = s.params
    reachable = steady_state_speed(s.model, float(p["MARV_THR_MAX"]))
    limit = min(reachable, p["MARV_SPEED_MAX"])
    out = []
    for name in SPEED_PARAMS:
        if p[name] > limit:
            out.append(f"PreArm: {name} {p[name]:g} > {limit:.1f} m/s max")
    if p["MARV_U_MIN"] > p["CRUISE_SPEED"] > 0:
        out.append(f"PreArm: MARV_U_MIN {p['MARV_U_MIN']:g} > CRUISE_SPEED")
    return out


def check_fence(s: ArmingState) -> list[str]:
    if not s.params["FENCE_ENABLE"]:
        return []
    if s.fence.empty:
        return ["PreArm: fence enabled but none loaded"]
    if s.position is None or not s.position_ok:
        return ["PreArm: fence enabled, no position"]
    breach = s.fence.breach(s.position, s.params["FENCE_MARGIN"])
    return [f"PreArm: fence: {breach}"] if breach else []


CHECKS: tuple[Callable[[ArmingState], list[str]], ...] = (
    check_navigation, check_dbw_units, check_command_source, check_mission, check_parameters, check_fence)


def prearm_failures(s: ArmingState) -> list[str]:
    """Every failing check's reasons, in CHECKS order."""
    return [reason for check in CHECKS for reason in check(s)]
