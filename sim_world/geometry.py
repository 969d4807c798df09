"""
Vectorised ray casting against segments and circles (numpy only).

Used by the camera (one ray per image column) and by the target behaviours
(short look-ahead rays for obstacle avoidance and occlusion tests).
"""

from __future__ import annotations

import numpy as np


def polygon_edges(polygons) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the closed boundary edges of polygons as (starts, ends), each (E, 2) float.

    Every polygon contributes one edge per vertex (the last vertex joins the first).
    """
    starts, ends = [], []
    for poly in polygons:
        pts = np.asarray(poly, dtype=float)
        if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]
        starts.append(pts)
        ends.append(np.roll(pts, -1, axis=0))
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(starts), np.concatenate(ends)


def rect_edges(width: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the four border edges of the rectangle [0, width] x [0, height]."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    return corners, np.roll(corners, -1, axis=0)


def ray_segments(origin: np.ndarray, dirs: np.ndarray, seg_a: np.ndarray,
                 seg_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Cast rays origin + t*dirs (t >= 0) against segments a-b.

    Returns ``(t, index)``: for every ray (shape (R,)) the smallest hit parameter t
    (+inf when nothing is hit) and the index of the segment hit (-1 for none).
    With unit ``dirs``, t is the distance in metres.  Rays that only touch a
    segment end point count as hits.
    """
    n_rays = dirs.shape[0]
    if seg_a.shape[0] == 0:
        return np.full(n_rays, np.inf), np.full(n_rays, -1, dtype=np.int64)
    e = seg_b - seg_a                       # (E, 2)
    w = seg_a - origin                      # (E, 2)
    dx = dirs[:, 0:1]
    dy = dirs[:, 1:2]
    # Solve origin + t d = a + u e:  t = cross(w, e)/cross(d, e), u = cross(w, d)/cross(d, e)
    denom = dx * e[None, :, 1] - dy * e[None, :, 0]            # (R, E)
    cross_we = w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]            # (E,)
    cross_wd = w[None, :, 0] * dy - w[None, :, 1] * dx          # (R, E)
    with np.errstate(divide='ignore', invalid='ignore'):
        inv = 1.0 / denom
        t = cross_we[None, :] * inv
        u = cross_wd * inv
    ok = (t >= 0.0) & (u >= -1e-12) & (u <= 1.0 + 1e-12) & np.isfinite(inv)
    t = np.where(ok, t, np.inf)
    idx = np.argmin(t, axis=1)
    best = t[np.arange(n_rays), idx]
    idx = np.where(np.isfinite(best), idx, -1)
    return best, idx


def ray_circles(origin: np.ndarray, dirs: np.ndarray, centres: np.ndarray,
                radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Cast unit rays origin + t*dirs (t >= 0) against circles.

    Returns ``(t, index)`` as :func:`ray_segments`.  A ray starting inside a
    circle hits it at t = 0 (used only for posts and the other robot, never for
    the casting robot's own body, which the caller leaves out).
    """
    n_rays = dirs.shape[0]
    if centres.shape[0] == 0:
        return np.full(n_rays, np.inf), np.full(n_rays, -1, dtype=np.int64)
    m = origin - centres                                  # (C, 2)
    b = dirs @ m.T                                        # (R, C)
    c = np.einsum('ij,ij->i', m, m) - radii * radii       # (C,)
    disc = b * b - c[None, :]
    with np.errstate(invalid='ignore'):
        sq = np.sqrt(disc)
    t = -b - sq
    t = np.where(c[None, :] <= 0.0, 0.0, t)
    t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
    idx = np.argmin(t, axis=1)
    best = t[np.arange(n_rays), idx]
    idx = np.where(np.isfinite(best), idx, -1)
    return best, idx


def segments_cross(p: np.ndarray, q: np.ndarray, seg_a: np.ndarray,
                   seg_b: np.ndarray) -> np.ndarray:
    """
    Return bool (N,): segment p_i-q_i properly crosses or touches any segment a-b.

    ``p`` may be a single point (2,) broadcast against many ``q`` (N, 2).
    """
    q = np.atleast_2d(q)
    p = np.broadcast_to(p, q.shape)
    if seg_a.shape[0] == 0:
        return np.zeros(q.shape[0], dtype=bool)
    d = q - p                                   # (N, 2)
    e = seg_b - seg_a                           # (E, 2)
    w = seg_a[None, :, :] - p[:, None, :]       # (N, E, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    hit = (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    return hit.any(axis=1)


def point_segment_distance(points: np.ndarray, seg_a: np.ndarray,
                           seg_b: np.ndarray) -> np.ndarray:
    """Return (N,) distance from each point to the nearest of the segments (+inf if none)."""
    points = np.atleast_2d(points)
    if seg_a.shape[0] == 0:
        return np.full(points.shape[0], np.inf)
    e = seg_b - seg_a
    ee = np.einsum('ij,ij->i', e, e)
    w = points[:, None, :] - seg_a[None, :, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.clip(np.einsum('nej,ej->ne', w, e) / ee, 0.0, 1.0)
    s = np.nan_to_num(s)
    closest = seg_a[None] + s[..., None] * e[None]
    return np.min(np.hypot(*(points[:, None, :] - closest).transpose(2, 0, 1)), axis=1)


def points_in_polygons(points: np.ndarray, polygons) -> np.ndarray:
    """Return bool (N,): the point lies inside any polygon (even-odd rule)."""
    points = np.atleast_2d(points)
    inside_any = np.zeros(points.shape[0], dtype=bool)
    for poly in polygons:
        pts = np.asarray(poly, dtype=float)
        a, b = pts, np.roll(pts, -1, axis=0)
        x = points[:, 0:1]
        y = points[:, 1:2]
        crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
        with np.errstate(divide='ignore', invalid='ignore'):
            xi = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
                b[None, :, 1] - a[None, :, 1])
        inside = (crosses & (x < xi)).sum(axis=1) % 2 == 1
        inside_any |= inside
    return inside_any
