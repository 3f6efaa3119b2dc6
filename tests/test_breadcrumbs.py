"""SMART_RTL's breadcrumbs: spaced by SRTL_ACCURACY, loops cut, simplified when full, given up honestly."""

import math

import pytest

from marv_autopilot.core.guidance.breadcrumbs import Breadcrumbs, segment_distance, simplify


def sail(crumbs: Breadcrumbs, points, step: float = 0.5) -> list[str]:
    """Move through ``points`` in steps of ``step`` metres, recording every step; the texts returned."""
    texts = []
    here = crumbs.points[-1]
    for target in points:
        n = max(1, int(math.dist(here, target) / step))
        for i in range(1, n + 1):
            pos = (here[0] + (target[0] - here[0]) * i / n, here[1] + (target[1] - here[1]) * i / n)
            if text := crumbs.record(pos):
                texts.append(text)
        here = target
    return texts


def fresh(accuracy: float = 2.0, capacity: int = 300) -> Breadcrumbs:
    crumbs = Breadcrumbs(accuracy, capacity)
    crumbs.reset((0.0, 0.0), accuracy, capacity)
    return crumbs


def test_a_crumb_is_dropped_every_accuracy_metres():
    crumbs = fresh()
    sail(crumbs, [(0.0, 21.0)])
    assert len(crumbs.points) == 11
    assert all(math.dist(a, b) == pytest.approx(2.0, abs=0.5) for a, b in zip(crumbs.points, crumbs.points[1:]))


def test_the_route_leads_back_through_the_crumbs_newest_first_to_home():
    crumbs = fresh()
    sail(crumbs, [(0.0, 100.0), (100.0, 100.0)])
    route = crumbs.route((100.0, 100.0))
    assert route[-1] == (0.0, 0.0)
    assert any(math.dist(p, (0.0, 100.0)) < 2.0 for p in route)      # by the corner, not the diagonal
    distances = [math.dist(p, (100.0, 100.0)) for p in route]
    assert distances[0] < 2.5


def test_a_loop_is_cut_where_the_path_meets_itself():
    crumbs = fresh()
    sail(crumbs, [(0.0, 50.0), (50.0, 50.0), (50.0, 25.0), (-20.0, 25.0)])   # crosses the first leg at (0, 25)
    route = crumbs.route(crumbs.points[-1])
    assert max(p[0] for p in route) < 5.0      # the excursion north to 50 m is gone
    assert route[-1] == (0.0, 0.0)


def test_a_full_path_is_simplified_and_keeps_its_corners():
    crumbs = fresh(capacity=40)
    texts = sail(crumbs, [(0.0, 60.0), (60.0, 60.0), (60.0, 120.0)])   # 90 crumbs' worth of straight legs
    assert texts == [] and crumbs.usable
    assert len(crumbs.points) < 40
    for corner in ((0.0, 60.0), (60.0, 60.0)):
        assert min(math.dist(p, corner) for p in crumbs.points) < 2.0


def test_a_path_too_winding_to_simplify_is_given_up_with_a_reason():
    crumbs = fresh(capacity=10)
    zigzag = [((i + 1) * 6.0, 10.0 * (i % 2)) for i in range(20)]
    texts = sail(crumbs, zigzag)
    assert texts and "SRTL_POINTS" in texts[0]
    assert not crumbs.usable and crumbs.route((0.0, 0.0)) == []


def test_srtl_points_zero_records_nothing_and_offers_no_route():
    crumbs = fresh(capacity=0)
    assert crumbs.record((0.0, 50.0)) is None
    assert crumbs.points == [] and crumbs.route((0.0, 50.0)) == []


def test_simplify_keeps_ends_and_every_point_beyond_the_tolerance():
    points = [(0.0, 0.0), (1.0, 0.1), (2.0, -0.1), (3.0, 5.0), (4.0, 0.0)]
    assert simplify(points, 0.5) == [(0.0, 0.0), (2.0, -0.1), (3.0, 5.0), (4.0, 0.0)]


def test_segment_distance_is_zero_for_crossing_segments_and_the_gap_otherwise():
    assert segment_distance((0.0, -1.0), (0.0, 1.0), (-1.0, 0.0), (1.0, 0.0)) == 0.0
    assert segment_distance((0.0, 0.0), (0.0, 1.0), (3.0, 0.0), (3.0, 1.0)) == pytest.approx(3.0)
