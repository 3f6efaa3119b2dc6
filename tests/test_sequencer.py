"""Mission execution item by item (marv_autopilot.core.mission.sequencer), driven without a boat."""

import math

import pytest

from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.mission.items import (CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW, DO_CHANGE_SPEED,
                                               DO_JUMP, DO_SET_HOME, FRAME_MISSION, NAV_DELAY, NAV_LOITER_TIME,
                                               NAV_LOITER_TURNS, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, MissionItem,
                                               change_speed, home_item, waypoint)
from marv_autopilot.core.mission.sequencer import (Completed, Drift, FollowLeg, LoiterAt, MissionState, Reached,
                                                   Sequencer, SetHome, Text, TurnTo)
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import Severity

FRAME = LocalFrame(57.7, 11.65)


def wp(seq, n, e, radius=0.0, hold=0.0):
    lat, lon = FRAME.to_geodetic(n, e)
    return waypoint(seq, lat, lon, radius=radius, hold_s=hold)


def item(seq, command, p1=0.0, p2=0.0, p3=0.0, p4=0.0, n=None, e=None):
    x = y = 0
    frame = FRAME_MISSION
    if n is not None:
        lat, lon = FRAME.to_geodetic(n, e)
        x, y, frame = round(lat * 1e7), round(lon * 1e7), 6
    return MissionItem(seq, command, frame, param1=p1, param2=p2, param3=p3, param4=p4, x=x, y=y)


def mission(*rest):
    return [home_item(57.7, 11.65)] + [r(i + 1) if callable(r) else r for i, r in enumerate(rest)]


def started(items, t=0.0, pos=(0.0, 0.0)):
    s = Sequencer(ParamStore())
    s.load(items)
    assert s.start(t, pos, FRAME) is None
    return s


def test_states_follow_mavlink_mission_state():
    s = Sequencer(ParamStore())
    assert s.state == MissionState.NO_MISSION
    s.load(mission(lambda q: wp(q, 100, 0)))
    assert s.state == MissionState.NOT_STARTED and s.total == 1
    s.start(0.0, (0.0, 0.0), FRAME)
    assert s.state == MissionState.ACTIVE
    s.pause()
    assert s.state == MissionState.PAUSED


def test_waypoint_leg_runs_from_the_start_position_with_the_item_radius():
    s = started(mission(lambda q: wp(q, 100, 0, radius=7.0), lambda q: wp(q, 100, 100)), pos=(-5.0, 2.0))
    d = s.update(0.0, (-5.0, 2.0), FRAME)
    assert isinstance(d, FollowLeg) and d.seq == 1
    assert d.leg.start == (-5.0, 2.0)
    assert d.leg.end == pytest.approx((100.0, 0.0), abs=0.01)
    assert d.leg.radius == 7.0
    assert d.leg.next == pytest.approx((100.0, 100.0), abs=0.01)
    assert d.leg.speed == ParamStore()["WP_SPEED"]


def test_waypoint_without_radius_uses_wp_radius_and_reaching_moves_to_the_next_leg():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: wp(q, 100, 100)))
    assert s.update(0.0, (0, 0), FRAME).leg.radius == ParamStore()["WP_RADIUS"]
    s.leg_reached(10.0, (99.0, 0.0), FRAME)
    assert s.drain() == [Reached(1), Text(Severity.INFO, "Reached waypoint #1")]   # ArduPilot Rover's words
    d = s.update(10.0, (99.0, 0.0), FRAME)
    assert d.seq == 2 and d.leg.start == pytest.approx((100.0, 0.0), abs=0.01) and d.leg.next is None


def test_change_speed_sets_the_speed_of_the_leg_that_ends_at_the_following_waypoint():
    s = started(mission(lambda q: change_speed(q, 7.0), lambda q: wp(q, 100, 0),
                        lambda q: change_speed(q, 4.0), lambda q: wp(q, 200, 0)))
    assert s.update(0.0, (0, 0), FRAME).leg.speed == 7.0
    s.leg_reached(1.0, (100, 0), FRAME)
    d = s.update(1.0, (100, 0), FRAME)
    assert d.seq == 4 and d.leg.speed == 4.0


def test_waypoint_hold_time_loiters_at_the_point_then_moves_on():
    s = started(mission(lambda q: wp(q, 100, 0, hold=5.0), lambda q: wp(q, 200, 0)))
    assert s.update(0.0, (0, 0), FRAME).leg.next is None        # the boat stops there: no turn anticipation
    s.leg_reached(10.0, (100, 0), FRAME)
    assert isinstance(s.update(12.0, (100, 0), FRAME), LoiterAt)
    assert s.update(15.1, (100, 0), FRAME).seq == 2


