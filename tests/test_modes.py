"""Mode classes: ArduPilot Rover numbering and flags, and the station keeping a jet ski needs."""

import math

import pytest

from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.modes import Brake, Idle, ModeNumber, StationKeeper, Steer, make_modes
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import DbwStatus, NavState
from marv_autopilot.core.vehicle import Vehicle

MANUAL, HOLD, LOITER, AUTO, RTL, GUIDED, INITIALISING = (
    ModeNumber.MANUAL, ModeNumber.HOLD, ModeNumber.LOITER, ModeNumber.AUTO, ModeNumber.RTL, ModeNumber.GUIDED,
    ModeNumber.INITIALISING)

FRAME = LocalFrame(57.7, 11.65)


def test_mode_numbers_and_names_are_ardupilot_rovers():
    modes = make_modes()
    assert {n: m.name for n, m in modes.items()} == {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER",
                                                     6: "FOLLOW", 7: "SIMPLE", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL",
                                                     15: "GUIDED", 16: "INITIALISING"}


@pytest.mark.parametrize("number, needs_position, arming, selectable", [
    (MANUAL, False, True, True), (HOLD, False, True, True), (LOITER, True, True, True), (AUTO, True, True, True),
    (RTL, True, False, True), (ModeNumber.SMART_RTL, True, False, True), (GUIDED, True, True, True),
    (INITIALISING, False, False, False),
    (ModeNumber.ACRO, True, True, True), (ModeNumber.STEERING, True, True, True), (ModeNumber.SIMPLE, True, True, True),
    (ModeNumber.CIRCLE, True, True, True), (ModeNumber.FOLLOW, True, True, True)])
def test_mode_flags_follow_the_mode_table(number, needs_position, arming, selectable):
    mode = make_modes()[number]
    assert mode.requires_position is needs_position
    assert mode.allows_arming is arming
    assert mode.user_selectable is selectable


def vehicle_at(n: float, e: float, psi: float = 0.0, u: float = 0.0, params: ParamStore | None = None) -> Vehicle:
    v = Vehicle(params or ParamStore(), THESIS_MODEL, home=(57.7, 11.65, 0.0))
    lat, lon = FRAME.to_geodetic(n, e)
    v.step(0.0, NavState(0.0, n, e, psi, u, 0.0, 0.0, lat, lon), DbwStatus())
    return v


def test_station_keeping_drifts_inside_the_radius():
    v = vehicle_at(5.0, 5.0)
    assert isinstance(StationKeeper().update(v, 0.0, (0.0, 0.0), 20.0), Idle)


def test_station_keeping_sails_back_bow_first_from_outside_and_drifts_again_well_inside():
    keeper = StationKeeper()
    v = vehicle_at(30.0, 0.0, psi=math.pi)
    demand = keeper.update(v, 0.0, (0.0, 0.0), 20.0)
    assert isinstance(demand, Steer) and demand.speed_ref == pytest.approx(3.0)   # LOIT_SPEED caps the law
    assert abs(math.remainder(demand.heading_ref - math.pi, 2 * math.pi)) < 1e-6   # due south, bow to the point
    v = vehicle_at(15.0, 0.0, psi=math.pi)           # back inside the radius: keeps returning
    assert isinstance(keeper.update(v, 1.0, (0.0, 0.0), 20.0), Steer)
    v = vehicle_at(5.0, 0.0, psi=math.pi)            # within a third of it: drift
    assert isinstance(keeper.update(v, 2.0, (0.0, 0.0), 20.0), Idle)
    v = vehicle_at(15.0, 0.0, psi=math.pi)           # drifting out again but not yet outside
    assert isinstance(keeper.update(v, 3.0, (0.0, 0.0), 20.0), Idle)


def test_station_keeping_slows_down_near_the_drift_circle_but_keeps_steerage():
    keeper = StationKeeper()
    keeper.update(vehicle_at(30.0, 0.0, psi=math.pi), 0.0, (0.0, 0.0), 20.0)
    demand = keeper.update(vehicle_at(8.0, 0.0, psi=math.pi), 1.0, (0.0, 0.0), 20.0)
    # LOIT_SPEED_GAIN 0.5 x (8 - 20/3) m is 0.67 m/s: raised to the 1 m/s a jet needs to steer
    assert isinstance(demand, Steer) and demand.speed_ref == pytest.approx(StationKeeper.STEERAGE)


def test_a_boat_running_into_the_circle_brakes_with_the_bucket_until_it_has_stopped():
    keeper = StationKeeper()
    demand = keeper.update(vehicle_at(5.0, 0.0, u=4.0), 0.0, (0.0, 0.0), 20.0)
    assert isinstance(demand, Brake) and demand.reverse_pct == ParamStore()["MARV_REV_MAX"]
    assert isinstance(keeper.update(vehicle_at(6.0, 0.0, u=1.0), 1.0, (0.0, 0.0), 20.0), Brake)
    assert isinstance(keeper.update(vehicle_at(6.5, 0.0, u=0.3), 2.0, (0.0, 0.0), 20.0), Idle)


@pytest.mark.parametrize("name, value", [("LOIT_TYPE", 1), ("MARV_REV_MAX", 0.0)])
def test_the_bucket_stays_up_when_loiter_type_or_the_reverse_limit_says_so(name, value):
    params = ParamStore()
    params.set(name, value, persist=False)
    assert isinstance(StationKeeper().update(vehicle_at(5.0, 0.0, u=4.0, params=params), 0.0, (0.0, 0.0), 20.0),
                      Idle)


def test_hold_and_manual_demand_nothing():
    v = vehicle_at(0.0, 0.0)
    for number in (HOLD, MANUAL, INITIALISING):
        assert isinstance(make_modes()[number].update(v, 0.0), Idle)


def test_rtl_without_home_refuses():
    v = Vehicle(ParamStore(), THESIS_MODEL)
    assert make_modes()[RTL].enter(v, 0.0) == "no home position"
