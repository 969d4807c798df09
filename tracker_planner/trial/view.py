"""Geometry the trial picture and the GUI share: the observer's visible region."""

from __future__ import annotations

import math

import numpy as np
from tracker_planner import visibility


def visible_region_xy(scenario, p, n_rays: int = 180, n_steps: int = 48) -> np.ndarray:
    """
    Return the outline (M, 2) of the region the observer at p sees, within sensor range.

    Uses ``visibility.visibility_polygon`` when it exists; otherwise a ray
    approximation: along each of ``n_rays`` bearings, the farthest of
    ``n_steps`` samples up to which every sample is visible (the outer range is
    capped by the workspace diagonal).
    """
    sensor = scenario.sensor
    ws = scenario.workspace
    exact = getattr(visibility, 'visibility_polygon', None)
    if exact is not None:
        try:
            geom = exact(scenario, tuple(p), sensor.min_range, sensor.max_range)
            geom = max(getattr(geom, 'geoms', [geom]), key=lambda g: g.area)
            return np.asarray(geom.exterior.coords)
        except Exception:  # noqa: B902 - fall back to the ray approximation
            pass
    reach = min(sensor.max_range, math.hypot(ws.width, ws.height))
    ang = np.linspace(-math.pi, math.pi, n_rays, endpoint=False)
    r = np.linspace(max(sensor.min_range, 1e-3), reach, n_steps)
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    pts = np.asarray(p, dtype=float)[None, None, :] + r[None, :, None] * dirs[:, None, :]
    seen = visibility.segments_visible(ws, np.asarray(p, dtype=float), pts)
    run = np.cumprod(seen, axis=1).astype(bool)
    last = run.sum(axis=1) - 1
    dist = np.where(last >= 0, r[np.clip(last, 0, None)], r[0])
    return np.asarray(p, dtype=float)[None, :] + dist[:, None] * dirs