def test_loiter_time_and_loiter_unlimited():
    s = started(mission(lambda q: item(q, NAV_LOITER_TIME, p1=20.0, p3=30.0, n=50, e=0),
                        lambda q: item(q, NAV_LOITER_UNLIM, n=100, e=0)))
    assert isinstance(s.update(0.0, (0, 0), FRAME), FollowLeg)
    s.leg_reached(5.0, (50, 0), FRAME)
    d = s.update(10.0, (50, 0), FRAME)
    assert isinstance(d, LoiterAt) and d.radius == 30.0
    assert s.update(25.1, (50, 0), FRAME).seq == 2
    s.leg_reached(40.0, (100, 0), FRAME)
    for t in (50.0, 500.0, 5000.0):
        d = s.update(t, (100, 0), FRAME)
        assert isinstance(d, LoiterAt) and d.seq == 2 and d.radius == ParamStore()["LOIT_RADIUS"]
    assert s.state == MissionState.ACTIVE


def test_return_to_launch_item_sails_to_home_at_rtl_speed():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: item(q, NAV_RETURN_TO_LAUNCH)))
    s.home = (-20.0, 5.0)
    s.leg_reached(1.0, (100, 0), FRAME)
    d = s.update(1.0, (100, 0), FRAME)
    assert d.seq == 2 and d.leg.end == (-20.0, 5.0) and d.leg.speed == ParamStore()["CRUISE_SPEED"]
    s.leg_reached(30.0, (-20, 5), FRAME)
    assert s.state == MissionState.COMPLETE
    assert s.drain()[-1] == Completed()


def test_nav_delay_drifts_for_its_time_and_reports_reached():
    s = started(mission(lambda q: item(q, NAV_DELAY, p1=8.0), lambda q: wp(q, 100, 0)), t=2.0)
    assert isinstance(s.update(5.0, (0, 0), FRAME), Drift)
    assert s.update(10.1, (0, 0), FRAME).seq == 2
    assert Reached(1) in s.drain()


def test_do_jump_repeats_the_target_the_given_number_of_times():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: wp(q, 100, 100),
                        lambda q: item(q, DO_JUMP, p1=1, p2=2), lambda q: wp(q, 0, 0)))
    visited = []
    for k in range(20):
        if s.state != MissionState.ACTIVE:
            break
        d = s.update(float(k), (0, 0), FRAME)
        visited.append(d.seq)
        s.leg_reached(float(k), (0, 0), FRAME)
    assert visited == [1, 2, 1, 2, 1, 2, 4]
    assert s.state == MissionState.COMPLETE


def test_a_jump_loop_without_nav_items_stops_the_mission_with_a_message():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: item(q, DO_JUMP, p1=2, p2=-1)))
    s.leg_reached(1.0, (100, 0), FRAME)
    assert s.state == MissionState.COMPLETE
    assert any(isinstance(e, Text) and "DO_JUMP loop" in e.text for e in s.drain())


def test_condition_delay_holds_back_the_do_items_after_it():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: item(q, CONDITION_DELAY, p1=5.0),
                        lambda q: change_speed(q, 9.0), lambda q: wp(q, 500, 0)))
    s.leg_reached(10.0, (100, 0), FRAME)
    assert s.update(12.0, (100, 0), FRAME).leg.speed == ParamStore()["WP_SPEED"]
    assert s.update(15.0, (150, 0), FRAME).leg.speed == 9.0


def test_condition_distance_waits_until_close_to_the_next_waypoint():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: item(q, CONDITION_DISTANCE, p1=50.0),
                        lambda q: change_speed(q, 3.0), lambda q: wp(q, 500, 0)))
    s.leg_reached(10.0, (100, 0), FRAME)
    assert s.update(20.0, (300, 0), FRAME).leg.speed == ParamStore()["WP_SPEED"]
    assert s.update(30.0, (460, 0), FRAME).leg.speed == 3.0


def test_do_set_home_is_handed_to_the_vehicle():
    s = started(mission(lambda q: item(q, DO_SET_HOME, p1=1.0), lambda q: item(q, DO_SET_HOME, n=10, e=10),
                        lambda q: wp(q, 100, 0)))
    events = [e for e in s.drain() if isinstance(e, SetHome)]
    assert events[0].use_current
    assert not events[1].use_current and (events[1].lat, events[1].lon) == pytest.approx(FRAME.to_geodetic(10, 10), abs=1e-6)


