"""
The one ray caster: rays against segments and circles (the camera, the scan, escape rays).

A ray o + s d (d a unit vector) hits segment a-b where it crosses it with
``s > 1e-7`` (a ray leaving a vertex does not hit that vertex's own edges) and
the crossing parameter along the segment in [-1e-9, 1 + 1e-9] (a ray through a
vertex hits at least one of its edges); segments parallel to the ray within
1e-12 are skipped.  It hits a circle at its first crossing with s >= 0, or at
s = 0 when o lies inside the circle.  The result is the nearest hit up to a cap.

:func:`cast` runs the compiled kernel when loaded and :func:`_cast_np` (the
same formulas) otherwise.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
from tracker_planner.geometry import kernels
from tracker_planner.geometry.obstacles import obstacles, SceneLike

_EMPTY = np.zeros((0, 2))
_NO_RADII = np.zeros(0)
#: Rays x segments per numpy block.
_BLOCK = 1 << 18


def cast(origins, dirs, cap, seg_a: np.ndarray, seg_b: np.ndarray,
         centres: Optional[np.ndarray] = None,
         radii: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (s (R,), hit (R,)): the first hit of each ray (rule in the module docstring).

    ``origins`` (R, 2) or (2,), ``dirs`` (R, 2) unit vectors, ``cap`` (R,) or a
    scalar (may be +inf).  ``hit`` is j for segment j, ``len(seg_a) + c`` for
    circle c, -1 for none (then s = cap).
    """
    work = len(dirs) * (len(seg_a) + (0 if centres is None else len(centres)))
    return _cast(kernels.get('geometry', work), origins, dirs, cap, seg_a, seg_b, centres,
                 radii)


def _cast(k, origins, dirs, cap, seg_a, seg_b, centres=None, radii=None):
    dirs = np.ascontiguousarray(dirs, dtype=float).reshape(-1, 2)
    n = len(dirs)
    o = np.asarray(origins, dtype=float)
    if o.shape != (n, 2):
        o = np.broadcast_to(o, (n, 2))
    o = np.ascontiguousarray(o)
    cap = np.asarray(cap, dtype=float)
    if cap.shape != (n,):
        cap = np.broadcast_to(cap, (n,))
    cap = np.ascontiguousarray(cap)
    seg_a = np.ascontiguousarray(seg_a, dtype=float).reshape(-1, 2)
    seg_b = np.ascontiguousarray(seg_b, dtype=float).reshape(-1, 2)
    centres = _EMPTY if centres is None else np.ascontiguousarray(centres, dtype=float)
    radii = _NO_RADII if radii is None else np.ascontiguousarray(radii, dtype=float)
    if k is None:
        return _cast_np(o, dirs, cap, seg_a, seg_b, centres.reshape(-1, 2), radii.reshape(-1))
    s = np.empty(n)
    hit = np.empty(n, dtype=np.int64)
    k.cast(o, dirs, cap, seg_a, seg_b, centres.reshape(-1, 2), radii.reshape(-1), s, hit)
    return s, hit


def _cast_np(o, d, cap, seg_a, seg_b, centres, radii) -> tuple[np.ndarray, np.ndarray]:
    """Numpy twin of ``_numba.cast`` (same formulas; ties go to the lower index)."""
    n, n_seg = len(d), len(seg_a)
    best = cap.copy()
    hit = np.full(n, -1, dtype=np.int64)
    ox, oy, dx, dy = o[:, 0:1], o[:, 1:2], d[:, 0:1], d[:, 1:2]
    if n_seg:
        ex = (seg_b[:, 0] - seg_a[:, 0])[None]
        ey = (seg_b[:, 1] - seg_a[:, 1])[None]
        step = max(1, _BLOCK // n_seg)
        for s0 in range(0, n, step):
            rows = slice(s0, s0 + step)
            den = dx[rows] * ey - dy[rows] * ex
            ok = np.abs(den) > 1e-12
            den = np.where(ok, den, 1.0)
            wx, wy = seg_a[None, :, 0] - ox[rows], seg_a[None, :, 1] - oy[rows]
            s = (wx * ey - wy * ex) / den
            t = (wx * dy[rows] - wy * dx[rows]) / den
            ok &= (s > 1e-7) & (t >= -1e-9) & (t <= 1.0 + 1e-9)
            s = np.where(ok, s, np.inf)
            j = np.argmin(s, axis=1)
            sj = s[np.arange(len(j)), j]
            take = sj < best[rows]
            best[rows] = np.where(take, sj, best[rows])
            hit[rows] = np.where(take, j, hit[rows])
    if len(centres):
        mx, my = ox - centres[None, :, 0], oy - centres[None, :, 1]
        bb = dx * mx + dy * my
        cc = mx * mx + my * my - (radii * radii)[None]
        disc = bb * bb - cc
        with np.errstate(invalid='ignore'):
            s = -bb - np.sqrt(disc)
        ok = (disc >= 0.0) & (s >= 0.0)
        s = np.where(cc <= 0.0, 0.0, np.where(ok, s, np.inf))
        c = np.argmin(s, axis=1)
        sc = s[np.arange(n), c]
        take = sc < best
        best = np.where(take, sc, best)
        hit = np.where(take, n_seg + c, hit)
    return best, hit


def ray_exit(scene: SceneLike, origin, direction, max_dist) -> np.ndarray:
    """
    Return the distance along unit rays until the first obstacle edge or wall.

    ``origin`` and ``direction`` broadcast to (..., 2); the result (...) is
    capped at ``max_dist`` (broadcast with the rays) and >= 0.
    """
    obs = obstacles(scene)
    o, u = np.broadcast_arrays(np.asarray(origin, dtype=float),
                               np.asarray(direction, dtype=float))
    shape = o.shape[:-1]
    cap = np.broadcast_to(np.asarray(max_dist, dtype=float), shape).reshape(-1)
    s, _ = cast(o.reshape(-1, 2), u.reshape(-1, 2), cap, obs.seg_a, obs.seg_b)
    return np.maximum(s, 0.0).reshape(shape)
