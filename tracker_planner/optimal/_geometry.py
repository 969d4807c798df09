"""
Private geometry wrapper for the joint DP (shapely), used until ``visibility`` lands.

Same semantics as the shared contract of ``tracker_planner.visibility``: a segment is
visible when it meets no obstacle interior (grazing a boundary is visible); a motion
segment is free when it meets no grown-obstacle interior and stays in the workspace.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import box, Polygon
from shapely.ops import unary_union


def _obstacles(workspace):
    polys = [Polygon(p) for p in workspace.obstacles]
    return unary_union(polys) if polys else None


def _segments(a: np.ndarray, b: np.ndarray):
    return shapely.linestrings(np.stack([np.asarray(a, float), np.asarray(b, float)], axis=1))


def segments_visible(workspace, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return bool (N,): segment a_i-b_i meets no obstacle interior."""
    blocked = _obstacles(workspace)
    n = len(a)
    if blocked is None or n == 0:
        return np.ones(n, dtype=bool)
    shapely.prepare(blocked)
    same = np.all(np.isclose(a, b), axis=1)
    out = np.ones(n, dtype=bool)
    idx = np.flatnonzero(~same)
    if len(idx):
        out[idx] = ~shapely.relate_pattern(_segments(a[idx], b[idx]), blocked, 'T********')
    if same.any():
        out[same] = ~shapely.contains_properly(blocked, shapely.points(a[same]))
    return out


def grown_obstacles(workspace, radius: float):
    """Return the C-space obstacles: obstacles grown by ``radius`` plus the border strip."""
    room = box(0.0, 0.0, workspace.width, workspace.height)
    inner = room.buffer(-radius) if radius > 0 else room
    parts = [room.difference(inner)] if radius > 0 else []
    obst = _obstacles(workspace)
    if obst is not None:
        parts.append(obst.buffer(radius) if radius > 0 else obst)
    return unary_union(parts) if parts else None


def segments_free(workspace, radius: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return bool (N,): segment a_i-b_i meets no grown-obstacle interior, inside the room."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    inside = np.ones(len(a), dtype=bool)
    for p in (a, b):
        inside &= (p[:, 0] >= 0) & (p[:, 0] <= workspace.width)
        inside &= (p[:, 1] >= 0) & (p[:, 1] <= workspace.height)
    grown = grown_obstacles(workspace, radius)
    if grown is None:
        return inside
    shapely.prepare(grown)
    same = np.all(np.isclose(a, b), axis=1)
    out = inside.copy()
    idx = np.flatnonzero(~same & inside)
    if len(idx):
        out[idx] = ~shapely.relate_pattern(_segments(a[idx], b[idx]), grown, 'T********')
    pts = np.flatnonzero(same & inside)
    if len(pts):
        out[pts] = ~shapely.contains_properly(grown, shapely.points(a[pts]))
    return out