def test_items_the_boat_cannot_execute_are_skipped_with_a_statustext_naming_them_and_reported_reached():
    s = started(mission(lambda q: MissionItem(q, 183, FRAME_MISSION), lambda q: MissionItem(q, 203, FRAME_MISSION),
                        lambda q: wp(q, 100, 0)))
    assert s.update(0.0, (0, 0), FRAME).seq == 3
    assert s.drain() == [Text(Severity.WARNING, "Skipping item 1: MAV_CMD_DO_SET_SERVO"), Reached(1),
                         Text(Severity.WARNING, "Skipping item 2: MAV_CMD_DO_DIGICAM_CONTROL"), Reached(2)]


def test_do_change_speed_in_all_its_forms():
    def speed_after(p2: float, p3: float = -1.0, p1: float = 1.0) -> float:
        s = started(mission(lambda q: change_speed(q, 7.0), lambda q: item(q, DO_CHANGE_SPEED, p1=p1, p2=p2, p3=p3),
                            lambda q: wp(q, 100, 0)))
        return s.update(0.0, (0, 0), FRAME).leg.speed
    assert speed_after(4.0) == 4.0                               # a ground speed
    assert speed_after(4.0, p1=0.0) == 4.0                       # an airspeed: through the water all the same
    assert speed_after(-1.0) == 7.0 and speed_after(0.0) == 7.0  # no change
    assert speed_after(-2.0) == ParamStore()["WP_SPEED"]         # back to the default
    assert speed_after(-1.0, p3=40.0) == 7.0                     # a throttle: the boat holds a speed
    assert speed_after(4.0, p1=2.0) == 7.0                       # a climb speed: skipped


def test_condition_yaw_turns_the_boat_to_the_heading_then_goes_on():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: item(q, CONDITION_YAW, p1=90.0),
                        lambda q: wp(q, 100, 100)))
    s.leg_reached(10.0, (100.0, 0.0), FRAME)
    s.drain()
    d = s.update(10.0, (100.0, 0.0), FRAME, psi=0.0)
    assert isinstance(d, TurnTo) and d.seq == 2 and d.heading == pytest.approx(math.pi / 2) and d.speed > 0
    assert s.current == 2
    d = s.update(20.0, (105.0, 5.0), FRAME, psi=math.radians(85.0))
    assert isinstance(d, FollowLeg) and d.seq == 3 and d.leg.start == (105.0, 5.0)
    assert Reached(2) in s.drain()


def test_condition_yaw_relative_to_port_is_worked_out_from_the_heading_where_it_starts():
    s = started(mission(lambda q: item(q, CONDITION_YAW, p1=30.0, p3=-1.0, p4=1.0), lambda q: wp(q, 100, 0)))
    assert s.update(0.0, (0, 0), FRAME, psi=math.radians(100.0)).heading == pytest.approx(math.radians(70.0))
    assert s.update(1.0, (0, 0), FRAME, psi=math.radians(90.0)).heading == pytest.approx(math.radians(70.0))


def test_loiter_turns_keeps_station_for_the_time_its_turns_take():
    s = started(mission(lambda q: item(q, NAV_LOITER_TURNS, n=100, e=0, p1=2.0, p3=10.0), lambda q: wp(q, 0, 0)))
    assert isinstance(s.update(0.0, (0, 0), FRAME), FollowLeg)
    s.leg_reached(20.0, (100.0, 0.0), FRAME)
    duration = 2 * 2 * math.pi * 10.0 / ParamStore()["WP_SPEED"]
    assert Text(Severity.INFO, f"Reached waypoint #1. Loiter for {int(duration)} seconds") in s.drain()
    d = s.update(20.0 + duration - 1, (101.0, 0.0), FRAME)
    assert isinstance(d, LoiterAt) and d.radius == 10.0
    assert s.update(20.0 + duration + 0.1, (101.0, 0.0), FRAME).seq == 2


def test_conditions_are_reported_reached_when_met():
    s = started(mission(lambda q: item(q, CONDITION_DELAY, p1=5.0), lambda q: change_speed(q, 3.0),
                        lambda q: wp(q, 100, 0)))
    s.update(0.0, (0, 0), FRAME)
    s.drain()
    s.update(6.0, (10, 0), FRAME)
    assert s.drain() == [Reached(1), Reached(2)]


