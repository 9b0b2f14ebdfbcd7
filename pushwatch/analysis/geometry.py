"""Planar geometry over whole runs at once (numpy): box outlines, clearances to obstacles.

Obstacles are simple polygons of any shape (convex or not). The box is a rectangle whose depth
lies along its heading θ (as in the simulator); robots are circles.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from bus_schemas.geometry import box_offsets

__all__ = [
    "box_outlines",
    "box_polygon_clearance",
    "circle_polygon_clearance",
    "points_in_polygon",
    "points_segments_distance",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_BATCH = 4096  # ticks per batch: bounds memory for long runs and big polygons


def box_outlines(pose: FloatArray, width_m: float, depth_m: float) -> FloatArray:
    """(n, 4, 2) corners, counter-clockwise, of boxes at poses (n, 3): depth along θ."""
    pose = np.asarray(pose, dtype=np.float64).reshape(-1, 3)
    local = np.array(box_offsets(width_m, depth_m))
    c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    x = pose[:, 0][:, None] + c * local[None, :, 0] - s * local[None, :, 1]
    y = pose[:, 1][:, None] + s * local[None, :, 0] + c * local[None, :, 1]
    return np.stack([x, y], axis=-1)


def _edges(polygon: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Start and end points (s, 2) of a closed polygon's edges."""
    return polygon, np.roll(polygon, -1, axis=0)


def points_segments_distance(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distances (..., s) from points (..., 2) to the segments a[j]–b[j] (s, 2)."""
    ab = b - a  # (s, 2)
    ap = points[..., None, :] - a  # (..., s, 2)
    length_sq = np.einsum("sk,sk->s", ab, ab)
    safe = np.where(length_sq > 0.0, length_sq, 1.0)
    t = np.clip(np.einsum("...sk,sk->...s", ap, ab) / safe, 0.0, 1.0)
    t = np.where(length_sq > 0.0, t, 0.0)
    d = ap - t[..., None] * ab
    out: FloatArray = np.hypot(d[..., 0], d[..., 1])
    return out


def points_in_polygon(points: FloatArray, polygon: FloatArray) -> BoolArray:
    """Even-odd rule (any simple polygon): which of points (..., 2) lie inside."""
    a, b = _edges(polygon)
    px, py = points[..., 0][..., None], points[..., 1][..., None]
    straddles = (a[:, 1] > py) != (b[:, 1] > py)
    dy = np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0)
    x_cross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    crossings = np.count_nonzero(straddles & (px < x_cross), axis=-1)
    inside: BoolArray = crossings % 2 == 1
    return inside


def _cross(o: FloatArray, p: FloatArray, q: FloatArray) -> FloatArray:
    out: FloatArray = (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (
        p[..., 1] - o[..., 1]
    ) * (q[..., 0] - o[..., 0])
    return out


def _edges_cross(a1: FloatArray, a2: FloatArray, b1: FloatArray, b2: FloatArray) -> BoolArray:
    """Proper crossings of segments a (n, k, 2) with segments b (s, 2): (n, k, s)."""
    A1, A2 = a1[:, :, None, :], a2[:, :, None, :]
    d1 = _cross(A1, A2, b1[None, None])
    d2 = _cross(A1, A2, b2[None, None])
    d3 = _cross(b1[None, None], b2[None, None], A1)
    d4 = _cross(b1[None, None], b2[None, None], A2)
    crossing: BoolArray = (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    return crossing


def box_polygon_clearance(
    pose: FloatArray, width_m: float, depth_m: float, polygon: FloatArray
) -> FloatArray:
    """Gap (n,) between the box at each pose and one polygon; 0 when they touch or overlap."""
    pose = np.asarray(pose, dtype=np.float64).reshape(-1, 3)
    polygon = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    out = np.empty(pose.shape[0])
    pa, pb = _edges(polygon)
    hd, hw = depth_m / 2.0, width_m / 2.0
    for start in range(0, pose.shape[0], _BATCH):
        chunk = pose[start : start + _BATCH]
        corners = box_outlines(chunk, width_m, depth_m)  # (n, 4, 2)
        c1, c2 = corners, np.roll(corners, -1, axis=1)
        # box corners against polygon edges, polygon vertices against box edges
        gap_a = points_segments_distance(corners, pa, pb).min(axis=(1, 2))
        rel = polygon[None, :, :] - chunk[:, None, :2]  # (n, v, 2)
        c, s = np.cos(chunk[:, 2])[:, None], np.sin(chunk[:, 2])[:, None]
        u = c * rel[..., 0] + s * rel[..., 1]
        w = -s * rel[..., 0] + c * rel[..., 1]
        # polygon vertices to the box: distance to an axis-aligned rectangle in its own frame
        du = np.maximum(np.abs(u) - hd, 0.0)
        dw = np.maximum(np.abs(w) - hw, 0.0)
        gap_b = np.hypot(du, dw).min(axis=1)
        overlap = (
            points_in_polygon(corners, polygon).any(axis=1)
            | ((np.abs(u) <= hd) & (np.abs(w) <= hw)).any(axis=1)
            | _edges_cross(c1, c2, pa, pb).any(axis=(1, 2))
        )
        out[start : start + chunk.shape[0]] = np.where(overlap, 0.0, np.minimum(gap_a, gap_b))
    return out


def circle_polygon_clearance(
    centres: FloatArray, radius_m: float, polygon: FloatArray
) -> FloatArray:
    """Gap (n,) between circles at centres (n, 2) and a polygon; 0 when touching or inside."""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    polygon = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    pa, pb = _edges(polygon)
    out = np.empty(centres.shape[0])
    for start in range(0, centres.shape[0], _BATCH):
        chunk = centres[start : start + _BATCH]
        gap = points_segments_distance(chunk, pa, pb).min(axis=1)
        inside = points_in_polygon(chunk, polygon)
        out[start : start + chunk.shape[0]] = np.where(inside, 0.0, np.maximum(gap - radius_m, 0.0))
    return out
