"""marv_autopilot.core.failsafe: detection, priority, actions and reports of the one failsafe manager."""

import pytest

from marv_autopilot.core.failsafe import Action, FailsafeManager, Inputs
from marv_autopilot.core.params import ParamStore

DT = 0.02
OK = Inputs(controlling=True, position_ok=True, needs_position=True)


def manager(**params) -> FailsafeManager:
    store = ParamStore()
    for name, value in params.items():
        store.set(name, value, persist=False)
    return FailsafeManager(store)


def run(m: FailsafeManager, t0: float, seconds: float, inputs: Inputs = OK):
    t, d = t0, None
    while t < t0 + seconds - 1e-9:
        t = round(t + DT, 9)
        d = m.update(t, inputs)
    return t, d


def with_(inputs: Inputs, **changes) -> Inputs:
    return Inputs(**{**{f: getattr(inputs, f) for f in inputs.__slots__}, **changes})


def test_nothing_is_active_while_all_is_well():
    m = manager()
    _, d = run(m, 0.0, 2.0)
    assert d.active == frozenset() and d.action == Action.NONE and not d.zero_throttle and d.texts == ()


def test_a_dbw_failure_cuts_throttle_and_holds_and_reports_entry_and_exit():
    m = manager()
    d = m.update(0.02, with_(OK, dbw_problems=("TCU ER",)))
    assert d.active == {"DBW"} and d.zero_throttle and d.action == Action.HOLD
    assert d.texts == ((2, "Failsafe: DbW failure: TCU ER"),)
    d = m.update(0.04, OK)
    assert d.active == frozenset() and d.cleared == ("DBW",) and d.texts == ((6, "Failsafe cleared: DBW"),)
    assert d.action == Action.NONE     # recovery changes no mode


def test_the_action_is_taken_once_on_entry_not_every_tick():
    m = manager()
    bad = with_(OK, dbw_problems=("NCU NC",))
    assert m.update(0.02, bad).action == Action.HOLD
    assert m.update(0.04, bad).action == Action.NONE
    assert m.update(0.06, bad).zero_throttle


@pytest.mark.parametrize("value,action", [(0, Action.NONE), (1, Action.HOLD), (2, Action.DISARM)])
def test_navigation_loss_takes_fs_ekf_action(value, action):
    m = manager(FS_EKF_ACTION=value)
    d = m.update(0.02, with_(OK, position_ok=False))
    assert d.active == {"EKF"} and d.action == action and not d.zero_throttle


def test_navigation_loss_matters_only_in_modes_that_navigate_but_stays_until_recovered():
    m = manager()
    assert m.update(0.02, with_(OK, position_ok=False, needs_position=False)).active == frozenset()
    m.update(0.04, with_(OK, position_ok=False))
    d = m.update(0.06, with_(OK, position_ok=False, needs_position=False))   # now in HOLD
    assert d.active == {"EKF"}
    assert m.update(0.08, with_(OK, needs_position=False)).cleared == ("EKF",)


@pytest.mark.parametrize("value,action", [(0, Action.NONE), (1, Action.RTL), (2, Action.HOLD)])
def test_a_fence_breach_takes_fence_action_when_the_fence_is_enabled(value, action):
    breach = with_(OK, fence_breach="outside inclusion polygon 1")
    assert manager(FENCE_ACTION=value).update(0.02, breach).active == frozenset()
    d = manager(FENCE_ENABLE=1, FENCE_ACTION=value).update(0.02, breach)
    assert d.active == {"FENCE"} and d.action == action
    assert d.texts == ((2, "Failsafe: fence breach: outside inclusion polygon 1"),)


def test_rtl_without_a_position_is_hold():
    m = manager(FENCE_ENABLE=1, FENCE_ACTION=1, FS_EKF_ACTION=0)
    d = m.update(0.02, with_(OK, position_ok=False, fence_breach="x"))
    assert d.active == {"EKF", "FENCE"} and d.action == Action.HOLD


