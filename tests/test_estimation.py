"""The navigator: INS trust, switching to the fallback EKF and back, and `marv estimate`."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from marv_autopilot.core.estimation.navigator import Navigator
from marv_autopilot.core.model import THESIS_MODEL
from marv_autopilot.core.params import ParamStore
from marv_autopilot.core.types import ActuatorCommand, NavSource
from marv_autopilot.files.modelfile import load_model
from marv_autopilot.wire import sbgecom as sbg
from sitl.dynamics import VesselSim
from sitl.ins import InsSimulator

REF = (57.671382, 11.848504)
from tests.support import SEA_TRIALS

SEGMENTS = SEA_TRIALS


def fly(seconds: float, faults: str = "", raw_gnss: bool = False, tamper=None, steering: float = 0.0,
        params: ParamStore | None = None):
    """The real chain: simulated hull -> simulated INS bytes -> parser -> navigator, at 50 Hz."""
    sim = VesselSim(THESIS_MODEL, nu=(6.0, 0.0, 0.0))
    ins = InsSimulator(3, *REF, faults=faults, raw_gnss=raw_gnss)
    parser = sbg.SbgParser()
    nav = Navigator(params or ParamStore(), THESIS_MODEL, *REF)
    cmd = ActuatorCommand(30.0, steering)
    rows = []
    for k in range(int(seconds * 50)):
        t = k * 0.02
        sim.step(cmd.throttle_pct, cmd.steering_deg)
        sim.step(cmd.throttle_pct, cmd.steering_deg)
        (n, e, psi), (u, v, r), (ud, vd, rd) = sim.eta, sim.nu, sim.nu_dot
        for log in parser.feed(ins.step(t, n, e, psi, u, v, r, ud, vd, rd)):
            nav.handle(tamper(t, log) if tamper else log, t)
        nav.command(t, cmd)
        rows.append((t, nav.update(t), (n, e, psi, u)))
    return rows, nav


def error(row) -> float:
    _, s, (n, e, _, _) = row
    return math.hypot(s.north - n, s.east - e)


def max_step_change(rows) -> float:
    """Largest tick-to-tick change of the estimate error: a jump in the published state shows here."""
    errs = [(s.north - n, s.east - e) for _, s, (n, e, _, _) in rows if s is not None]
    return max(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(errs, errs[1:]))


def test_a_healthy_ins_is_trusted_and_published_at_the_centre_of_mass():
    rows, nav = fly(20.0)
    assert nav.status.source == NavSource.INS and nav.status.ins_trusted
    assert nav.status.solution_mode == 4 and nav.status.hvp == 111
    assert max(error(r) for r in rows[10:]) < 1.5  # INS noise (0.3 m Gauss-Markov) and nothing else
    _, s, (_, _, psi, u) = rows[-1]
    assert abs(s.psi - psi) < 0.01 and s.u == pytest.approx(u, abs=0.15)


def test_degraded_solution_mode_switches_to_the_ekf_and_back_without_a_jump():
    rows, nav = fly(60.0, faults="degrade@10s+30s")
    assert [src for _, src, _ in nav.status.switches] == ["INS", "EKF", "INS"]
    t_ekf, t_ins = nav.status.switches[1][0], nav.status.switches[2][0]
    assert t_ekf == pytest.approx(10.0, abs=0.1)
    assert t_ins == pytest.approx(40.0 + 3.0, abs=0.2)  # EST_RECOVER_S of good data first
    events = nav.drain_events()
    assert events[1].startswith("Nav: EKF (INS solution mode 2)") and events[2] == "Nav: INS (INS trusted)"
    assert max_step_change(rows) < 0.35
    assert max(error(r) for r in rows if 10 <= r[0] < 40) < 10.0  # dead reckoning on heading and model


def test_gnss_outage_with_mode_4_kept_is_caught_by_the_aiding_flags():
    rows, nav = fly(40.0, faults="gnss_outage@10s+20s")
    assert nav.status.switches[1][1] == "EKF"
    assert nav.status.switches[1][2] == "INS without GNSS aiding"
    assert 10.0 + 3.0 <= nav.status.switches[1][0] <= 10.0 + 3.0 + 2.0 + 0.1  # used bits hold 3 s, EST_AID_TMO 2 s
    mid = [s for t, s, _ in rows if 20 <= t < 30]
    assert all(s.source == NavSource.EKF for s in mid)
    assert nav.status.solution_mode == 4


def _jump(t, log):
    """An INS that jumps 40 m north for 10 s while all its flags stay good."""
    if isinstance(log, sbg.EkfNav) and 20.0 <= t < 30.0:
        return dataclasses.replace(log, lat=log.lat + 40.0 / 111_000)
    return log


def test_a_position_jump_with_valid_flags_is_caught_by_the_innovation_check_at_once():
    rows, nav = fly(24.0, tamper=_jump)
    sw = nav.status.switches
    assert sw[1][1] == "EKF" and sw[1][2] == "INS innovation check failed"
    assert 20.0 <= sw[1][0] < 20.1  # a jump of many sigmas is acted on before it is published
    assert max(error(r) for r in rows if 19 <= r[0] < 23) < 2.0
    assert max_step_change(rows) < 0.35


def test_with_raw_gnss_a_jumped_ins_stays_distrusted_until_it_agrees_again():
    rows, nav = fly(45.0, raw_gnss=True, tamper=_jump)
    sw = nav.status.switches
    assert [x[1] for x in sw] == ["INS", "EKF", "INS"]
    assert 20.0 <= sw[1][0] < 20.1 and 30.0 < sw[2][0] < 36.0
    assert max(error(r) for r in rows if 20 <= r[0] < 30) < 3.0
    assert max_step_change(rows) < 0.35


def test_frozen_ins_output_is_not_trusted():
    rows, nav = fly(30.0, faults="frozen@10s+10s")
    assert nav.status.switches[1][1:] == ("EKF", "INS output frozen")
    assert nav.status.switches[1][0] == pytest.approx(10.3, abs=0.1)
    assert max(error(r) for r in rows if 10 <= r[0] < 20) < 5.0


def test_raw_gnss_keeps_the_fallback_within_three_metres_while_the_ins_is_degraded():
    rows, nav = fly(50.0, faults="degrade@10s+30s", raw_gnss=True, steering=-5.0)
    during = [error(r) for r in rows if 12 <= r[0] < 40]
    assert all(s.source == NavSource.EKF for t, s, _ in rows if 12 <= t < 40)
    assert max(during) < 3.0
    assert nav.status.gnss_fix_type == 3 and nav.status.gnss_num_sv == 14


def test_invalid_heading_is_not_trusted_and_the_fallback_steers_by_gnss_heading():
    rows, nav = fly(40.0, faults="heading_invalid@10s+20s", steering=-5.0)
    assert nav.status.switches[1][1:] == ("EKF", "INS HVP 11")
    hdg = [abs((s.psi - psi + math.pi) % (2 * math.pi) - math.pi) for t, s, (_, _, psi, _) in rows if 12 <= t < 30]
    assert max(hdg) < math.radians(2.0)


def test_a_non_finite_ins_solution_is_refused_without_crashing():
    def nan(t, log):
        if isinstance(log, sbg.EkfNav) and t >= 10.0:
            return dataclasses.replace(log, lat=math.nan)
        return log

    rows, nav = fly(15.0, tamper=nan)
    assert nav.status.switches[-1][1:] == ("EKF", "INS data not finite")
    assert all(math.isfinite(s.north) for _, s, _ in rows if s)


def test_no_ins_data_means_no_state_and_then_a_stale_ins_means_the_fallback():
    nav = Navigator(ParamStore(), THESIS_MODEL, *REF)
    assert nav.update(0.0) is None and nav.status.ins_reason == "no INS data"
    rows, nav = fly(10.0)
    nav.update(10.5)
    assert nav.status.source == NavSource.EKF and nav.status.ins_reason == "INS data stale"


def test_the_reference_must_be_a_real_position():
    with pytest.raises(ValueError, match="not a valid latitude"):
        Navigator(ParamStore(), THESIS_MODEL, math.nan, 11.0)
    nav = Navigator(ParamStore(), THESIS_MODEL, *REF)
    with pytest.raises(ValueError):
        nav.set_reference(91.0, 0.0)


@pytest.mark.slow
def test_marv_estimate_runs_on_a_shipped_segment_and_reports_the_drift():
    seg = SEGMENTS / "dev_0923_vastervik_sok_auto.csv"
    out = subprocess.run([sys.executable, "-m", "marv_autopilot.cli", "estimate", str(seg),
                          "--gnss-outage", "45:30", "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("position_rms_m", "position_max_m", "heading_rms_deg", "drift_at_10s_m", "drift_at_30s_m",
                "drift_end_m", "switches", "max_speed_mps"):
        assert key in result
    assert result["position_rms_m"] < 3.0 and result["heading_rms_deg"] < 2.0
    assert result["drift_at_10s_m"] < result["drift_at_30s_m"] < 30.0
    assert [s[1] for s in result["switches"]] == ["INS", "EKF", "INS"]
    assert 45.0 < result["switches"][1][0] < 46.0
    assert result["max_speed_mps"] < 10.0


@pytest.mark.slow
def test_marv_estimate_refuses_a_malformed_outage_with_a_clear_error():
    seg = SEGMENTS / "dev_0720_heading_test_auto.csv"
    out = subprocess.run([sys.executable, "-m", "marv_autopilot.cli", "estimate", str(seg),
                          "--gnss-outage", "ten:30"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "START:DURATION" in out.stderr


def test_a_segment_whose_own_ins_degrades_is_handled_like_the_real_thing():
    from marv_autopilot.files.segments import load_segment
    from marv_autopilot.tools.estimator_replay import run_segment

    seg = load_segment(SEGMENTS / "dev_0720_heading_test_auto.csv")
    t = seg.t
    seg.columns["hvp_status"] = seg["hvp_status"].copy()
    seg.columns["hvp_status"][(t >= 10.0) & (t < 20.0)] = 110  # the INS flags its position invalid
    result = run_segment(seg, ParamStore(), THESIS_MODEL)
    assert [s[1] for s in result["switches"]] == ["INS", "EKF", "INS"]
    assert result["switches"][1][0] == pytest.approx(10.0, abs=0.06)
    assert result["switches"][2][0] == pytest.approx(23.0, abs=0.1)
    assert result["published_position_max_m"] < 3.0  # GNSS fixes kept the fallback on track


def test_outage_windows_are_validated():
    from marv_autopilot.tools.estimator_replay import Outage

    assert Outage.parse("40:30") == Outage(40.0, 30.0)
    for bad in ("40", "40:-1", "nan:3", "a:b"):
        with pytest.raises(ValueError, match="outage"):
            Outage.parse(bad)


def test_non_finite_accuracies_and_gnss_fields_fall_back_to_the_floors():
    def spoil(t, log):
        if isinstance(log, sbg.EkfNav):
            return dataclasses.replace(log, velocity_std=(math.nan, math.inf, 0.0), position_std=(math.nan,) * 3)
        if isinstance(log, sbg.EkfEuler):
            return dataclasses.replace(log, yaw_std=math.nan)
        if isinstance(log, sbg.Gps1Pos):
            return dataclasses.replace(log, position_acc=(math.nan, -1.0, 0.0))
        if isinstance(log, sbg.Gps1Hdt) and t > 5.0:
            return dataclasses.replace(log, heading_deg=math.nan)
        return log

    rows, nav = fly(15.0, raw_gnss=True, tamper=spoil)
    assert nav.status.source == NavSource.INS
    assert all(math.isfinite(s.north) and math.isfinite(s.pos_sigma_m) for _, s, _ in rows)
    assert math.isfinite(nav.status.pos_sigma_m) and max(error(r) for r in rows[10:]) < 1.5


def test_a_new_reference_moves_the_local_frame_but_not_the_boat():
    rows, nav = fly(10.0, faults="degrade@5s+30s")
    before = rows[-1][1]
    assert before.source == NavSource.EKF
    nav.set_reference(REF[0] + 100.0 / 111_320, REF[1])
    after = nav.update(10.0)
    assert after.lat == pytest.approx(before.lat, abs=1e-6) and after.lon == pytest.approx(before.lon, abs=1e-6)
    assert after.north == pytest.approx(before.north - 100.0, abs=1.0)


# --- dead reckoning on the sea trials, with either vessel model ----------------------------------
REPO = Path(__file__).resolve().parents[1]
FITTED = REPO / "params" / "marv_fitted.yaml"


@pytest.mark.slow
@pytest.mark.parametrize("model_file", [None, FITTED], ids=["thesis", "fitted"])
def test_a_30_s_gnss_outage_at_8_m_s_drifts_under_10_m_with_either_model_and_within_the_claimed_sigma(model_file):
    # dev_0623_turning_fast from 10 s: a starboard circle at 7.7 m/s, heading, IMU and commands only
    cmd = [sys.executable, "-m", "marv_autopilot.cli", "estimate", str(SEGMENTS / "dev_0623_turning_fast.csv"),
           "--end", "40", "--gnss-outage", "10:30", "--json"]
    out = subprocess.run(cmd + (["--model", str(model_file)] if model_file else []),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert 7.0 < result["outage_mean_speed_mps"] < 9.0
    assert result["tracking_before_outage_max_m"] < 3.0
    assert result["drift_at_10s_m"] < 4.0 and result["drift_at_30s_m"] < 10.0
    # the failsafe acts on the claimed sigma: dead reckoning must not claim better than it does
    assert result["drift_at_30s_m"] < 2.0 * result["sigma_at_30s_m"]
    assert result["sigma_at_10s_m"] < result["sigma_at_30s_m"] < 20.0


def _turning_ekf(model):
    from marv_autopilot.core.estimation.ekf import FallbackEkf

    ekf = FallbackEkf(model)
    ekf.initialise(0.0, 0.0, 0.3, 8.0, -1.0, 0.3)
    return ekf


@pytest.mark.parametrize("sway", [dict(y1=0.0, y0=1.0, k_sway=0.0), dict(y1=3000.0, y0=500.0), {}],
                         ids=["undamped", "stiff", "thesis"])
def test_sway_stays_physical_in_a_long_turn_whatever_the_models_sway_damping(sway):
    # the fitted model's sway is nearly undamped; the centripetal term once drove it to 10 m/s
    ekf = _turning_ekf(THESIS_MODEL.with_(**sway))
    cmd = ActuatorCommand(55.0, -12.0)
    for _ in range(600):
        ekf.predict(0.05, cmd, (0.5, 0.08), 1.13)
        assert abs(ekf.x[4]) < 4.0 and 0.0 < ekf.x[3] < 20.0
    assert ekf.x[4] < 0.0   # turning to starboard, the hull slips outward (to port), as logged


@pytest.mark.parametrize("dt", [0.2, 0.13, 0.05, 0.2000000001, 1.3])
def test_a_prediction_in_sub_steps_is_the_same_as_one_call_per_step(dt):
    """predict(dt, max_step=h) is the navigator's loop of single Euler steps, to the last bit."""
    import numpy as np

    cmd, imu = ActuatorCommand(45.0, 10.0), (0.8, 0.06)
    one, many = _turning_ekf(THESIS_MODEL), _turning_ekf(THESIS_MODEL)
    one.predict(dt, cmd, imu, 1.13, max_step=0.05)
    left = dt
    while left > 1e-9:
        step = min(left, 0.05)
        many.predict(step, cmd, imu, 1.13)
        left -= step
    for a, b in ((one.kf.x, many.kf.x), (one.kf.P, many.kf.P), (one.kf.F, many.kf.F)):
        assert np.array_equal(a, b)
    assert one.unaided_s == many.unaided_s


