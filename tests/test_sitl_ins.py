"""The simulated INS: rates, lever arms, status words and scripted faults, through the real parser."""

from __future__ import annotations

import math
import time
from collections import Counter

import pymap3d
import pytest

from marv_autopilot.core.installation import MARV_GNSS1_POSITION, MARV_IMU_POSITION
from marv_autopilot.wire import sbgecom as sbg
from sitl.ins import InsSimulator, parse_faults

REF = (57.7, 11.8)


def run(seconds: float, dt: float = 0.01, psi: float = 0.5, u: float = 5.0, r: float = 0.0, **kw):
    """Straight (or steadily turning) run; returns [(t, log)] as parsed and the parser."""
    ins = InsSimulator(7, *REF, **kw)
    parser = sbg.SbgParser()
    out = []
    n = e = 0.0
    for k in range(int(round(seconds / dt))):
        t = k * dt
        heading = psi + r * t
        n += u * math.cos(heading) * dt
        e += u * math.sin(heading) * dt
        out += [(t, log) for log in parser.feed(ins.step(t, n, e, heading, u, 0.0, r, 0.0, 0.0, 0.0))]
    return out, parser


def count(logs) -> Counter:
    return Counter(type(x).__name__ for _, x in logs)


def test_rates_are_marvs_configuration_without_raw_gnss_by_default():
    logs, parser = run(10.0)
    c = count(logs)
    assert c["EkfNav"] == c["EkfEuler"] == c["ImuData"] == 500
    assert c["Status"] == 10 and c["Gps1Hdt"] == c["UtcTime"] == 50
    assert "Gps1Pos" not in c and "Gps1Vel" not in c
    assert parser.crc_errors == 0 and parser.dropped_bytes == 0


def test_raw_gnss_adds_position_and_velocity_at_the_gnss_rate():
    logs, _ = run(4.0, raw_gnss=True, gnss_hz=10.0)
    c = count(logs)
    assert c["Gps1Pos"] == c["Gps1Vel"] == 40 and all(x.valid for _, x in logs if isinstance(x, sbg.Gps1Pos))


def test_the_ekf_solution_is_reported_at_the_imu_lever_arm_with_nominal_status():
    logs, _ = run(2.0, psi=1.0, u=0.0, pos_noise_m=0.0, vel_noise_mps=0.0)
    nav = [x for _, x in logs if isinstance(x, sbg.EkfNav)][-1]
    n, e, _ = pymap3d.geodetic2ned(nav.lat, nav.lon, 0.0, *REF, 0.0)
    lx, ly = MARV_IMU_POSITION
    assert n == pytest.approx(math.cos(1.0) * lx - math.sin(1.0) * ly, abs=1e-3)
    assert e == pytest.approx(math.sin(1.0) * lx + math.cos(1.0) * ly, abs=1e-3)
    assert sbg.solution_mode(nav.status) == 4 and sbg.hvp(nav.status) == 111
    assert nav.status & sbg.EKF_GPS1_POS_USED and nav.status & sbg.EKF_GPS1_HDT_USED


def test_the_imu_reports_yaw_rate_with_its_bias_and_gravity_on_z():
    logs, _ = run(2.0, r=0.2, gyro_noise=0.0, accel_noise=0.0)
    imu = [x for _, x in logs if isinstance(x, sbg.ImuData)][-1]
    assert imu.gyro[2] == pytest.approx(0.2 + 0.001, abs=1e-6)
    assert imu.accel[1] == pytest.approx(0.2 * 5.0, abs=1e-5)  # centripetal r u
    assert imu.accel[2] == pytest.approx(-9.80665, abs=1e-5)


def test_degrade_fault_drops_to_ahrs_with_hvp_100_for_its_window():
    logs, _ = run(6.0, faults="degrade@2s+2s")
    modes = {(round(t, 2) >= 2 and round(t, 2) < 4): set() for t, _ in logs}
    for t, x in logs:
        if isinstance(x, sbg.EkfNav):
            modes[2 <= round(t, 2) < 4].add((sbg.solution_mode(x.status), sbg.hvp(x.status)))
    assert modes[True] == {(2, 100)} and modes[False] == {(4, 111)}


