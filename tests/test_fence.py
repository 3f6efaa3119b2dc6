"""marv_autopilot.core.fence: inclusion/exclusion polygons and circles from a FENCE mission, in local NED."""

import math

import pytest

from marv_autopilot.core.fence import Circle, Fence, FenceError, Polygon
from marv_autopilot.core.geo import LocalFrame
from marv_autopilot.core.mission.items import (FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_POLYGON_EXCLUSION,
                                    FENCE_POLYGON_INCLUSION, FENCE_RETURN_POINT, FRAME_GLOBAL_INT, MissionItem,
                                    MissionType)

FRAME = LocalFrame(57.7, 11.65)


def item(seq: int, command: int, n: float, e: float, p1: float) -> MissionItem:
    lat, lon = FRAME.to_geodetic(n, e)
    return MissionItem(seq, command, FRAME_GLOBAL_INT, p1, x=round(lat * 1e7), y=round(lon * 1e7),
                       mission_type=MissionType.FENCE)


def polygon(command: int, corners: list[tuple[float, float]], first_seq: int = 0) -> list[MissionItem]:
    return [item(first_seq + i, command, n, e, len(corners)) for i, (n, e) in enumerate(corners)]


SQUARE = [(-100.0, -100.0), (-100.0, 100.0), (100.0, 100.0), (100.0, -100.0)]


def test_a_polygon_is_its_consecutive_vertices_in_the_local_frame():
    fence = Fence.from_items(polygon(FENCE_POLYGON_INCLUSION, SQUARE), FRAME)
    (zone,) = fence.zones
    assert isinstance(zone, Polygon) and zone.inclusion
    assert zone.vertices[2] == pytest.approx((100.0, 100.0), abs=0.05)


def test_inside_an_inclusion_polygon_is_no_breach_and_outside_is():
    fence = Fence.from_items(polygon(FENCE_POLYGON_INCLUSION, SQUARE), FRAME)
    assert fence.breach((0.0, 0.0)) is None
    assert fence.breach((150.0, 0.0)) == "outside inclusion polygon 1"


def test_a_concave_polygon_is_tested_correctly():
    u_shape = [(0.0, 0.0), (0.0, 30.0), (100.0, 30.0), (100.0, 70.0), (0.0, 70.0), (0.0, 100.0),
               (120.0, 100.0), (120.0, 0.0)]
    fence = Fence((Polygon(tuple(u_shape), True),))
    assert fence.breach((50.0, 50.0)) is not None       # in the notch
    assert fence.breach((110.0, 50.0)) is None
    assert fence.breach((50.0, 15.0)) is None


def test_exclusion_zones_are_breached_from_inside():
    items = polygon(FENCE_POLYGON_INCLUSION, SQUARE) + [item(4, FENCE_CIRCLE_EXCLUSION, 50.0, 50.0, 20.0)]
    fence = Fence.from_items(items, FRAME)
    assert fence.breach((50.0, 55.0)) == "inside exclusion circle 2"
    assert fence.breach((0.0, 0.0)) is None


def test_the_boat_must_be_inside_every_inclusion_zone():
    items = polygon(FENCE_POLYGON_INCLUSION, SQUARE) + [item(4, FENCE_CIRCLE_INCLUSION, 100.0, 0.0, 60.0)]
    fence = Fence.from_items(items, FRAME)
    assert fence.breach((80.0, 0.0)) is None
    assert fence.breach((0.0, 0.0)) == "outside inclusion circle 2"


def test_the_margin_counts_the_water_near_an_edge_as_a_breach():
    fence = Fence.from_items(polygon(FENCE_POLYGON_INCLUSION, SQUARE), FRAME)
    assert fence.breach((97.0, 0.0)) is None
    assert fence.breach((97.0, 0.0), margin=5.0) == "within 5 m of inclusion polygon 1"
    assert fence.breach((0.0, 0.0), margin=5.0) is None


def test_a_return_point_is_kept_and_is_not_a_zone():
    items = [item(0, FENCE_RETURN_POINT, 10.0, 20.0, 0.0)] + polygon(FENCE_POLYGON_EXCLUSION, SQUARE, 1)
    fence = Fence.from_items(items, FRAME)
    assert len(fence.zones) == 1 and fence.return_point == pytest.approx((10.0, 20.0), abs=0.05)


def test_a_polygon_with_missing_vertices_is_refused_with_the_item():
    broken = polygon(FENCE_POLYGON_INCLUSION, SQUARE)[:3]
    with pytest.raises(FenceError, match="fence item 0"):
        Fence.from_items(broken, FRAME)
    mixed = polygon(FENCE_POLYGON_INCLUSION, SQUARE)[:2] + polygon(FENCE_POLYGON_EXCLUSION, SQUARE, 2)[2:]
    with pytest.raises(FenceError):
        Fence.from_items(mixed, FRAME)


def test_a_non_finite_position_is_a_breach_not_a_crash():
    fence = Fence((Circle((0.0, 0.0), 50.0, True),))
    assert fence.breach((math.nan, 0.0)) == "position not finite"


def test_an_empty_fence_contains_everything():
    assert Fence().empty and Fence().breach((1e6, 1e6)) is None