def test_dead_reckoning_brakes_on_the_reverse_lever_as_the_models_bucket_does():
    """The fitted bucket slows a boat running ahead at 8 m/s in seconds; a model without one
    sees the jet idle, and the hull coasts."""
    fitted = load_model(FITTED)
    speeds = {}
    for name, model in (("bucket", fitted), ("none", fitted.with_(k_rev=0.0))):
        ekf = _turning_ekf(model)
        for _ in range(40):
            ekf.predict(0.05, ActuatorCommand(40.0, 4.0, reverse_pct=99.0), None, 1.13)
        speeds[name] = ekf.x[3]
    assert speeds["bucket"] < speeds["none"] - 1.5


def test_going_astern_the_sway_follows_the_turn_about_the_stern_not_the_drift_law_learnt_ahead():
    """Reversing slowly with the bucket down (dev_2022_reverse) the boat swings about its stern:
    v = 1.5 r at the reference point fits the run (RMS 0.43 m/s), the drift law v = (k_b r + b_v) u
    0.53 with a k_b of -1.7, and no law proportional to u can give the sway of a turn at u ~ 0.
    The drift angle b_v = 0.37 the run's straight reversing taught the filter said -0.1 m/s
    through the turn that followed, where the boat swayed +0.85."""
    from marv_autopilot.core.estimation.ekf import BV, KB, FallbackEkf

    ekf = FallbackEkf(THESIS_MODEL)
    ekf.initialise(0.0, 0.0, 0.3, -0.7, 0.0, 0.22)
    ekf.kf.x[BV, 0], ekf.kf.x[KB, 0] = 0.37, -1.0   # b_v and k_b as that run's first 10 s left them
    for _ in range(30):
        ekf.predict(0.05, ActuatorCommand(0.0, 0.0, reverse_pct=60.0), (0.0, 0.0), 1.13)
        ekf.update_gyro(0.22)
    u, v, r = ekf.x[3:6]
    assert u < -0.3
    assert v == pytest.approx(THESIS_MODEL.l_nozzle * r, abs=0.03)