def test_gcs_loss_needs_a_gcs_seen_first_and_fs_gcs_enable():
    m = manager(FS_GCS_ENABLE=1)
    _, d = run(m, 0.0, 10.0)
    assert d.active == frozenset()      # never saw a GCS: never armed
    m.gcs_heartbeat(10.0)
    t, d = run(m, 10.0, 5.0)
    assert d.active == frozenset()      # 5 s is the timeout, not yet beyond it
    t, d = run(m, t, 0.1)
    assert d.active == {"GCS"} and m.update(t + DT, OK).active == {"GCS"}
    m.gcs_heartbeat(t + 0.04)
    assert m.update(t + 0.04, OK).cleared == ("GCS",)
    off = manager(FS_GCS_ENABLE=0)
    off.gcs_heartbeat(0.0)
    assert run(off, 0.0, 20.0)[1].active == frozenset()


@pytest.mark.parametrize("fs_action,action", [(0, Action.NONE), (1, Action.RTL), (2, Action.HOLD)])
def test_gcs_loss_takes_fs_action(fs_action, action):
    m = manager(FS_GCS_ENABLE=1, FS_ACTION=fs_action, FS_GCS_TIMEOUT=2.0)
    m.gcs_heartbeat(0.0)
    _, d = run(m, 0.0, 2.0)
    d = m.update(2.04, OK)
    assert d.entered == ("GCS",) and d.action == action


def test_fs_gcs_enable_2_continues_in_auto():
    m = manager(FS_GCS_ENABLE=2, FS_GCS_TIMEOUT=2.0)
    m.gcs_heartbeat(0.0)
    d = m.update(2.1, with_(OK, in_auto=True))
    assert d.active == {"GCS"} and d.action == Action.NONE


def test_a_stalled_step_cuts_throttle_at_once_and_recovers_after_keeping_time():
    m = manager()
    t, _ = run(m, 0.0, 1.0)
    t += 0.25                                        # 250 ms without a step
    d = m.update(t, OK)
    assert d.entered == ("LOOP",) and d.zero_throttle and d.texts == ((2, "Failsafe: control loop stalled 250 ms"),)
    t, d = run(m, t, 0.9)
    assert d.active == {"LOOP"} and d.zero_throttle
    t, d = run(m, t, 0.2)
    assert d.active == frozenset() and not d.zero_throttle


def test_the_loop_limit_is_never_shorter_than_a_control_period_and_a_half():
    m = manager(MARV_LOOP_HZ=10, MARV_FS_LOOP_S=0.03)
    assert m.loop_limit() == pytest.approx(0.15)
    m.update(0.0, OK)
    assert m.update(0.1, OK).active == frozenset()


def test_nothing_acts_once_the_operator_has_taken_over():
    m = manager(FENCE_ENABLE=1)
    released = with_(OK, controlling=False, position_ok=False, dbw_problems=("NCU NC",), fence_breach="x")
    d = m.update(0.02, released)
    assert d.action == Action.NONE and "DBW" not in d.active
    d = m.update(0.5, released)                      # a gap while not in control is no stall
    assert "LOOP" not in d.active


def test_the_highest_priority_failsafe_decides_the_action():
    m = manager(FENCE_ENABLE=1, FENCE_ACTION=1, FS_EKF_ACTION=1, FS_GCS_ENABLE=1, FS_ACTION=1)
    m.gcs_heartbeat(0.0)
    d = m.update(6.0, with_(OK, fence_breach="x"))
    assert d.active == {"FENCE", "GCS"} and d.action == Action.RTL
    d = m.update(6.02, with_(OK, fence_breach="x", dbw_problems=("TCU ER",)))
    assert d.entered == ("DBW",) and d.action == Action.HOLD
    d = m.update(6.04, with_(OK, fence_breach="x", dbw_problems=("TCU ER",), position_ok=False))
    assert d.entered == ("EKF",) and d.action == Action.HOLD


def test_a_lower_priority_failsafe_entering_under_a_higher_one_repeats_the_higher_action():
    m = manager(FS_GCS_ENABLE=1, FS_ACTION=1)
    m.gcs_heartbeat(0.0)
    t, _ = run(m, 0.0, 5.0, with_(OK, dbw_problems=("NCU NC",)))
    d = m.update(t + DT, with_(OK, dbw_problems=("NCU NC",)))
    assert d.entered == ("GCS",) and d.action == Action.HOLD    # not RTL: the DbW failure ranks higher


def test_the_first_step_in_control_after_a_pause_out_of_control_is_no_stall():
    m = manager()
    m.update(0.0, with_(OK, controlling=False))
    assert m.update(5.0, OK).active == frozenset()       # no commands were flowing before
    assert m.update(5.3, OK).active == {"LOOP"}
