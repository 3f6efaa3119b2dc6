"""Manual control from shore: the sticks' mapping, the modes they drive, their time-out, the takeover."""

from __future__ import annotations

import math

import pytest

from marv_autopilot.core.manual_input import PilotInputs, from_manual_control, from_rc_override
from marv_autopilot.core.modes import ModeNumber
from tests.test_vehicle import ready
from tests.support.mavlink_harness import sitl_station

MANUAL, ACRO, STEERING, HOLD, SIMPLE = (ModeNumber.MANUAL, ModeNumber.ACRO, ModeNumber.STEERING, ModeNumber.HOLD,
                                        ModeNumber.SIMPLE)


# --- the mapping ---------------------------------------------------------------------------------
def test_manual_control_y_steers_and_z_is_a_centred_throttle_as_in_ardupilot_rover():
    p = from_manual_control(500, -1000, 1.0)
    assert (p.steering, p.throttle, p.t, p.source) == (0.5, -1.0, 1.0, "MANUAL_CONTROL")
    assert from_manual_control(32767, 32767, 0.0).centred          # axes not sent are released
    assert from_manual_control(3000, 0, 0.0).steering == 1.0        # beyond full deflection: full


def test_rc_override_channel_1_steers_channel_3_throttles_around_1500_and_0_releases_65535_keeps():
    p = from_rc_override(1900, 1300, 2.0)
    assert (p.steering, p.throttle) == (1.0, -0.5)
    kept = from_rc_override(65535, 0, 3.0, p)
    assert (kept.steering, kept.throttle) == (1.0, 0.0)
    assert from_rc_override(42, 1500, 3.0) is None                  # not a pulse width: refused
    assert p.pwm(p.steering) == 1900 and p.pwm(0.0) == 1500


def test_sticks_are_fresh_until_the_time_out_and_then_lost():
    inputs = PilotInputs()
    assert inputs.fresh(0.0, 1.0) is None and not inputs.lost(0.0, 1.0)
    inputs.update(from_manual_control(0, 500, 10.0))
    assert inputs.fresh(10.9, 1.0) is not None and not inputs.lost(10.9, 1.0)
    assert inputs.fresh(11.1, 1.0) is None and inputs.lost(11.1, 1.0)


# --- on the hull ---------------------------------------------------------------------------------
def feed(h, y: int, z: int, seconds: float) -> None:
    """Sticks at 25 Hz (QGroundControl's joystick rate) while the vehicle runs."""
    steps = int(round(seconds / 0.04))
    for _ in range(steps):
        h.vehicle.pilot_input(from_manual_control(y, z, h.t))
        h.run(0.04)


def test_manual_sticks_drive_throttle_and_steering_only_while_armed():
    h = ready()
    feed(h, 0, 800, 1.0)
    assert h.out.command.throttle_pct == 0.0                        # not armed: nothing moves
    h.arm()
    feed(h, 0, 800, 5.0)
    assert h.out.command.throttle_pct == pytest.approx(0.8 * h.params["MARV_THR_MAX"])
    assert h.sim.nu[0] > 2.0
    feed(h, 1000, 800, 3.0)                                          # steering right: turns to starboard
    assert h.sim.nu[2] > 0.05 and h.out.command.steering_deg == pytest.approx(-h.params["MARV_STEER_MAX"])


def test_silence_beyond_rc_override_time_cuts_throttle_and_holds():
    h = ready()
    h.arm()
    feed(h, 0, 800, 3.0)
    assert h.out.command.throttle_pct > 0
    h.run(h.params["RC_OVERRIDE_TIME"] + 0.1)
    assert h.out.mode == HOLD and h.out.command.throttle_pct == 0.0 and h.out.armed
    assert any(t.startswith("Failsafe: shore control lost") for t in h.texts())


def test_sticks_from_before_arming_neither_drive_nor_trip_the_failsafe():
    h = ready()
    feed(h, 0, 800, 1.0)
    h.run(3.0)                                                       # silent, disarmed: no failsafe
    h.arm()
    h.run(3.0)
    assert h.out.mode == MANUAL and h.out.command.throttle_pct == 0.0
    assert not any("shore control" in t for t in h.texts())


def test_the_operators_takeover_wins_over_the_sticks():
    h = ready()
    h.arm()
    feed(h, 0, 1000, 2.0)
    h.operator_auto = False                                          # foot off the pedal
    feed(h, 0, 1000, 1.0)
    assert not h.out.armed and not h.out.want_control and h.out.mode == MANUAL
    assert h.out.command.throttle_pct == 0.0


@pytest.mark.parametrize("mode", [ACRO, STEERING])
def test_acro_and_steering_hold_the_heading_with_the_stick_centred_and_turn_with_it(mode):
    h = ready()
    h.arm()
    assert h.vehicle.request_mode(mode, t=h.t).ok
    feed(h, 0, 500, 10.0)
    u = h.sim.nu[0]
    assert u > 2.0 and abs(h.sim.eta[2]) < math.radians(3)          # straight on: heading held
    psi0 = h.sim.eta[2]
    feed(h, 600, 500, 4.0)
    assert h.sim.eta[2] - psi0 > math.radians(30)                    # turned to starboard
    psi1 = h.sim.eta[2]
    feed(h, 0, 500, 5.0)
    assert abs(math.remainder(h.sim.eta[2] - psi1, math.tau)) < math.radians(25)   # stops turning


def test_simple_steers_where_the_stick_points_relative_to_the_entry_heading():
    h = ready()
    h.arm()
    assert h.vehicle.request_mode(SIMPLE, t=h.t).ok
    feed(h, 1000, 0, 15.0)                                           # stick right: east, from a northward entry
    assert math.remainder(h.sim.eta[2] - math.pi / 2, math.tau) == pytest.approx(0.0, abs=math.radians(10))
    feed(h, 0, 0, 3.0)
    assert h.out.command.throttle_pct == 0.0                         # centred: stop


# --- over UDP, in the SITL -----------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(90)
def test_manual_control_over_udp_moves_the_simulated_boat_and_its_silence_stops_it():
    import time

    with sitl_station() as (sim, gcs):
        gcs.command_long(400, 1)
        ack = gcs.recv("COMMAND_ACK", 15, lambda m: m.command == 400 and m.result != 5)
        assert ack is not None and ack.result == 0, ack                 # ACCEPTED once the operator engaged

        def sticks(z: int, seconds: float) -> list:
            seen, end = [], time.monotonic() + seconds
            while time.monotonic() < end:
                gcs.mav.manual_control_send(1, 0, 0, z, 0, 0)
                gcs.heartbeat()
                msg = gcs.recv(["VFR_HUD", "RC_CHANNELS"], 0.05)
                if msg is not None:
                    seen.append(msg)
            return seen

        seen = sticks(700, 8.0)
        hud = [m for m in seen if m.get_type() == "VFR_HUD"]
        assert hud[-1].groundspeed > 2.0 and hud[-1].throttle > 0, hud[-1]
        assert [m.chan3_raw for m in seen if m.get_type() == "RC_CHANNELS"][-1] == 1780
        hold = gcs.recv("HEARTBEAT", 4.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == 4)
        assert hold is not None, "no HOLD after the sticks fell silent"
        stopped = gcs.recv("VFR_HUD", 2.0, lambda m: m.throttle == 0)
        assert stopped is not None and stopped.groundspeed < hud[-1].groundspeed
        assert sim.stack.endpoint.errors == 0