@pytest.mark.parametrize("model_file", [None, FITTED], ids=["thesis", "fitted"])
@pytest.mark.parametrize("imu, imu_y", [(None, None), ((0.8, 0.06), None), ((0.8, 0.06), (2.1, 0.15, 0.2))],
                         ids=["model", "imu", "imu-lateral"])
@pytest.mark.parametrize("reverse, u0", [(0.0, 8.0), (60.0, 8.0), (60.0, -0.8)], ids=["ahead", "bucket", "astern"])
def test_the_prediction_jacobian_is_the_derivative_of_the_prediction(model_file, imu, imu_y, reverse, u0):
    import numpy as np

    model = load_model(model_file) if model_file else THESIS_MODEL
    cmd, dt = ActuatorCommand(45.0, 10.0, reverse_pct=reverse), 0.05
    ekf = _turning_ekf(model)
    ekf.kf.x[3, 0] = u0
    # learnt biases and a model surge off the kinematic one, so that their columns count
    ekf.kf.x[6:, 0] = (0.01, 0.05, 0.1, -0.05, -0.4, float(ekf.x[3]) - 0.7)
    x0 = ekf.x.copy()
    ekf.predict(dt, cmd, imu, 1.13, imu_y=imu_y)
    F, x1 = ekf.kf.F.copy(), ekf.x.copy()
    numeric = np.zeros_like(F)
    for j in range(len(x0)):
        h = 1e-5
        probe = _turning_ekf(model)
        probe.kf.x = (x0 + np.eye(len(x0))[j] * h)[:, None]
        probe.predict(dt, cmd, imu, 1.13, imu_y=imu_y)
        numeric[:, j] = (probe.x - x1) / h
    assert np.allclose(F, numeric, atol=2e-3 * dt, rtol=1e-2)


