"""The INS trust decision: hysteresis on evidence, and never faster than the model allows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.estimation.trust import SpeedBound, TrustLatch
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.files.segments import REVERSE_DEADBAND_PCT, load_segment
from marv_autopilot.tools.estimator_replay import THROTTLE_HOLD_S, run_segment
from marv_autopilot.wire import sbgecom as sbg
from tests.support import SEA_TRIALS
from tests.test_estimation import fly


def flicker(t: float, log):
    """An INS whose position, all flags good, sits alternately just over and just under the
    innovation threshold (3 m off the raw GNSS is EST_INNOV_MAX here) from 10 s to 50 s."""
    if isinstance(log, sbg.EkfNav) and 10.0 <= t < 50.0:
        off = 3.6 if int(t / 4.0) % 2 == 0 else 2.4
        return dataclasses.replace(log, lat=log.lat + off / 111_320.0)
    return log


def test_an_ins_flickering_around_the_innovation_threshold_causes_one_switch_to_the_fallback():
    _, nav = fly(70.0, raw_gnss=True, tamper=flicker)
    sources = [src for _, src, _ in nav.status.switches]
    assert sources == ["INS", "EKF", "INS"]
    assert nav.status.switches[1][2] == "INS innovation check failed"
    # back only once it has been consistent for EST_RECOVER_S after the flicker ended
    assert nav.status.switches[2][0] == pytest.approx(50.0 + 3.0, abs=1.5)


def test_without_the_hysteresis_band_the_same_flicker_flaps():
    params = ParamStore()
    params.set("EST_INNOV_OK", 3.0, persist=False)      # consistent = merely under EST_INNOV_MAX
    params.set("EST_RECOVER_S", 0.5, persist=False)
    _, nav = fly(70.0, raw_gnss=True, tamper=flicker, params=params)
    assert sum(src == "EKF" for _, src, _ in nav.status.switches) > 1


def runaway(start: float, accel: float):
    """dev_0923_vastervik_sok_auto with its INS velocity ramping away from ``start`` at ``accel``
    (m/s^2, north), the position following it, solution mode 4, HVP 111 and GNSS "used" (velocity)
    throughout: the seed's blind spot, which no flag shows. GNSS is out meanwhile: no raw fixes
    (the replay sends its stand-ins only while the INS flags GNSS position in use)."""
    seg = load_segment(SEA_TRIALS / "dev_0923_vastervik_sok_auto.csv")
    t = seg.t
    ramp = np.clip(t - start, 0.0, None)
    frame = LocalFrame(seg["lat"][0], seg["lon"][0])
    cols = dict(seg.columns)
    cols["vel_n"] = seg["vel_n"] + accel * ramp
    north, east = np.array([frame.to_ned(a, b) for a, b in zip(seg["lat"], seg["lon"])]).T
    moved = np.array([frame.to_geodetic(n, e) for n, e in zip(north + 0.5 * accel * ramp**2, east)])
    cols["lat"], cols["lon"] = moved[:, 0], moved[:, 1]
    cols["gps1_pos_used"] = np.where(t >= start, 0.0, seg["gps1_pos_used"])
    cols["gps1_vel_used"] = np.where(t >= start, 1.0, seg["gps1_vel_used"])
    assert np.all(cols["ekf_solution_mode"][t >= start] == 4)
    return dataclasses.replace(seg, columns=cols)


@pytest.mark.parametrize("accel", [0.2, 1.0])
def test_an_ins_velocity_that_runs_away_in_mode_4_is_caught_by_the_speed_bound_and_never_published(accel):
    healthy = run_segment(load_segment(SEA_TRIALS / "dev_0923_vastervik_sok_auto.csv"), ParamStore(), THESIS_MODEL)
    assert healthy["source_switches"] == 0 and healthy["speed_over_bound_max_mps"] < -0.5
    result = run_segment(runaway(40.0, accel), ParamStore(), THESIS_MODEL)
    assert result["speed_over_bound_max_mps"] <= 1e-9          # the published speed stays within the bound
    assert result["max_speed_mps"] < 16.0                       # the real event published 22 m/s
    (t0, first), (t1, second) = result["switches"]              # one switch to the fallback, and it stays there
    assert (t0, first, second) == (0.0, "INS", "EKF")
    assert 40.0 < t1 < 40.0 + 10.0 / accel                      # before the INS is 10 m/s too fast


def test_a_relapse_soon_after_a_return_doubles_the_consistent_time_asked_for():
    latch = TrustLatch()
    assert latch.step(0.0, "", True, 3.0, first=True)            # the first trust waits for nothing
    latch.step(10.0, "INS solution mode 2", True, 3.0)
    latch.step(10.5, "", True, 3.0)                               # consistent from here
    assert not latch.step(13.0, "", True, 3.0) and latch.step(13.5, "", True, 3.0)   # after 3 s
    latch.step(20.0, "INS solution mode 2", True, 3.0)           # 6.5 s after the return: the same event
    assert latch.wait_s_factor == 2.0
    latch.step(21.0, "", True, 3.0)
    assert not latch.step(26.5, "", True, 3.0) and latch.step(27.0, "", True, 3.0)    # after 6 s
    latch.step(100.0, "INS solution mode 2", True, 3.0)          # long after: a new event
    assert latch.wait_s_factor == 1.0


def test_inside_the_hysteresis_band_the_ins_neither_fails_nor_counts_as_consistent():
    latch = TrustLatch()
    latch.step(0.0, "", True, 3.0, first=True)
    assert latch.step(1.0, "", False, 3.0) is False and latch.trusted      # trusted stays trusted
    latch.step(2.0, "INS innovation check failed", False, 3.0)
    assert not any(latch.step(2.0 + k, "", False, 3.0) for k in range(20)) and not latch.trusted


@pytest.mark.parametrize("name", sorted(p.stem for p in SEA_TRIALS.glob("*.csv")))
def test_no_logged_run_is_faster_than_the_bound_the_model_gives_its_throttle(name):
    """The logged INS (ground truth here) against the bound, as the replay feeds it: no false alarm."""
    seg = load_segment(SEA_TRIALS / f"{name}.csv")
    params = ParamStore()
    bound, thr, rev = SpeedBound(THESIS_MODEL), seg["throttle_cmd"], seg["reverse_lever"]
    worst, held, held_t = -np.inf, 0.0, -np.inf
    for i, t in enumerate(seg.t):
        if np.isfinite(thr[i]):
            held, held_t = thr[i], t
        if t - held_t > THROTTLE_HOLD_S:
            bound.forget()
            continue
        if np.isfinite(seg["sog"][i]):
            bound.anchor(t, seg["sog"][i])
        bound.step(t, held, rev[i] > REVERSE_DEADBAND_PCT, params["EST_BOUND_K"])
        if np.isfinite(seg["sog"][i]):
            worst = max(worst, seg["sog"][i] - bound.limit(params["EST_BOUND_MRG"]))
    assert worst < -0.5
