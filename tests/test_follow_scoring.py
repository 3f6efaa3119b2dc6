"""The follow score: the offset error split along and across the lead's track with FOLLOW's signs, the
closest true separation in any mode, report ages, and a warm-up that leaves the catching up out."""

from __future__ import annotations

import math

import pytest

from sitl.follow_scoring import FollowScorer, offset_error
from sitl.lead import LeadState


def lead_at(north: float, east: float, course_deg: float, speed: float = 8.0) -> LeadState:
    c = math.radians(course_deg)
    return LeadState(0.0, north, east, c, speed * math.cos(c), speed * math.sin(c), 0.0, speed)


def test_behind_the_station_is_a_positive_along_error_and_a_station_to_starboard_a_positive_across_one():
    assert offset_error((0.0, 0.0), (5.0, 0.0), 0.0) == pytest.approx((5.0, 0.0))      # heading north, 5 m short
    assert offset_error((0.0, 0.0), (0.0, 3.0), 0.0) == pytest.approx((0.0, 3.0))      # the station to starboard
    assert offset_error((0.0, 0.0), (0.0, 5.0), math.pi / 2) == pytest.approx((5.0, 0.0))   # heading east


def test_a_stopped_lead_s_track_is_its_heading():
    stopped = LeadState(0.0, 0.0, 0.0, math.pi / 2, 0.01, -0.2, 0.0, 0.0)
    assert stopped.course == pytest.approx(math.pi / 2)


def test_errors_count_in_follow_after_the_warmup_and_separation_always():
    scorer = FollowScorer(warmup_s=10.0)
    lead = lead_at(100.0, 0.0, 0.0)
    scorer.sample(5.0, 0.02, (60.0, 0.0), lead, (70.0, 0.0), 0.3)      # in FOLLOW, still warming up
    scorer.sample(6.0, 0.02, (95.0, 0.0), lead, None, None)            # another mode: 5 m apart
    for k in range(100):
        scorer.sample(20.0 + k * 0.02, 0.02, (67.0, 4.0), lead, (70.0, 0.0), 0.2 + k * 0.002)
    r = scorer.result()
    assert r["follow_err_rms_m"] == pytest.approx(5.0) and r["follow_err_max_m"] == pytest.approx(5.0)
    assert r["follow_along_rms_m"] == pytest.approx(3.0) and r["follow_across_rms_m"] == pytest.approx(4.0)
    assert r["follow_sep_min_m"] == pytest.approx(5.0)
    assert r["follow_time_s"] == pytest.approx(2.0)
    assert r["follow_age_max_s"] == pytest.approx(0.398) and r["follow_age_mean_s"] == pytest.approx(0.299)
    assert scorer.last[:2] == pytest.approx((3.0, -4.0))