def test_parameters_set_on_the_store_mid_run_apply_at_the_next_update():
    """The navigator keeps a copy of the values it reads every tick; the store's listener keeps it current."""
    params = ParamStore()
    sim = VesselSim(THESIS_MODEL, nu=(6.0, 0.0, 0.0))
    ins, parser = InsSimulator(3, *REF), sbg.SbgParser()
    nav = Navigator(params, THESIS_MODEL, *REF)
    cmd = ActuatorCommand(30.0, 0.0)
    for k in range(500):
        t = k * 0.02
        if k == 400:
            params.set("EST_SPEED_MAX", 3.0, persist=False)   # the boat runs at ~6 m/s
            params.set("EST_GATE", 7.0, persist=False)
        sim.step(cmd.throttle_pct, cmd.steering_deg)
        sim.step(cmd.throttle_pct, cmd.steering_deg)
        (n, e, psi), (u, v, r), (ud, vd, rd) = sim.eta, sim.nu, sim.nu_dot
        for log in parser.feed(ins.step(t, n, e, psi, u, v, r, ud, vd, rd)):
            nav.handle(log, t)
        nav.command(t, cmd)
        nav.update(t)
        if k == 399:
            assert nav.status.ins_trusted and nav.ekf.noise.gate_sigma == 5.0
        if k == 400:
            assert not nav.status.ins_trusted and nav.status.ins_reason == "INS speed implausible"
            assert nav.ekf.noise.gate_sigma == 7.0
