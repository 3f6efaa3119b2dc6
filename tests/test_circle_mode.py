"""CIRCLE: round the entry point at CIRC_RADIUS, in CIRC_DIR, at a speed TURN_MAX_G allows."""

from __future__ import annotations

import math

import pytest

from marv_autopilot.core.geo import bearing, distance
from marv_autopilot.core.modes import ModeNumber
from marv_autopilot.core.params import ParamStore
from tests.test_vehicle import ready

CIRCLE = ModeNumber.CIRCLE


@pytest.mark.parametrize("direction, sign", [(0, 1.0), (1, -1.0)])
def test_circle_joins_the_circle_about_the_entry_point_and_goes_round_in_circ_dir(direction, sign):
    params = ParamStore()
    params.set("CIRC_DIR", direction)
    params.set("CIRC_RADIUS", 40.0)
    params.set("CIRC_SPEED", 4.0)
    h = ready(params)
    h.arm()
    center = h.pos
    assert h.vehicle.request_mode(CIRCLE, t=h.t).ok
    h.run(60.0)                                                    # join the circle
    radii, swept, last = [], 0.0, bearing(center, h.pos)
    for _ in range(1500):                                          # 60 s more, sampled every 0.04 s
        h.run(0.04)
        radii.append(distance(center, h.pos))
        now = bearing(center, h.pos)
        swept += math.remainder(now - last, math.tau)
        last = now
    assert max(abs(r - 40.0) for r in radii) < 5.0
    assert sign * swept > math.radians(200)                        # 4 m/s for 60 s is 0.95 turns of 40 m
    assert h.sim.nu[0] == pytest.approx(4.0, abs=0.5)


def test_circle_caps_its_speed_so_the_turn_needs_no_more_than_turn_max_g():
    params = ParamStore()
    params.set("CIRC_RADIUS", 10.0)
    params.set("CIRC_SPEED", 10.0)
    h = ready(params)
    assert h.vehicle.request_mode(CIRCLE, t=h.t).ok
    cap = math.sqrt(params["TURN_MAX_G"] * 9.80665 * 10.0)
    assert h.vehicle.modes[CIRCLE].speed == pytest.approx(cap)
    h.run(0.1)
    assert f"Circle: max speed is {cap:.1f}" in h.texts()
