"""Clearance geometry: rectangles and circles against polygons, at hand-computable poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pushwatch.analysis.geometry import (
    box_outlines,
    box_polygon_clearance,
    circle_polygon_clearance,
    points_in_polygon,
)

SQUARE = np.array([(1.0, -0.5), (2.0, -0.5), (2.0, 0.5), (1.0, 0.5)])  # x ∈ [1, 2], y ∈ [±0.5]
WIDTH, DEPTH = 1.6, 0.8  # depth along the heading


def clearance(x: float, y: float, theta: float, polygon: np.ndarray = SQUARE) -> float:
    return float(box_polygon_clearance(np.array([[x, y, theta]]), WIDTH, DEPTH, polygon)[0])


def test_corners_put_the_depth_along_the_heading() -> None:
    corners = box_outlines(np.array([[0.0, 0.0, 0.0]]), WIDTH, DEPTH)[0]
    assert corners[:, 0].max() == 0.4 and corners[:, 1].max() == 0.8
    turned = box_outlines(np.array([[0.0, 0.0, math.pi / 2]]), WIDTH, DEPTH)[0]
    assert turned[:, 0].max() == pytest.approx(0.8) and turned[:, 1].max() == pytest.approx(0.4)


def test_box_clearance_at_known_poses() -> None:
    assert clearance(0.0, 0.0, 0.0) == pytest.approx(0.6)  # front face at x = 0.4
    assert clearance(0.0, 0.0, math.pi / 2) == pytest.approx(0.2)  # long side ahead: x = 0.8
    # 45°: the nearest corner is at x = 1.2/√2, y = −0.4/√2 (inside the square's y range)
    assert clearance(0.0, 0.0, math.pi / 4) == pytest.approx(1.0 - 1.2 / math.sqrt(2))
    # diagonal: the box at (−1, 2) spans x ∈ [−1.4, −0.6], y ∈ [1.2, 2.8]; corner to corner
    assert clearance(-1.0, 2.0, 0.0) == pytest.approx(math.hypot(1.6, 0.7))


def test_overlap_and_crossing_without_a_vertex_inside_is_zero() -> None:
    assert clearance(1.5, 0.0, 0.0) == 0.0  # box centre inside the obstacle
    thin = np.array([(-0.1, -5.0), (0.1, -5.0), (0.1, 5.0), (-0.1, 5.0)])
    # no vertex of either inside the other: only their edges cross
    assert clearance(0.0, 0.0, 0.0, thin) == 0.0


def test_many_poses_at_once() -> None:
    poses = np.array([[x, 0.0, 0.0] for x in np.linspace(-2.0, 0.0, 5)])
    gaps = box_polygon_clearance(poses, WIDTH, DEPTH, SQUARE)
    assert gaps == pytest.approx([2.6, 2.1, 1.6, 1.1, 0.6])


def test_circle_clearance() -> None:
    centres = np.array([(0.0, 0.0), (1.5, 0.0), (0.0, 2.0), (1.5, 0.8)])
    gaps = circle_polygon_clearance(centres, 0.15, SQUARE)
    assert gaps == pytest.approx([0.85, 0.0, math.hypot(1.0, 1.5) - 0.15, 0.15])


def test_points_in_a_non_convex_polygon() -> None:
    ell = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], dtype=float)
    inside = points_in_polygon(np.array([(0.5, 0.5), (1.5, 1.5), (0.5, 1.5), (1.5, 0.5)]), ell)
    assert inside.tolist() == [True, False, True, True]
