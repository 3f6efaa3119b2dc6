"""Command protocol: one COMMAND_ACK per command with the right MAV_RESULT, retries not re-run."""

from __future__ import annotations

import math

import pytest

from marv_autopilot.core.events import StatusText
from marv_autopilot.core.mission.items import home_item, waypoint
from marv_autopilot.core.model import VesselModel
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.vehicle import Vehicle
from marv_autopilot.files.storage import CheckedFile
from mavlink.commands import CommandService
from mavlink.core import Sender
from mavlink.dialect import mav
from mavlink.guided import GuidedTargets
from mavlink.heartbeat import CAPABILITIES, Identity
from mavlink.mission import MissionService
from mavlink.telemetry import Telemetry
from tests.support.mavlink_harness import HOME, healthy_dbw, stepped_vehicle

GCS = Sender(245, 190)
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
pytestmark = pytest.mark.timeout(10)


def make(vehicle: Vehicle | None = None, reboot=None):
    vehicle = vehicle or stepped_vehicle()
    params = vehicle.params
    telemetry = Telemetry(vehicle, params)
    return CommandService(vehicle, params, telemetry, Identity(git_hash="0123456789abcdef"),
                          MissionService(vehicle, None, telemetry), reboot)


def long(command: int, *p: float):
    p = list(p) + [0.0] * (7 - len(p))
    return mav.MAVLink_command_long_message(1, 1, command, 0, *p)


def cint(command: int, lat: float, lon: float, *p: float, frame: int = 0):
    p = list(p) + [0.0] * (4 - len(p))
    return mav.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *p, round(lat * 1e7), round(lon * 1e7), 0.0)


