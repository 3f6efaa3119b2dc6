"""GUIDED's SET_POSITION_TARGET_* type masks and frames as ArduPilot Rover reads them, on the hull.

Real pymavlink messages go through the MAVLink handler into the vehicle, stepped in lockstep
with the simulated hull (``tests.test_vehicle.Harness``); the end of the file does the same over
UDP against the SITL.
"""

from __future__ import annotations

import math

import pytest

from marv_autopilot.core.geo import distance
from marv_autopilot.core.modes import ModeNumber
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.guided import (ACC_IGNORE, BODY_OFFSET_NED, LOCAL_NED, LOCAL_OFFSET_NED, POS_IGNORE, VEL_IGNORE,
                            YAW_IGNORE, YAW_RATE_IGNORE, GuidedTargets, position_target_global_int)
from tests.test_vehicle import FRAME, ready
from tests.support.mavlink_harness import sitl_station

GCS = Sender(255, 190)
GUIDED = ModeNumber.GUIDED
POSITION = VEL_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE
VELOCITY = POS_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE
VELOCITY_YAW = POS_IGNORE | ACC_IGNORE | YAW_RATE_IGNORE
VELOCITY_RATE = POS_IGNORE | ACC_IGNORE | YAW_IGNORE
YAW_ONLY = POS_IGNORE | VEL_IGNORE | ACC_IGNORE | YAW_RATE_IGNORE
RATE_ONLY = POS_IGNORE | VEL_IGNORE | ACC_IGNORE | YAW_IGNORE


def local(mask: int, frame: int = LOCAL_NED, x=0.0, y=0.0, vx=0.0, vy=0.0, yaw=0.0, yaw_rate=0.0):
    return mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, 0.0, vx, vy, 0.0,
                                                             0.0, 0.0, 0.0, yaw, yaw_rate)


def global_int(mask: int, lat=0.0, lon=0.0, vx=0.0, vy=0.0, yaw=0.0):
    return mav.MAVLink_set_position_target_global_int_message(0, 1, 1, mav.MAV_FRAME_GLOBAL_INT, mask,
                                                              round(lat * 1e7), round(lon * 1e7), 0.0, vx, vy, 0.0,
                                                              0.0, 0.0, 0.0, yaw, 0.0)


def guided(psi0: float = 0.0):
    h = ready(psi0=psi0)
    h.arm()
    assert h.vehicle.request_mode(GUIDED, t=h.t).ok
    return h, GuidedTargets(h.vehicle)


def stream(h, targets, msg, seconds: float, hz: float = 2.0) -> None:
    """Send ``msg`` at ``hz`` (as a companion computer does) while the boat sails."""
    for _ in range(int(seconds * hz)):
        assert targets.handle(msg, GCS, h.t) == []
        h.run(1.0 / hz)


def test_a_local_ned_position_is_from_the_origin_and_is_sailed_to_then_loitered_at():
    h, targets = guided()
    targets.handle(local(POSITION, LOCAL_NED, x=120.0, y=60.0), GCS, h.t)
    assert h.run(120.0, until=lambda h: distance(h.pos, (120.0, 60.0)) < h.params["WP_RADIUS"])
    assert h.vehicle.mode == GUIDED and "Reached destination" in (h.run(2.0) or h.texts())


def test_a_local_offset_position_is_from_the_boat_and_a_body_offset_turns_with_its_heading():
    h, targets = guided(psi0=math.pi / 2)                    # heading east
    h.run(1.0)
    here = h.pos
    targets.handle(local(POSITION, BODY_OFFSET_NED, x=100.0, y=0.0), GCS, h.t)   # 100 m ahead: east
    target = h.vehicle.modes[GUIDED].target
    assert target[0] == pytest.approx(here[0], abs=1.0) and target[1] == pytest.approx(here[1] + 100.0, abs=1.0)
    targets.handle(local(POSITION, LOCAL_OFFSET_NED, x=100.0, y=0.0), GCS, h.t)  # 100 m north of the boat
    target = h.vehicle.modes[GUIDED].target
    assert target[0] == pytest.approx(here[0] + 100.0, abs=1.0) and target[1] == pytest.approx(here[1], abs=1.0)


def test_a_global_position_is_a_go_to_and_is_streamed_back_as_position_target_global_int():
    h, targets = guided()
    lat, lon = FRAME.to_geodetic(80.0, -40.0)
    targets.handle(global_int(POSITION, lat, lon), GCS, h.t)
    report = position_target_global_int(h.vehicle, h.t)
    assert (report.lat_int, report.lon_int) == (round(lat * 1e7), round(lon * 1e7))
    assert report.type_mask & POS_IGNORE == 0 and report.type_mask & VEL_IGNORE == VEL_IGNORE
    assert h.run(90.0, until=lambda h: distance(h.pos, (80.0, -40.0)) < h.params["WP_RADIUS"])


def test_velocity_alone_is_its_direction_at_its_length():
    h, targets = guided()
    stream(h, targets, local(VELOCITY, vx=0.0, vy=-4.0), 20.0)                     # west at 4 m/s
    assert math.remainder(h.sim.eta[2] + math.pi / 2, math.tau) == pytest.approx(0.0, abs=math.radians(8))
    assert h.sim.nu[0] == pytest.approx(4.0, abs=0.6)
    report = position_target_global_int(h.vehicle, h.t)
    assert (report.vx, report.vy) == pytest.approx((0.0, -4.0), abs=1e-3) and report.type_mask & POS_IGNORE


