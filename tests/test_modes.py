"""Mode classes: ArduPilot Rover numbering and flags, and the loiter behaviour a jet ski needs."""

import math

import pytest

from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.modes import Idle, LoiterBehaviour, ModeNumber, Steer, make_modes
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import DbwStatus, NavState
from marv_autopilot.core.vehicle import Vehicle

MANUAL, HOLD, LOITER, AUTO, RTL, GUIDED, INITIALISING = (
    ModeNumber.MANUAL, ModeNumber.HOLD, ModeNumber.LOITER, ModeNumber.AUTO, ModeNumber.RTL, ModeNumber.GUIDED,
    ModeNumber.INITIALISING)

FRAME = LocalFrame(57.7, 11.65)


def test_mode_numbers_and_names_are_ardupilot_rovers():
    modes = make_modes()
    assert {n: m.name for n, m in modes.items()} == {0: "MANUAL", 4: "HOLD", 5: "LOITER", 10: "AUTO", 11: "RTL",
                                                     15: "GUIDED", 16: "INITIALISING"}


@pytest.mark.parametrize("number, needs_position, arming, selectable", [
    (MANUAL, False, True, True), (HOLD, False, True, True), (LOITER, True, True, True), (AUTO, True, True, True),
    (RTL, True, False, True), (GUIDED, True, True, True), (INITIALISING, False, False, False)])
def test_mode_flags_follow_the_mode_table(number, needs_position, arming, selectable):
    mode = make_modes()[number]
    assert mode.requires_position is needs_position
    assert mode.allows_arming is arming
    assert mode.user_selectable is selectable


def vehicle_at(n: float, e: float, psi: float = 0.0) -> Vehicle:
    v = Vehicle(ParamStore(), THESIS_MODEL, home=(57.7, 11.65, 0.0))
    lat, lon = FRAME.to_geodetic(n, e)
    v.step(0.0, NavState(0.0, n, e, psi, 0.0, 0.0, 0.0, lat, lon), DbwStatus())
    return v


def test_loiter_drifts_inside_the_radius():
    v = vehicle_at(5.0, 5.0)
    assert isinstance(LoiterBehaviour().update(v, 0.0, (0.0, 0.0), 20.0, 3.0), Idle)


def test_loiter_re_approaches_at_loiter_speed_from_outside_and_stops_well_inside():
    behaviour = LoiterBehaviour()
    v = vehicle_at(30.0, 0.0, psi=math.pi)
    demand = behaviour.update(v, 0.0, (0.0, 0.0), 20.0, 3.0)
    assert isinstance(demand, Steer) and demand.speed_ref == pytest.approx(3.0)
    assert abs(math.remainder(demand.heading_ref - math.pi, 2 * math.pi)) < 1e-6   # due south
    v = vehicle_at(15.0, 0.0, psi=math.pi)           # back inside the radius: keeps approaching
    assert isinstance(behaviour.update(v, 1.0, (0.0, 0.0), 20.0, 3.0), Steer)
    v = vehicle_at(5.0, 0.0, psi=math.pi)            # within a third of it: drift
    assert isinstance(behaviour.update(v, 2.0, (0.0, 0.0), 20.0, 3.0), Idle)
    v = vehicle_at(15.0, 0.0, psi=math.pi)           # drifting out again but not yet outside
    assert isinstance(behaviour.update(v, 3.0, (0.0, 0.0), 20.0, 3.0), Idle)


def test_hold_and_manual_demand_nothing():
    v = vehicle_at(0.0, 0.0)
    for number in (HOLD, MANUAL, INITIALISING):
        assert isinstance(make_modes()[number].update(v, 0.0), Idle)


def test_rtl_without_home_refuses():
    v = Vehicle(ParamStore(), THESIS_MODEL)
    assert make_modes()[RTL].enter(v, 0.0) == "no home position"