def run(service, msg, t=0.0):
    out = service.handle(msg, GCS, t)
    acks = [o.msg for o in out if o.msg.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1, [o.msg.get_type() for o in out]
    assert (acks[0].target_system, acks[0].target_component) == (GCS.sysid, GCS.compid)
    return acks[0].result, [o.msg for o in out if o.msg.get_type() != "COMMAND_ACK"]


def load_mission(vehicle: Vehicle) -> None:
    items = [home_item(*HOME)] + [waypoint(i, HOME[0] + i * 1e-4, HOME[1]) for i in range(1, 4)]
    assert vehicle.set_mission(0, items).ok


def test_unknown_commands_are_unsupported_at_once():
    assert run(make(), long(31010))[0] == UNSUPPORTED
    assert run(make(), cint(31011, 0, 0))[0] == UNSUPPORTED


def test_do_set_mode_needs_the_custom_flag_and_a_known_selectable_mode():
    service = make()
    assert run(service, long(176, 1, 4))[0] == ACCEPTED and service.vehicle.mode == 4
    assert run(service, long(176, 0, 10))[0] == UNSUPPORTED
    assert run(service, long(176, 1, 2))[0] == FAILED          # 2: unused legacy LEARNING
    assert run(service, long(176, 1, 16))[0] == FAILED         # INITIALISING is not settable
    assert run(service, long(176, 1, math.nan))[0] == DENIED


def test_the_set_mode_message_changes_mode_and_is_acknowledged_as_command_11():
    service = make()
    out = service.handle(mav.MAVLink_set_mode_message(1, 1, 15), GCS, 0)
    assert [(o.msg.command, o.msg.result) for o in out] == [(11, ACCEPTED)] and service.vehicle.mode == 15
    assert service.handle(mav.MAVLink_set_mode_message(7, 1, 4), GCS, 0) == []   # for another vehicle


def lost_navigation() -> Vehicle:
    """Past INITIALISING (arming allowed) but with no navigation: the pre-arm checks fail."""
    vehicle = stepped_vehicle()
    vehicle.step(1.0, None, healthy_dbw(False))
    vehicle.drain_events()
    return vehicle


def test_arming_runs_pre_arm_checks_and_the_vehicle_says_why_it_failed():
    vehicle = lost_navigation()
    service = make(vehicle)
    result, _ = run(service, long(400, 1))
    assert result == FAILED and not vehicle.armed
    texts = [e.text for e in vehicle.drain_events() if isinstance(e, StatusText)]
    assert any(t.startswith("PreArm:") for t in texts)


IN_PROGRESS = 5


def arm_acks(out) -> list[tuple[int, int]]:
    return [(o.msg.result, o.msg.progress) for o in out if o.msg.get_type() == "COMMAND_ACK" and o.msg.command == 400]


def test_arm_is_in_progress_until_the_dbw_latches_then_accepted_and_disarm_is_accepted():
    vehicle = stepped_vehicle()
    service = make(vehicle)
    assert run(service, long(400, 1))[0] == IN_PROGRESS and not vehicle.armed
    assert arm_acks(service.tick(0.01)) == []                    # the next progress is due 0.5 s on
    vehicle.step(0.02, vehicle.nav, healthy_dbw(True))
    assert vehicle.armed
    assert arm_acks(service.tick(0.03)) == [(ACCEPTED, 0)]       # the final answer, once
    assert arm_acks(service.tick(1.0)) == []
    assert run(service, long(400, 0), t=0.1)[0] == ACCEPTED and not vehicle.armed
    assert run(service, long(400, 3), t=0.2)[0] == DENIED


def test_while_the_operator_is_awaited_in_progress_repeats_and_a_timeout_fails_with_the_reason():
    vehicle = stepped_vehicle()
    service = make(vehicle)
    assert run(service, long(400, 1))[0] == IN_PROGRESS
    progress, t = [], 0.0
    while t < 31.0:
        t = round(t + 0.1, 3)
        vehicle.step(t, vehicle.nav._replace(t=t), healthy_dbw(False))
        out = service.tick(t)
        progress += [(t, r) for r, _p in arm_acks(out)]
        if any(r == FAILED for _t, r in progress):
            texts = [o.msg.text for o in out if o.msg.get_type() == "STATUSTEXT"]
            break
    in_progress = [pt for pt, r in progress if r == IN_PROGRESS]
    assert len(in_progress) >= 55 and max(b - a for a, b in zip(in_progress, in_progress[1:])) <= 0.51
    assert progress[-1][1] == FAILED and 30.0 < progress[-1][0] < 30.5 and not vehicle.armed
    assert texts == ["Arming timed out: 12 V Auto not engaged"]


def test_a_disarm_while_waiting_ends_the_arm_command_failed():
    vehicle = stepped_vehicle()
    service = make(vehicle)
    assert run(service, long(400, 1))[0] == IN_PROGRESS
    assert run(service, long(400, 0), t=0.2)[0] == ACCEPTED
    out = service.tick(0.3)
    assert arm_acks(out) == [(FAILED, 0)]
    assert [o.msg.text for o in out if o.msg.get_type() == "STATUSTEXT"] == ["Arming cancelled: Disarmed"]


def test_a_retried_command_gets_the_same_ack_and_is_not_executed_twice():
    vehicle = lost_navigation()
    service = make(vehicle)
    first, _ = run(service, long(400, 1), t=0.0)
    vehicle.drain_events()
    again, _ = run(service, long(400, 1), t=0.5)
    assert first == again == FAILED
    assert vehicle.drain_events() == []          # the pre-arm checks did not run a second time
    run(service, long(400, 1), t=4.0)            # after the retry window it is a new command
    assert vehicle.drain_events() != []


def test_arm_then_disarm_then_arm_again_is_not_mistaken_for_a_retry():
    vehicle = stepped_vehicle()
    service = make(vehicle)
    run(service, long(400, 1), t=0.0)
    vehicle.step(0.02, vehicle.nav, healthy_dbw(True))
    run(service, long(400, 0), t=0.1)
    assert not vehicle.armed
    run(service, long(400, 1), t=0.2)
    vehicle.step(0.22, vehicle.nav, healthy_dbw(True))
    assert vehicle.armed


def test_a_mode_asked_again_after_the_vehicle_left_it_by_itself_is_a_new_request_not_a_retry():
    """HOLD accepted, then the vehicle leaves it on its own (here to MANUAL, as on an operator's
    takeover); the ground station asks for HOLD again within the retry window: it is run, not
    answered ACCEPTED from the cache while the boat stays in MANUAL."""
    vehicle = stepped_vehicle()
    service = make(vehicle)
    assert run(service, long(176, 1, 4), t=0.0)[0] == ACCEPTED and vehicle.mode == 4
    assert run(service, long(176, 1, 4), t=0.3)[0] == ACCEPTED   # a retry: answered again
    assert vehicle.request_mode(0).ok and vehicle.mode == 0
    assert run(service, long(176, 1, 4), t=0.6)[0] == ACCEPTED and vehicle.mode == 4


def test_mission_start_needs_a_mission_and_refuses_partial_ranges():
    vehicle = stepped_vehicle()
    service = make(vehicle)
    code, out = run(service, long(300))
    assert code == DENIED
    assert "Mission start: the mission has no NAV item" in " ".join(m.text for m in out if m.get_type() == "STATUSTEXT")
    load_mission(vehicle)
    assert run(service, long(300, 2, 3))[0] == DENIED
    assert run(service, long(300), t=0.1)[0] == ACCEPTED and vehicle.mode == 10


def test_return_to_launch_switches_to_rtl():
    service = make()
    assert run(service, long(20))[0] == ACCEPTED and service.vehicle.mode == 11


def test_set_mission_current_broadcasts_mission_current_and_denies_bad_items():
    vehicle = stepped_vehicle()
    load_mission(vehicle)
    service = make(vehicle)
    result, extra = run(service, long(224, 2))
    assert result == ACCEPTED and [m.seq for m in extra if m.get_type() == "MISSION_CURRENT"] == [2]
    assert vehicle.mode != 10                      # never switches into AUTO by itself
    assert run(service, long(224, 40), t=0.1)[0] == DENIED


def test_change_speed_accepts_a_speed_and_denies_nonsense():
    service = make()
    assert run(service, long(178, 1, 3.0, -1))[0] == ACCEPTED
    assert run(service, long(178, 1, -1.0, -1), t=0.1)[0] == ACCEPTED      # "no change"
    assert run(service, long(178, 1, 500.0, -1), t=0.2)[0] == DENIED
    assert run(service, long(178, 1, math.nan, -1), t=0.3)[0] == DENIED


def test_reposition_goes_guided_only_when_asked_or_already_guided():
    service = make()
    target = (HOME[0] + 1e-3, HOME[1])
    assert run(service, cint(192, *target, -1, 0))[0] == DENIED
    assert run(service, cint(192, *target, -1, 1), t=0.1)[0] == ACCEPTED and service.vehicle.mode == 15
    assert run(service, cint(192, HOME[0] + 2e-3, HOME[1], -1, 0), t=0.2)[0] == ACCEPTED
    assert run(service, cint(192, *target, -1, 1, frame=1), t=0.3)[0] == 9        # UNSUPPORTED_MAV_FRAME
    assert run(service, long(192, -1, 1, 0, 0, math.nan, 11.8), t=0.4)[0] == DENIED


def test_set_home_here_or_at_a_point_emits_home_position():
    service = make()
    result, extra = run(service, long(179, 0, 0, 0, 0, 57.7, 11.9, 3.0))
    assert result == ACCEPTED and service.vehicle.plan.home == (57.7, 11.9, 3.0)
    home = [m for m in extra if m.get_type() == "HOME_POSITION"][0]
    assert (home.latitude, home.longitude, home.altitude) == (577000000, 119000000, 3000)
    assert run(service, long(179, 1), t=0.1)[0] == ACCEPTED and service.vehicle.plan.home[:2] == HOME
    assert run(service, long(179, 0, 0, 0, 0, 95.0, 11.9), t=0.2)[0] == DENIED


def test_set_home_in_a_local_frame_or_far_from_the_boat_is_denied_and_home_stays():
    service = make()
    home = service.vehicle.plan.home
    result, extra = run(service, cint(179, 5e-7, 5e-7, frame=1))   # LOCAL_NED x=5, y=5: not 5° N 5° E
    assert result == DENIED and service.vehicle.plan.home == home
    assert "frame 1 is not a global frame" in "".join(m.text for m in extra if m.get_type() == "STATUSTEXT")
    result, extra = run(service, cint(179, 58.5, 11.8333, frame=0), t=0.1)   # 93 km north of the boat
    assert result == DENIED and service.vehicle.plan.home == home
    assert "more than 50 km from the boat" in "".join(m.text for m in extra if m.get_type() == "STATUSTEXT")
    assert run(service, cint(179, 57.7, 11.85, frame=6), t=0.2)[0] == ACCEPTED   # 4 km away: plausible


def test_get_home_position_answers_home_or_fails_without_one():
    result, extra = run(make(), long(410))
    assert result == ACCEPTED and extra[0].get_type() == "HOME_POSITION"
    assert run(make(Vehicle(ParamStore(), VesselModel())), long(410))[0] == FAILED


def test_request_message_sends_what_we_have_and_unsupported_for_the_rest():
    service = make()
    result, extra = run(service, long(512, 148))
    assert result == ACCEPTED and extra[0].capabilities == CAPABILITIES
    assert run(service, long(512, 397))[0] == UNSUPPORTED          # COMPONENT_METADATA
    result, modes = run(service, long(512, 435, 0))
    assert result == ACCEPTED and [m.custom_mode for m in modes] == [0, 1, 3, 4, 5, 6, 7, 9, 10, 11, 12, 15, 16]
    assert modes[-1].properties == 2 and {m.number_modes for m in modes} == {13}
    result, one = run(service, long(512, 435, 9))   # mode_index from 1: AUTO is the ninth
    assert [m.custom_mode for m in one] == [10] and one[0].standard_mode == 6
    assert run(service, long(512, math.inf))[0] == DENIED


def test_autopilot_capabilities_command_answers_autopilot_version():
    result, extra = run(make(), long(520, 1))
    assert result == ACCEPTED and extra[0].get_type() == "AUTOPILOT_VERSION"
    assert bytes(extra[0].flight_custom_version) == b"01234567"


def test_message_intervals_can_be_set_read_back_disabled_and_reset():
    service = make()
    assert run(service, long(511, 33, 500_000))[0] == ACCEPTED
    result, extra = run(service, long(510, 33))
    assert result == ACCEPTED and extra[0].interval_us == 500_000
    run(service, long(511, 33, -1))
    assert run(service, long(510, 33))[1][0].interval_us == -1
    run(service, long(511, 33, 0))
    assert run(service, long(510, 33))[1][0].interval_us == 200_000     # the 5 Hz default
    run(service, long(511, 33, 1000))
    assert run(service, long(510, 33))[1][0].interval_us == 100_000     # clamped to 10 Hz
    assert run(service, long(511, 9999, 1e6))[0] == UNSUPPORTED
    assert run(service, long(510, 245))[1][0].interval_us == -1         # EXTENDED_SYS_STATE: off until asked
    assert run(service, long(511, 245, 1e6))[0] == ACCEPTED
    assert run(service, long(511, 0, 1e5))[0] == DENIED                 # heartbeat stays 1 Hz


def test_fence_enable_sets_the_parameter():
    service = make()
    assert run(service, long(207, 1))[0] == ACCEPTED and service.params["FENCE_ENABLE"] == 1
    assert run(service, long(207, 5), t=0.1)[0] == DENIED


def test_reboot_only_when_disarmed_and_only_if_the_application_can():
    assert run(make(), long(246, 1))[0] == UNSUPPORTED
    calls = []
    service = make(reboot=lambda: calls.append(1))
    assert run(service, long(246, 1))[0] == ACCEPTED and calls == [1]
    armed = stepped_vehicle()
    s2 = make(armed, reboot=lambda: calls.append(2))
    run(s2, long(400, 1))
    armed.step(0.02, armed.nav, healthy_dbw(True))
    assert run(s2, long(246, 1), t=0.1)[0] == DENIED and calls == [1]


def test_position_targets_steer_guided_and_are_ignored_in_other_modes():
    service = make()
    targets = GuidedTargets(service.vehicle)
    msg = mav.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 0b111111111000, round((HOME[0] + 1e-3) * 1e7),
                                                             round(HOME[1] * 1e7), 0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert targets.handle(msg, GCS, 0) == [] and service.vehicle.mode != 15
    run(service, long(176, 1, 15))
    before = service.vehicle.modes[15].target
    targets.handle(msg, GCS, 0.1)
    assert service.vehicle.modes[15].target != before and service.vehicle.modes[15].target[0] > 100


def test_standard_modes_map_to_rover_modes_and_unknown_ones_fail():
    service = make()
    assert run(service, long(262, 5))[0] == ACCEPTED and service.vehicle.mode == 11      # SAFE_RECOVERY: RTL
    assert run(service, long(262, 3), t=0.1)[0] == FAILED                                # no such standard mode here


def test_reboot_that_the_application_cannot_do_is_denied_with_its_reason():
    result, extra = run(make(reboot=lambda: "no --state-dir: parameters and missions would be lost"), long(246, 1))
    assert result == DENIED and "no --state-dir" in extra[0].text


def test_preflight_storage_2_resets_every_parameter_to_its_default_and_persists_it_atomically(tmp_path):
    params = ParamStore(CheckedFile(tmp_path / "params.json"))
    params.set("WP_SPEED", 7.0)
    params.set("SR1_EXTRA1", 2)
    service = make(stepped_vehicle(params))
    result, extra = run(service, long(245, 2))
    assert result == ACCEPTED and "reset" in extra[0].text
    assert params["WP_SPEED"] == 5.0 and params["SR1_EXTRA1"] == -1
    assert ParamStore(CheckedFile(tmp_path / "params.json")).as_dict() == ParamStore().as_dict()   # what a restart finds
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_preflight_storage_read_and_write_are_unsupported_as_in_ardupilot_and_reset_is_refused_armed():
    service = make()
    assert run(service, long(245, 0))[0] == UNSUPPORTED and run(service, long(245, 1), t=0.1)[0] == UNSUPPORTED
    armed = stepped_vehicle()
    s2 = make(armed)
    armed.params.set("WP_SPEED", 7.0, persist=False)
    run(s2, long(400, 1))
    armed.step(0.02, armed.nav, healthy_dbw(True))
    assert armed.armed
    assert run(s2, long(245, 2), t=0.1)[0] == DENIED and armed.params["WP_SPEED"] == 7.0


def test_run_prearm_checks_reports_each_failing_check_or_that_all_passed():
    vehicle = Vehicle(ParamStore(), VesselModel())   # no navigation yet: checks fail
    result, extra = run(make(vehicle), long(401))
    assert result == ACCEPTED and extra and all(m.text.startswith("PreArm:") for m in extra)
    assert all(m.severity == mav.MAV_SEVERITY_CRITICAL for m in extra)
    result, extra = run(make(), long(401))
    assert result == ACCEPTED and [m.text for m in extra] == ["PreArm: all checks passed"]


def test_do_send_banner_says_the_boot_banner_again():
    result, extra = run(make(), long(42428))
    assert result == ACCEPTED and [m.text for m in extra] == [Identity(git_hash="0123456789abcdef").banner]


def test_an_arm_sent_again_right_after_a_failed_wait_is_a_new_request_not_a_retry():
    vehicle = stepped_vehicle()
    service = make(vehicle)
    vehicle.params.set("MARV_ARM_WAIT", 2.0)
    assert run(service, long(400, 1))[0] == IN_PROGRESS
    t, answers = 0.0, []
    while not any(r == FAILED for r, _p in answers):
        t = round(t + 0.1, 3)
        vehicle.step(t, vehicle.nav._replace(t=t), healthy_dbw(False))
        answers += arm_acks(service.tick(t))
    assert t < 3.0   # inside the retry window of the first ARM
    assert run(service, long(400, 1), t=t + 0.1)[0] == IN_PROGRESS   # waits for the operator again
    vehicle.step(t + 0.2, vehicle.nav._replace(t=t + 0.2), healthy_dbw(True))
    assert vehicle.armed and arm_acks(service.tick(t + 0.3)) == [(ACCEPTED, 0)]
