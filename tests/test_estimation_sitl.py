"""The whole SITL flies through a 30 s INS degradation on the estimator's fallback, and through wind and waves on the INS."""

from __future__ import annotations

import math

import pytest

from marv_autopilot.app.sitl_runner import Sitl, SitlOptions
from marv_autopilot.core.events import StatusText
from marv_autopilot.core.params import ParamStore

pytestmark = pytest.mark.slow


@pytest.mark.timeout(120)
def test_a_mission_keeps_to_its_leg_through_a_30_s_ins_degradation_and_recovers_without_a_jump():
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=120.0, mavlink=[], ins_faults=["degrade@60s+30s"]))
    try:
        errors, steps, last = [], [], None
        while not sitl.done():
            sitl.step()
            nav = sitl.vehicle.nav
            if nav is None or (errors and nav.t == errors[-1][0]):
                continue  # one sample per control tick
            north, east, _ = sitl.vessel.eta
            err = (nav.north - north, nav.east - east)
            if last is not None:
                steps.append(math.hypot(err[0] - last[0], err[1] - last[1]))
            last = err
            errors.append((nav.t, math.hypot(*err)))
        report = sitl.report()
        switches = sitl.stack.navigator.status.switches
    finally:
        sitl.close()
    assert [(round(t), src) for t, src, _ in switches] == [(0, "INS"), (60, "EKF"), (93, "INS")]
    assert switches[1][2] == "INS solution mode 2"
    # the boat stays on its leg: cross-track (true position against the leg) within 3 m throughout
    assert report["xte_max_m"] < 3.0
    # the fallback's own position error while it flies the boat, and no jump at either switch
    assert max(e for t, e in errors if 60 <= t < 93) < 10.0
    assert max(steps) < 0.5


@pytest.mark.timeout(180)
def test_in_12_m_s_wind_and_1_m_waves_the_ins_is_never_distrusted_and_no_switch_is_reported():
    sitl = Sitl(SitlOptions(auto=True, speedup=0, duration=150.0, seed=3, mavlink=[],
                            wind=(12.0, 45.0), waves=(1.0, 4.0, 45.0)))
    texts, worst = [], 0.0
    sitl.stack.event_sink = lambda events: texts.extend(e.text for e in events if isinstance(e, StatusText))
    try:
        while not sitl.done():
            sitl.step()
            worst = max(worst, sitl.stack.navigator.status.innovation)
        switches = sitl.stack.navigator.status.switches
    finally:
        sitl.close()
    assert [src for _, src, _ in switches] == ["INS"]
    assert [text for text in texts if text.startswith("Nav:")] == ["Nav: INS (INS trusted)"]
    # and not by a hair: the evidence stays under the consistency threshold throughout
    assert worst < ParamStore()["EST_INNOV_OK"]
