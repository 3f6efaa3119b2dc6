"""The local geometry every room shares: a NED vector in a heading's axes and back."""

from __future__ import annotations

import math

import pytest

from marv_autopilot.core.geo import from_axes, to_axes


def test_a_vector_to_the_east_is_to_starboard_of_a_boat_heading_north_and_ahead_of_one_heading_east():
    assert to_axes(0.0, 5.0, 0.0) == pytest.approx((0.0, 5.0))
    assert to_axes(0.0, 5.0, math.pi / 2) == pytest.approx((5.0, 0.0))
    assert to_axes(3.0, 0.0, math.pi) == pytest.approx((-3.0, 0.0))


@pytest.mark.parametrize("angle", [-2.5, -0.3, 0.0, 0.7, 3.1])
def test_from_axes_undoes_to_axes(angle):
    north, east = 12.5, -4.25
    assert from_axes(*to_axes(north, east, angle), angle) == pytest.approx((north, east), abs=1e-12)
