"""Run scoring: cross-track error is the distance to the active leg, approaches are minima."""

import math

import pytest

from sitl.scoring import CourseScorer, distance_to_segment


def test_distance_to_a_segment_is_perpendicular_inside_and_to_the_end_outside():
    assert distance_to_segment((5.0, 3.0), (0.0, 0.0), (10.0, 0.0)) == pytest.approx(3.0)
    assert distance_to_segment((13.0, 4.0), (0.0, 0.0), (10.0, 0.0)) == pytest.approx(5.0)
    assert distance_to_segment((1.0, 1.0), (0.0, 0.0), (0.0, 0.0)) == pytest.approx(math.sqrt(2))


def test_scorer_measures_xte_to_the_active_leg_and_the_closest_approach_to_every_waypoint():
    scorer = CourseScorer({2: (100.0, 0.0), 4: (100.0, 100.0)}, start=(0.0, 0.0))
    scorer.sample(50.0, 2.0, 5.0, active_seq=2, speed_ref=6.0, speed_demand=7.0)   # 2 m off the first leg
    scorer.sample(100.0, 50.0, 5.0, active_seq=4, speed_ref=5.0, speed_demand=5.0)  # on the second leg
    scorer.sample(99.0, 99.0, 5.0, active_seq=None, speed_ref=None)  # not in AUTO: no XTE sample
    result = scorer.result()
    assert result["xte_max_m"] == pytest.approx(2.0)
    assert result["xte_rms_m"] == pytest.approx(math.sqrt(2.0))
    assert result["speed_err_rms_mps"] == pytest.approx(math.sqrt(0.5))          # against the tracked reference
    assert result["speed_demand_err_rms_mps"] == pytest.approx(math.sqrt(2.0))   # against the raw demand
    assert result["min_wp_distance_m"] == [pytest.approx(50.0, abs=1e-3), pytest.approx(math.sqrt(2), abs=1e-3)]


def test_the_p95_is_within_a_centimetre_and_memory_does_not_grow_with_the_run():
    scorer = CourseScorer({2: (1000.0, 0.0)}, start=(0.0, 0.0))
    offsets = [i / 100.0 for i in range(1000)]          # 0 .. 9.99 m off the leg
    for off in offsets:
        scorer.sample(500.0, off, 5.0, active_seq=2, speed_ref=5.0)
    result = scorer.result()
    assert abs(result["xte_p95_m"] - 9.49) <= 0.01
    assert result["xte_max_m"] == pytest.approx(9.99)
    assert len(scorer._xte._hist) == 100_000     # a fixed histogram of 1 cm bins, not a list of samples


def test_figures_are_those_of_every_sample_whenever_the_blocks_are_scored():
    """Samples are scored in blocks: across block boundaries, leg changes and reads of the RMS
    mid-run, the figures are the plain per-sample ones."""
    from sitl.scoring import BLOCK

    scorer = CourseScorer({2: (100.0, 0.0), 3: (100.0, 100.0)}, start=(0.0, 0.0))
    xte, speed = [], []
    for k in range(2 * BLOCK + 7):
        seq = 2 if k < BLOCK + 3 else 3
        north, east = (50.0, 1.0 + k % 5) if seq == 2 else (100.0 + k % 3, 40.0)
        ref = None if k % 11 == 0 else 5.0
        scorer.sample(north, east, 4.5, active_seq=seq, speed_ref=ref)
        xte.append(1.0 + k % 5 if seq == 2 else float(k % 3))
        if ref is not None:
            speed.append(0.5)
        if k == BLOCK // 2:
            assert scorer.xte_rms == pytest.approx(math.sqrt(sum(x * x for x in xte) / len(xte)))
    result = scorer.result()
    assert result["xte_rms_m"] == pytest.approx(math.sqrt(sum(x * x for x in xte) / len(xte)))
    assert result["xte_max_m"] == 5.0
    assert result["speed_err_rms_mps"] == pytest.approx(0.5)
    assert result["min_wp_distance_m"] == [40.0, 60.0]
