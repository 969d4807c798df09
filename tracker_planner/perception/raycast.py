"""Vectorised ray casts against the map (workspace walls, obstacle edges, circles)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def map_segments(width_m: float, height_m: float,
                 obstacles: Sequence[Sequence[Sequence[float]]]) -> np.ndarray:
    """Return every wall and obstacle edge as an (N, 4) array of x0, y0, x1, y1."""
    corners = [(0.0, 0.0), (width_m, 0.0), (width_m, height_m), (0.0, height_m)]
    segs = [(*corners[i], *corners[(i + 1) % 4]) for i in range(4)]
    for poly in obstacles:
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            segs.append((a[0], a[1], b[0], b[1]))
    return np.asarray(segs, dtype=float)


def cast_segments(origin_xy: Sequence[float], angles_rad: np.ndarray,
                  segments: np.ndarray) -> np.ndarray:
    """Distance along each ray to the first segment it meets, +inf if none; shape (R,)."""
    ox, oy = float(origin_xy[0]), float(origin_xy[1])
    dx, dy = np.cos(angles_rad)[:, None], np.sin(angles_rad)[:, None]
    ax, ay = segments[None, :, 0] - ox, segments[None, :, 1] - oy
    ex, ey = (segments[None, :, 2] - segments[None, :, 0],
              segments[None, :, 3] - segments[None, :, 1])
    den = dx * ey - dy * ex
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (ax * ey - ay * ex) / den
        u = (ax * dy - ay * dx) / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    t = np.where(ok, t, np.inf)
    return t.min(axis=1) if t.shape[1] else np.full(len(angles_rad), math.inf)


def cast_circles(origin_xy: Sequence[float], angles_rad: np.ndarray,
                 centres_xy: np.ndarray, radii_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    First hit of each ray with a set of circles.

    Return (distance (R,), index of the circle hit (R,), -1 where none); rays that
    start inside a circle ignore it.
    """
    n_rays = len(angles_rad)
    if len(centres_xy) == 0:
        return np.full(n_rays, math.inf), np.full(n_rays, -1)
    o = np.asarray(origin_xy, dtype=float)
    d = np.stack([np.cos(angles_rad), np.sin(angles_rad)], axis=1)      # (R, 2)
    rel = np.asarray(centres_xy, dtype=float) - o                       # (C, 2)
    proj = d @ rel.T                                                    # (R, C)
    dist2 = np.sum(rel * rel, axis=1)[None, :] - proj ** 2
    r2 = np.asarray(radii_m, dtype=float)[None, :] ** 2
    inside = np.sum(rel * rel, axis=1)[None, :] <= r2
    with np.errstate(invalid='ignore'):
        t = proj - np.sqrt(np.maximum(r2 - dist2, 0.0))
    ok = (dist2 <= r2) & (t > 0) & ~inside
    t = np.where(ok, t, np.inf)
    idx = np.argmin(t, axis=1)
    best = t[np.arange(n_rays), idx]
    idx = np.where(np.isfinite(best), idx, -1)
    return best, idx