def test_pause_and_resume_continue_the_same_item_on_the_same_leg():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: wp(q, 100, 100), lambda q: wp(q, 0, 100)))
    s.leg_reached(1.0, (100, 0), FRAME)
    leg = s.update(1.0, (100, 0), FRAME).leg
    s.pause()
    assert s.update(2.0, (100, 30), FRAME) is None
    s.start(60.0, (120.0, 40.0), FRAME)
    d = s.update(60.0, (120.0, 40.0), FRAME)
    assert d.seq == 2 and d.leg == leg


def test_set_current_moves_the_cursor_and_takes_the_speed_in_force_there():
    s = Sequencer(ParamStore())
    s.load(mission(lambda q: change_speed(q, 6.5), lambda q: wp(q, 100, 0), lambda q: wp(q, 200, 0)))
    assert s.set_current(9, None, 0.0) is not None
    assert s.set_current(3, None, 0.0) is None and s.current == 3
    s.start(0.0, (50.0, 0.0), FRAME)
    d = s.update(0.0, (50.0, 0.0), FRAME)
    assert d.seq == 3 and d.leg.speed == 6.5 and d.leg.start == (50.0, 0.0)


def test_restart_after_completion_begins_again_at_the_first_item():
    s = started(mission(lambda q: wp(q, 100, 0)))
    s.leg_reached(1.0, (100, 0), FRAME)
    assert s.state == MissionState.COMPLETE
    s.start(2.0, (100, 0), FRAME)
    assert s.state == MissionState.ACTIVE and s.update(2.0, (100, 0), FRAME).seq == 1


def test_the_leg_follows_a_new_local_frame_and_a_new_speed_at_the_next_update():
    s = started(mission(lambda q: wp(q, 100, 0), lambda q: wp(q, 100, 100)))
    first = s.update(0.0, (0.0, 0.0), FRAME)
    assert s.update(0.02, (0.0, 0.0), FRAME) == first
    moved = LocalFrame(*FRAME.to_geodetic(50.0, 0.0))   # reference 50 m further north
    leg = s.update(0.04, (0.0, 0.0), moved).leg
    assert leg.end == pytest.approx((50.0, 0.0), abs=0.01) and leg.next == pytest.approx((50.0, 100.0), abs=0.01)
    s.speed = 3.0
    assert s.update(0.06, (0.0, 0.0), moved).leg.speed == 3.0
    assert s.update(0.08, (0.0, 0.0), FRAME).leg.end == pytest.approx((100.0, 0.0), abs=0.01)


def test_a_reused_leg_follows_a_parameter_change_and_the_jump_counters():
    params = ParamStore()
    s = Sequencer(params)
    s.load(mission(lambda q: wp(q, 100, 0), lambda q: item(q, DO_JUMP, p1=1, p2=2), lambda q: wp(q, 0, 100)))
    s.start(0.0, (0.0, 0.0), FRAME)
    assert s.update(0.0, (0.0, 0.0), FRAME).leg.radius == params["WP_RADIUS"]
    params.set("WP_RADIUS", 9.0, persist=False)
    assert s.update(0.02, (1.0, 0.0), FRAME).leg.radius == 9.0
    nexts = []
    for k in range(2):   # item 1 again and again: the same leg, but the look-ahead runs out of jumps
        s.leg_reached(1.0 + k, (100.0, 0.0), FRAME)
        nexts.append((s.current, s.update(1.0 + k, (100.0, 0.0), FRAME).leg.next))
    assert [c for c, _ in nexts] == [1, 1]
    assert nexts[0][1] == pytest.approx((100.0, 0.0), abs=0.01)
    assert nexts[1][1] == pytest.approx((0.0, 100.0), abs=0.01)


def test_reverse_sailing_and_a_delay_by_time_of_day_are_skipped_saying_why_forward_is_executed():
    s = started(mission(lambda q: item(q, 194, p1=1.0), lambda q: item(q, 194, p1=0.0),
                        lambda q: item(q, NAV_DELAY, p1=-1.0, p2=12.0), lambda q: wp(q, 100, 0)))
    assert s.update(0.0, (0, 0), FRAME).seq == 4
    events = s.drain()
    texts = [e.text for e in events if isinstance(e, Text)]
    assert texts[0].startswith("Skipping item 1: MAV_CMD_DO_SET_REVERSE (reverse sailing is not supported")
    assert texts[1].startswith("Skipping item 3: MAV_CMD_NAV_DELAY (NAV_DELAY by time of day")
    assert len(texts) == 2 and [e.seq for e in events if isinstance(e, Reached)] == [1, 2, 3]