def test_gnss_outage_keeps_mode_4_drops_the_used_bits_after_3_s_and_lets_velocity_drift():
    logs, _ = run(40.0, dt=0.02, faults="gnss_outage@5s+30s", vel_noise_mps=0.0)
    navs = [(t, x) for t, x in logs if isinstance(x, sbg.EkfNav)]
    inside = [x for t, x in navs if 9 <= t < 35]
    assert all(sbg.solution_mode(x.status) == 4 for x in inside)
    assert all(not x.status & sbg.EKF_GNSS_AIDING for x in inside)
    assert all(x.status & sbg.EKF_GPS1_POS_USED for t, x in navs if 5 <= t < 7.7)  # held 3 s after the 4.8 s epoch
    assert not [x for t, x in logs if isinstance(x, sbg.Gps1Hdt) and 5 <= t < 35]
    speed = [math.hypot(*x.velocity[:2]) for t, x in navs if 30 <= t < 35]
    assert min(speed) > 5.0 + 3.0  # drifted by > 3 m/s while still claiming a nav solution
    assert all(x.status & sbg.EKF_GPS1_POS_USED for t, x in navs if t > 35 + 0.3)


def test_heading_invalid_clears_the_heading_bit_and_the_hdt_solution():
    logs, _ = run(5.0, faults="heading_invalid@1s+2s")
    inside = [x for t, x in logs if 1.1 <= t < 3 and isinstance(x, (sbg.EkfNav, sbg.Gps1Hdt))]
    assert all(sbg.hvp(x.status) == 11 for x in inside if isinstance(x, sbg.EkfNav))
    assert all(not x.valid for x in inside if isinstance(x, sbg.Gps1Hdt))


def test_frozen_output_repeats_the_same_frames_byte_for_byte():
    logs, _ = run(4.0, faults="frozen@1s+2s")
    stamps = [x.time_us for t, x in logs if isinstance(x, sbg.EkfNav) and 1.1 <= t < 3]
    assert len(set(stamps)) == 1 and len(stamps) > 50


def test_garbage_on_the_line_costs_bytes_but_no_frames_after_it():
    logs, parser = run(4.0, faults="garbage@1s,garbage@2s+1s")
    assert parser.dropped_bytes > 200
    assert count(logs)["EkfNav"] >= 195  # a few frames may be lost in the noise, the rest get through


def test_same_seed_same_bytes():
    a = InsSimulator(1, *REF)
    b = InsSimulator(1, *REF)
    for k in range(100):
        t = k * 0.02
        assert a.step(t, t, 0.0, 0.1, 1.0, 0.0, 0.0) == b.step(t, t, 0.0, 0.1, 1.0, 0.0, 0.0)


@pytest.mark.parametrize("spec, message", [
    ("degrade@60s", "needs a duration"),
    ("sunspots@1s+2s", "unknown kind"),
    ("degrade60+30", "expected KIND@STARTs"),
    ("garbage@-1s", "expected KIND@STARTs"),
])
def test_malformed_fault_scripts_are_refused_with_the_reason(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_faults(spec)


def test_fault_scripts_parse_from_a_comma_list():
    faults = parse_faults("degrade@60s+30s, gnss_outage@100s+60s,garbage@10s")
    assert [(f.kind, f.start, f.duration) for f in faults] == [
        ("degrade", 60.0, 30.0), ("gnss_outage", 100.0, 60.0), ("garbage", 10.0, 0.0)]


def test_a_minute_of_ins_output_costs_well_under_a_hundredth_of_a_minute():
    ins = InsSimulator(1, *REF, raw_gnss=True)
    t0 = time.perf_counter()
    for k in range(3000):
        t = k * 0.02
        ins.step(t, 5 * t, 0.0, 0.0, 5.0, 0.0, 0.0)
    assert time.perf_counter() - t0 < 0.6  # >= 100x real time with room for the rest of the stack


def test_gnss_antenna_lever_arm_is_applied_to_raw_fixes():
    ins = InsSimulator(2, *REF, raw_gnss=True)
    parser = sbg.SbgParser()
    logs = parser.feed(ins.step(0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0))
    pos = next(x for x in logs if isinstance(x, sbg.Gps1Pos))
    n, e, _ = pymap3d.geodetic2ned(pos.lat, pos.lon, 0.0, *REF, 0.0)
    lx, ly = MARV_GNSS1_POSITION
    assert math.hypot(n - (-ly), e - lx) < 2.5  # heading east: antenna ahead is east (0.5 m noise)


@pytest.mark.parametrize("faults", [None, ["degrade@1s+1s"]])
def test_due_says_exactly_when_a_step_would_send_something(faults):
    ins = InsSimulator(3, *REF, faults=faults)
    twin = InsSimulator(3, *REF, faults=faults)   # stepped at every tick, for the answer
    sent = 0
    for k in range(400):
        t = k * 0.01
        data = twin.step(t, 5.0 * t, 0.0, 0.0, 5.0, 0.0, 0.0)
        if ins.due(t):
            assert ins.step(t, 5.0 * t, 0.0, 0.0, 5.0, 0.0, 0.0) == data
            sent += bool(data)
        else:
            assert data == b""
    assert sent == 200   # the 50 Hz EKF logs (GNSS and STATUS ride on the same ticks)
