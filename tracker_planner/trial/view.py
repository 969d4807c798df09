"""Geometry the trial picture and the GUI share: the observer's visible region."""

from __future__ import annotations

import math

import numpy as np
from tracker_planner import geometry


def visible_region_xy(scenario, p, n_rays: int = 180, n_steps: int = 48) -> np.ndarray:
    """
    Return the outline (M, 2) of the region the observer at p sees, within sensor range.

    Uses ``geometry.visibility_polygon`` when it succeeds; otherwise a ray
    approximation: along each of ``n_rays`` bearings, the farthest of
    ``n_steps`` samples up to which every sample is visible (the outer range is
    capped by the workspace diagonal).
    """
    sensor = scenario.sensor
    ws = scenario.workspace
    try:
        geom = geometry.visibility_polygon(scenario, tuple(p), sensor.min_range, sensor.max_range)
        geom = max(getattr(geom, 'geoms', [geom]), key=lambda g: g.area)
        return np.asarray(geom.exterior.coords)
    except Exception:  # noqa: B902 - fall back to the ray approximation
        pass
    reach = min(sensor.max_range, math.hypot(ws.width, ws.height))
    ang = np.linspace(-math.pi, math.pi, n_rays, endpoint=False)
    r = np.linspace(max(sensor.min_range, 1e-3), reach, n_steps)
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    pts = np.asarray(p, dtype=float)[None, None, :] + r[None, :, None] * dirs[:, None, :]
    seen = geometry.segments_visible(ws, np.asarray(p, dtype=float), pts)
    run = np.cumprod(seen, axis=1).astype(bool)
    last = run.sum(axis=1) - 1
    dist = np.where(last >= 0, r[np.clip(last, 0, None)], r[0])
    return np.asarray(p, dtype=float)[None, :] + dist[:, None] * dirs


def covariance_ellipse_xy(mean_xy, cov_xy, n_sigma: float = 2.0, n: int = 48) -> np.ndarray:
    """
    Return a closed outline (n+1, 2) of the n_sigma ellipse of a 2x2 covariance.

    A non-finite or non-positive-definite covariance gives a degenerate (point)
    ellipse at the mean, never NaN.
    """
    mean = np.asarray(mean_xy, dtype=float).reshape(2)
    cov = np.asarray(cov_xy, dtype=float).reshape(2, 2)
    ang = np.linspace(0.0, 2 * math.pi, n + 1)
    circle = np.column_stack([np.cos(ang), np.sin(ang)])
    if not np.all(np.isfinite(cov)):
        return np.repeat(mean[None, :], n + 1, axis=0)
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    radii = n_sigma * np.sqrt(np.clip(vals, 0.0, None))
    return mean[None, :] + (circle * radii[None, :]) @ vecs.T


def triangles_xy(outline_xy) -> np.ndarray:
    """
    Return the triangles (T, 3, 2) that tile a simple polygon (constrained Delaunay).

    Invalid or empty outlines give an empty (0, 3, 2) array.
    """
    import shapely
    from shapely.geometry import Polygon
    pts = np.asarray(outline_xy, dtype=float)
    if len(pts) < 3 or not np.all(np.isfinite(pts)):
        return np.zeros((0, 3, 2))
    poly = Polygon(pts)
    if not poly.is_valid:
        poly = poly.buffer(0)
    if poly.is_empty:
        return np.zeros((0, 3, 2))
    tris = [np.asarray(t.exterior.coords)[:3]
            for t in shapely.get_parts(shapely.constrained_delaunay_triangles(poly))]
    return np.array(tris).reshape(-1, 3, 2)