def test_velocity_with_yaw_is_that_heading_at_that_speed_and_yaw_alone_is_at_zero_speed():
    h, targets = guided()
    stream(h, targets, local(VELOCITY_YAW, vx=3.0, vy=0.0, yaw=math.radians(60)), 20.0)
    assert math.remainder(h.sim.eta[2] - math.radians(60), math.tau) == pytest.approx(0.0, abs=math.radians(8))
    assert h.sim.nu[0] == pytest.approx(3.0, abs=0.6)
    stream(h, targets, local(YAW_ONLY, yaw=math.radians(60)), 10.0)
    assert h.out.speed_ref == 0.0 and h.sim.nu[0] < 1.5


def test_velocity_with_yaw_rate_turns_at_that_rate_and_yaw_rate_alone_asks_no_speed():
    h, targets = guided()
    stream(h, targets, local(VELOCITY_RATE, vx=4.0, yaw_rate=math.radians(10)), 10.0)
    psi0 = h.sim.eta[2]
    stream(h, targets, local(VELOCITY_RATE, vx=4.0, yaw_rate=math.radians(10)), 6.0)
    turned = math.remainder(h.sim.eta[2] - psi0, math.tau)
    assert turned == pytest.approx(math.radians(60), abs=math.radians(15))
    stream(h, targets, local(RATE_ONLY, yaw_rate=math.radians(10)), 2.0)
    assert h.out.speed_ref == 0.0


def test_velocity_targets_not_renewed_for_3_s_stop_and_the_boat_loiters_where_it_is():
    h, targets = guided()
    stream(h, targets, local(VELOCITY, vx=4.0), 10.0)
    assert h.out.speed_ref > 3.0
    h.run(3.2)
    assert "target not received last 3secs, stopping" in h.texts()
    assert h.vehicle.mode == GUIDED and h.vehicle.modes[GUIDED].arrived
    h.run(5.0)
    assert h.out.speed_ref == 0.0                              # drifting inside the loiter radius


def test_a_target_that_does_not_ignore_acceleration_is_refused_with_ardupilots_words():
    h, targets = guided()
    out = targets.handle(local(POS_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE, vx=4.0), GCS, h.t)
    assert "".join(o.msg.text for o in out) == "Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask"
    h.run(2.0)
    assert h.out.speed_ref == 0.0


def test_targets_outside_guided_and_in_other_frames_are_ignored():
    h = ready()
    targets = GuidedTargets(h.vehicle)
    targets.handle(local(VELOCITY, vx=4.0), GCS, h.t)
    assert h.vehicle.mode != GUIDED
    h, targets = guided()
    targets.handle(local(VELOCITY, frame=mav.MAV_FRAME_GLOBAL_INT, vx=4.0), GCS, h.t)
    h.run(2.0)
    assert h.out.speed_ref == 0.0


# --- over UDP, in the SITL -----------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(120)
def test_pymavlink_over_udp_steers_the_simulated_boat_by_velocity_then_yaw_then_a_local_offset():
    import time

    with sitl_station() as (sim, gcs):
        gcs.command_long(176, 1, 15)
        assert gcs.ack(176, 3).result == 0
        gcs.command_long(400, 1)
        assert gcs.recv("COMMAND_ACK", 15, lambda m: m.command == 400 and m.result != 5).result == 0

        def send(msg_args: tuple, seconds: float) -> list:
            seen, end, next_send = [], time.monotonic() + seconds, 0.0
            while time.monotonic() < end:
                if time.monotonic() >= next_send:
                    gcs.mav.set_position_target_local_ned_send(*msg_args)
                    gcs.heartbeat()
                    next_send = time.monotonic() + 0.5
                msg = gcs.recv(["VFR_HUD", "POSITION_TARGET_GLOBAL_INT"], 0.1)
                if msg is not None:
                    seen.append(msg)
            return seen

        east = (0, 1, 1, LOCAL_NED, VELOCITY, 0, 0, 0, 0.0, 3.0, 0, 0, 0, 0, 0, 0)        # 3 m/s east
        seen = send(east, 10.0)
        hud = [m for m in seen if m.get_type() == "VFR_HUD"][-1]
        assert abs(math.remainder(math.radians(hud.heading) - math.pi / 2, math.tau)) < math.radians(12), hud
        assert hud.groundspeed > 2.0
        target = [m for m in seen if m.get_type() == "POSITION_TARGET_GLOBAL_INT"][-1]
        assert (target.vx, target.vy) == pytest.approx((0.0, 3.0), abs=1e-3)

        south = (0, 1, 1, LOCAL_NED, VELOCITY_YAW, 0, 0, 0, 3.0, 0.0, 0, 0, 0, 0, math.pi, 0)   # yaw 180 at 3 m/s
        hud = [m for m in send(south, 11.0) if m.get_type() == "VFR_HUD"][-1]
        assert abs(math.remainder(math.radians(hud.heading) - math.pi, math.tau)) < math.radians(12), hud

        gcs.mav.set_position_target_local_ned_send(0, 1, 1, LOCAL_OFFSET_NED, POSITION, 0.0, 40.0, 0, 0, 0, 0,
                                                   0, 0, 0, 0, 0)
        target = gcs.recv("POSITION_TARGET_GLOBAL_INT", 3.0, lambda m: m.type_mask & POS_IGNORE == 0)
        assert target is not None
        assert gcs.recv("STATUSTEXT", 60.0, lambda m: m.text.startswith("Reached destination")) is not None
        assert sim.stack.endpoint.errors == 0
