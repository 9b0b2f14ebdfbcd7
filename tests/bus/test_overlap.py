"""The contract's overlap depths and rectangles, against numbers worked out by hand."""

from __future__ import annotations

import math

import pytest

from bus_schemas.geometry import box_corners, rectangle_corners
from bus_schemas.overlap import (
    circle_polygon_depth,
    circles_depth,
    contains,
    polygons_depth,
    signed_distance,
)
from bus_schemas.scenario import ObstacleSpec

SQUARE = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]


def shifted(polygon: list[tuple[float, float]], dx: float, dy: float) -> list[tuple[float, float]]:
    return [(x + dx, y + dy) for x, y in polygon]


def test_circles() -> None:
    assert circles_depth((0.0, 0.0), 0.15, (0.3, 0.0), 0.15) == pytest.approx(0.0)  # touching
    assert circles_depth((0.0, 0.0), 0.15, (0.0, 0.1), 0.15) == pytest.approx(0.2)
    assert circles_depth((0.0, 0.0), 1.0, (3.0, 4.0), 1.0) == pytest.approx(-3.0)  # 3 m apart


def test_point_in_and_distance_to_a_polygon_either_way_round() -> None:
    for polygon in (SQUARE, SQUARE[::-1]):
        assert contains(polygon, (0.5, 0.5)) and contains(polygon, (1.0, 0.5))  # edge: inside
        assert not contains(polygon, (1.5, 0.5))
        assert signed_distance((0.5, 0.2), polygon) == pytest.approx(-0.2)
        assert signed_distance((2.0, 0.5), polygon) == pytest.approx(1.0)
        assert signed_distance((4.0, 5.0), polygon) == pytest.approx(5.0)  # 3-4-5 off a corner


def test_circle_and_polygon() -> None:
    assert circle_polygon_depth((1.15, 0.5), 0.15, SQUARE) == pytest.approx(0.0)  # touching
    assert circle_polygon_depth((1.1, 0.5), 0.15, SQUARE) == pytest.approx(0.05)
    # A centre inside: the circle must move its radius plus the way out.
    assert circle_polygon_depth((0.5, 0.1), 0.15, SQUARE) == pytest.approx(0.25)
    # Near a corner the gap is to the corner, not to the edges' lines.
    corner_gap = math.hypot(0.1, 0.1) - 0.14
    assert circle_polygon_depth((1.1, 1.1), 0.14, SQUARE) == pytest.approx(-corner_gap)


def test_polygons() -> None:
    assert polygons_depth(SQUARE, shifted(SQUARE, 1.0, 0.0)) == pytest.approx(0.0)  # sharing x=1
    assert polygons_depth(SQUARE, shifted(SQUARE, 0.75, 0.5)) == pytest.approx(0.25)
    assert polygons_depth(SQUARE, shifted(SQUARE, 3.0, 0.0)) == pytest.approx(-2.0)
    # Bounding boxes overlap, shapes do not: only the diamond's own edge normal separates them.
    diamond = [(0.6, 1.5), (1.5, 0.6), (2.4, 1.5), (1.5, 2.4)]
    assert polygons_depth(SQUARE, diamond) == pytest.approx(-0.1 / math.sqrt(2))
    assert polygons_depth(diamond, SQUARE[::-1]) == pytest.approx(-0.1 / math.sqrt(2))
    # One inside the other: the depth is the way out through the nearest side.
    inner = [(0.2, 0.4), (0.4, 0.4), (0.4, 0.6), (0.2, 0.6)]
    assert polygons_depth(SQUARE, inner) == pytest.approx(0.4)


def test_rectangles_and_boxes_share_one_definition() -> None:
    # Side x (here 2 m) along θ = 90°: it lies along y; corners counter-clockwise from rear right.
    corners = rectangle_corners(2.0, 4.0, math.pi / 2, 2.0, 1.0)
    assert [(round(x, 9), round(y, 9)) for x, y in corners] == [
        (2.5, 3.0),
        (2.5, 5.0),
        (1.5, 5.0),
        (1.5, 3.0),
    ]
    # A box's depth is its side along the heading, its width the other.
    assert box_corners(1.0, 2.0, 0.3, width_m=1.6, depth_m=0.8) == rectangle_corners(
        1.0, 2.0, 0.3, 0.8, 1.6
    )


def test_an_obstacle_is_a_rectangle_or_its_vertices() -> None:
    rect = ObstacleSpec(x_m=2.0, y_m=4.0, width_m=2.0, height_m=1.0, theta_rad=math.pi / 2)
    assert rect.polygon() == rectangle_corners(2.0, 4.0, math.pi / 2, 2.0, 1.0)
    triangle = ObstacleSpec(vertices=[(5.0, 0.0), (6.0, 0.0), (5.0, 1.0)])
    assert triangle.polygon() == [(5.0, 0.0), (6.0, 0.0), (5.0, 1.0)]
