"""
Batched planar geometry for the strategies: many observer positions at once, in numpy.

The shared ``tracker_planner.visibility`` module answers one viewpoint at a time;
strategies score ~65 candidate viewpoints per decision within a few milliseconds,
so this module evaluates the same predicates (segment meets no obstacle interior,
grazing a boundary is visible; robot disk clear of obstacles and walls) broadcast
over (candidates x points x edges).  ``ObstacleSet`` is built once per workspace.

Every predicate has a numba kernel (``strategies/_kernels.py``) and a numpy path
making the same decisions.  By default the kernels load on first use; a node that
must answer soon after (re)starting calls ``defer_kernels()`` first: it decides
with numpy (importing numba and loading the cached kernels costs ~1.2 s of CPU)
until ``load_kernels_in_background()`` has finished.  ``TRACKER_PLANNER_NO_NUMBA``
(set, non-empty) keeps the numpy paths for good.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import os
import threading
from typing import Optional

import numpy as np
from tracker_planner.scenario import Scenario, Workspace

_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """
    Obstacle edges and vertices of a workspace as arrays.

    ``a``, ``b``: (E, 2) edge endpoints (each obstacle counter-clockwise);
    ``vert`` (V, 2) obstacle vertices with ``prev`` / ``next`` neighbours;
    ``width``, ``height``: the workspace rectangle [0, w] x [0, h].
    """

    a: np.ndarray
    b: np.ndarray
    vert: np.ndarray
    prev: np.ndarray
    next: np.ndarray  # noqa: A003 - the neighbour's name
    width: float
    height: float
    n_poly_edges: tuple[int, ...]


@functools.lru_cache(maxsize=64)
def obstacle_set(workspace: Workspace) -> ObstacleSet:
    """Return the (cached) ObstacleSet of a workspace."""
    a, b, vert, prev, nxt, counts = [], [], [], [], [], []
    for poly in workspace.obstacles:
        p = np.asarray(poly, dtype=float)
        x, y = p[:, 0], p[:, 1]
        if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
            p = p[::-1]
        a.append(p)
        b.append(np.roll(p, -1, axis=0))
        vert.append(p)
        prev.append(np.roll(p, 1, axis=0))
        nxt.append(np.roll(p, -1, axis=0))
        counts.append(len(p))
    if not a:
        z = np.zeros((0, 2))
        return ObstacleSet(z, z, z, z, z, workspace.width, workspace.height, ())
    cat = np.concatenate
    return ObstacleSet(cat(a), cat(b), cat(vert), cat(prev), cat(nxt),
                       float(workspace.width), float(workspace.height), tuple(counts))


def _ws(scenario_or_workspace) -> Workspace:
    return getattr(scenario_or_workspace, 'workspace', scenario_or_workspace)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


# ------------------------------------------------------------------ kernel loading

#: Set (non-empty) to keep the numpy paths and never import numba.
NO_NUMBA_ENV = 'TRACKER_PLANNER_NO_NUMBA'
_LOCK = threading.Lock()
_KERNELS = None
_DEFERRED = False
#: Rows per numpy block (bounds the (rows x edges) temporaries).
_BLOCK = 4096


def kernels():
    """
    Return the numba kernel module, or None while the numpy paths are to be used.

    Loads the kernels on first use unless ``defer_kernels()`` was called (then
    only ``load_kernels`` / ``load_kernels_in_background`` load them) or
    ``TRACKER_PLANNER_NO_NUMBA`` is set.
    """
    k = _KERNELS
    if k is not None or _DEFERRED or os.environ.get(NO_NUMBA_ENV):
        return k
    return load_kernels()


def defer_kernels() -> None:
    """Use the numpy paths until ``load_kernels`` (e.g. in the background) has finished."""
    global _DEFERRED
    _DEFERRED = True


def load_kernels():
    """
    Import numba and the kernels and load their (cached) machine code; return them.

    Blocking (~1.2 s of CPU with a warm numba cache).  Returns None when numba is
    missing or ``TRACKER_PLANNER_NO_NUMBA`` is set.  Thread-safe; the callers keep
    using the numpy paths until the kernels are ready.
    """
    global _KERNELS
    if os.environ.get(NO_NUMBA_ENV):
        return None
    with _LOCK:
        if _KERNELS is None:
            try:
                from tracker_planner.strategies import _kernels
            except ImportError:  # pragma: no cover - numba is a declared dependency
                return None
            _warm(_kernels)
            _KERNELS = _kernels
    return _KERNELS


def load_deferred() -> None:
    """Load what the deferral put off (blocking): the numba kernels, then scipy's csgraph."""
    from tracker_planner.strategies import geodesic
    load_kernels()
    geodesic.load_scipy()


def load_kernels_in_background() -> Optional[threading.Thread]:
    """
    Start a daemon thread running ``load_deferred()``.

    Returns the thread, or None when both are loaded already.  The numpy (and
    pure-Python Dijkstra) paths stay in use until they are ready, so callers
    never wait; a first lost target (search mode) then finds scipy loaded.
    """
    from tracker_planner.strategies import geodesic
    if _KERNELS is not None and geodesic.load_scipy_done():
        return None
    thread = threading.Thread(target=load_deferred, name='numba-kernels', daemon=True)
    thread.start()
    return thread


def _warm(k) -> None:
    """Call every kernel once with the argument types the wrappers pass (loads the cache)."""
    f2 = np.zeros((2, 2))
    sq = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    a, b = sq, np.roll(sq, -1, axis=0)
    pts = np.array([[0.5, 0.5], [1.5, 1.5]])
    k.blocked_kernel(pts, pts[::-1].copy(), a, b, np.zeros(2, dtype=np.bool_))
    k.inside_kernel(pts, a, b, np.array([4], dtype=np.int64), np.zeros(2, dtype=np.bool_))
    k.free_kernel(pts, pts[::-1].copy(), a, b, 0.1, np.ones(2, dtype=np.bool_))
    k.visible_pairs_kernel(pts, pts, a, b, 0.1, 3.0, np.zeros((2, 2), dtype=np.bool_))
    k.reach_max_kernel(pts, pts, f2, 1.0, np.zeros((2, 2)))
    k.ray_kernel(pts, np.array([[1.0, 0.0], [0.0, 1.0]]), np.ones(2), a, b, 3.0, 3.0,
                 np.zeros(2))
    n, nv = 2, len(sq)
    u = np.zeros((n, nv, 2))
    length, delta = np.zeros((n, nv)), np.zeros((n, nv))
    valid = np.zeros((n, nv), dtype=np.bool_)
    k.gaps_kernel(pts, sq, np.roll(sq, 1, axis=0), b, a, b, 3.0, 3.0, 0.1, 2.0, u, length,
                  delta, valid)
    k.escape_kernel(pts, f2, sq, u, length, delta, valid, a, b, 3.0, 3.0, 0.1, 2.0, 0.1, 4,
                    np.zeros((n, 2), dtype=np.bool_), np.zeros((n, 2)), np.zeros((n, 2)),
                    np.zeros((n, 2)), np.zeros((n, 4), dtype=np.bool_))


def blocks(n: int):
    """Yield slices of at most ``_BLOCK`` rows covering range(n) (numpy paths)."""
    for s in range(0, n, _BLOCK):
        yield slice(s, min(n, s + _BLOCK))


# ------------------------------------------------------------------ predicates

def _blocked_np(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Numpy twin of ``_kernels.blocked_kernel``: (M,) proper crossings of p-q with a-b."""
    out = np.zeros(len(p), dtype=np.bool_)
    ax, ay = a[None, :, 0], a[None, :, 1]
    ex, ey = b[None, :, 0] - ax, b[None, :, 1] - ay
    for s in blocks(len(p)):
        px, py = p[s, 0:1], p[s, 1:2]
        dx, dy = q[s, 0:1] - px, q[s, 1:2] - py
        o1 = dx * (ay - py) - dy * (ax - px)
        o2 = dx * (ay + ey - py) - dy * (ax + ex - px)
        tol = _EPS * (np.abs(dx) + np.abs(dy) + 1.0) * (np.abs(ex) + np.abs(ey) + 1.0)
        tol2 = tol * tol
        o3 = ex * (py - ay) - ey * (px - ax)
        o4 = ex * (py + dy - ay) - ey * (px + dx - ax)
        out[s] = ((o1 * o2 < -tol2) & (o3 * o4 < -tol2)).any(axis=1)
    return out


def sight_blocked(obs: ObstacleSet, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """
    Return True where segment p-q properly crosses an obstacle edge (broadcast shapes).

    ``p`` and ``q`` broadcast to (..., 2).  Grazing a vertex or running along an
    edge is not a crossing (the shared visibility convention: grazing is visible).
    """
    return _sight_blocked(kernels(), obs, p, q)


def _sight_blocked(k, obs: ObstacleSet, p, q) -> np.ndarray:
    p, q = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(q, dtype=float))
    shape = p.shape[:-1]
    out = np.zeros(int(np.prod(shape)), dtype=np.bool_)
    if len(obs.a) == 0:
        return out.reshape(shape)
    p2 = np.ascontiguousarray(p.reshape(-1, 2))
    q2 = np.ascontiguousarray(q.reshape(-1, 2))
    if k is None:
        out = _blocked_np(p2, q2, obs.a, obs.b)
    else:
        k.blocked_kernel(p2, q2, obs.a, obs.b, out)
    return out.reshape(shape)


def _inside_np(pts: np.ndarray, a: np.ndarray, b: np.ndarray, counts) -> np.ndarray:
    """Numpy twin of ``_kernels.inside_kernel`` (even-odd rule per polygon)."""
    out = np.zeros(len(pts), dtype=np.bool_)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    ax, ay, bx, by = a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1]
    for s in blocks(len(pts)):
        x, y = pts[s, 0:1], pts[s, 1:2]
        cond = (ay > y) != (by > y)
        den = np.where(cond, by - ay, 1.0)
        xint = ax + (y - ay) * (bx - ax) / den
        cross = (cond & (x < xint)).astype(np.int64)
        per_poly = np.add.reduceat(cross, starts, axis=1)
        out[s] = (per_poly % 2 == 1).any(axis=1)
    return out


def inside_obstacle(obs: ObstacleSet, pts: np.ndarray) -> np.ndarray:
    """Return True where a point lies strictly inside some obstacle (even-odd rule)."""
    return _inside_obstacle(kernels(), obs, pts)


def _inside_obstacle(k, obs: ObstacleSet, pts) -> np.ndarray:
    pts = np.asarray(pts, dtype=float)
    shape = pts.shape[:-1]
    out = np.zeros(int(np.prod(shape)), dtype=np.bool_)
    if len(obs.a):
        flat = np.ascontiguousarray(pts.reshape(-1, 2))
        counts = np.asarray(obs.n_poly_edges, dtype=np.int64)
        if k is None:
            out = _inside_np(flat, obs.a, obs.b, counts)
        else:
            k.inside_kernel(flat, obs.a, obs.b, counts, out)
    return out.reshape(shape)


def clearance(obs: ObstacleSet, pts: np.ndarray) -> np.ndarray:
    """Return the distance from each (N, 2) point to the nearest obstacle edge or wall."""
    walls = np.minimum(np.minimum(pts[:, 0], obs.width - pts[:, 0]),
                       np.minimum(pts[:, 1], obs.height - pts[:, 1]))
    if len(obs.a) == 0:
        return walls
    d = point_segment_distance(pts[:, None], obs.a[None], obs.b[None]).min(axis=1)
    return np.minimum(walls, d)


def point_segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the distance from points to segments a-b (all broadcast over leading axes)."""
    d = b - a
    L2 = np.sum(d * d, axis=-1)
    t = np.sum((pts - a) * d, axis=-1) / np.where(L2 > 0, L2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    c = a + t[..., None] * d
    return np.hypot(pts[..., 0] - c[..., 0], pts[..., 1] - c[..., 1])


def _pseg_np(px, py, ax, ay, bx, by):
    """Numpy twin of ``_kernels.pseg`` (broadcast)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    pos = L2 > 0
    t = np.where(pos, ((px - ax) * dx + (py - ay) * dy) / np.where(pos, L2, 1.0), 0.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    cx, cy = ax + t * dx - px, ay + t * dy - py
    return np.sqrt(cx * cx + cy * cy)


def _free_np(a, b, ea, eb, r: float, out: np.ndarray) -> None:
    """Numpy twin of ``_kernels.free_kernel``: clear out[i] where a_i-b_i is not free."""
    idx = np.flatnonzero(out)
    ax, ay, bx, by = ea[None, :, 0], ea[None, :, 1], eb[None, :, 0], eb[None, :, 1]
    ex, ey = bx - ax, by - ay
    for s in blocks(len(idx)):
        rows = idx[s]
        px, py, qx, qy = a[rows, 0:1], a[rows, 1:2], b[rows, 0:1], b[rows, 1:2]
        dx, dy = qx - px, qy - py
        o1 = dx * (ay - py) - dy * (ax - px)
        o2 = dx * (by - py) - dy * (bx - px)
        o3 = ex * (py - ay) - ey * (px - ax)
        o4 = ex * (qy - ay) - ey * (qx - ax)
        tol = 1e-9 * (np.abs(dx) + np.abs(dy) + 1.0) * (np.abs(ex) + np.abs(ey) + 1.0)
        hit = (o1 * o2 < -tol * tol) & (o3 * o4 < -tol * tol)
        if r > 0:
            d = np.minimum(np.minimum(_pseg_np(px, py, ax, ay, bx, by),
                                      _pseg_np(qx, qy, ax, ay, bx, by)),
                           np.minimum(_pseg_np(ax, ay, px, py, qx, qy),
                                      _pseg_np(bx, by, px, py, qx, qy)))
            hit |= d < r - 1e-9
        out[rows] = ~hit.any(axis=1)


def segments_free(scenario_or_workspace, radius: float, a: np.ndarray,
                  b: np.ndarray) -> np.ndarray:
    """
    Return bool (N,): a disk of ``radius`` swept along a_i-b_i meets no obstacle interior.

    It also stays inside the workspace shrunk by ``radius``.  Same contract as
    ``tracker_planner.visibility.segments_free`` (touching a grown boundary is free).
    """
    return _segments_free(kernels(), scenario_or_workspace, radius, a, b)


def _segments_free(k, scenario_or_workspace, radius: float, a, b) -> np.ndarray:
    obs = obstacle_set(_ws(scenario_or_workspace))
    a = np.ascontiguousarray(a, dtype=float).reshape(-1, 2)
    b = np.ascontiguousarray(b, dtype=float).reshape(-1, 2)
    r = float(radius)
    tol = 1e-9
    ok = ((np.minimum(a, b).min(axis=1) >= r - tol)
          & (np.maximum(a[:, 0], b[:, 0]) <= obs.width - r + tol)
          & (np.maximum(a[:, 1], b[:, 1]) <= obs.height - r + tol))
    if len(obs.a) == 0:
        return ok
    ok &= ~_inside_obstacle(k, obs, b) & ~_inside_obstacle(k, obs, a)
    if k is None:
        _free_np(a, b, obs.a, obs.b, r, ok)
    else:
        k.free_kernel(a, b, obs.a, obs.b, r, ok)
    return ok


def ray_np(o: np.ndarray, u: np.ndarray, cap: np.ndarray, a: np.ndarray, b: np.ndarray,
           width: float, height: float) -> np.ndarray:
    """
    Numpy twin of ``_kernels.ray_kernel``: distance along rays to the first edge or wall.

    ``o``, ``u`` (M, 2), ``cap`` (M,); hits closer than 1e-7 are ignored; the result
    is in [0, cap].
    """
    ox, oy, ux, uy = o[:, 0], o[:, 1], u[:, 0], u[:, 1]
    best = np.array(cap, dtype=float, copy=True)
    with np.errstate(divide='ignore', invalid='ignore'):
        best = np.where(ux > 1e-12, np.minimum(best, (width - ox) / ux),
                        np.where(ux < -1e-12, np.minimum(best, -ox / ux), best))
        best = np.where(uy > 1e-12, np.minimum(best, (height - oy) / uy),
                        np.where(uy < -1e-12, np.minimum(best, -oy / uy), best))
    if len(a):
        ax, ay = a[None, :, 0], a[None, :, 1]
        ex, ey = b[None, :, 0] - ax, b[None, :, 1] - ay
        for s in blocks(len(o)):
            uxs, uys = ux[s, None], uy[s, None]
            den = uxs * ey - uys * ex
            okd = np.abs(den) > 1e-12
            den = np.where(okd, den, 1.0)
            wx, wy = ax - ox[s, None], ay - oy[s, None]
            sd = (wx * ey - wy * ex) / den
            td = (wx * uys - wy * uxs) / den
            hit = okd & (sd > 1e-7) & (td >= -1e-9) & (td <= 1.0 + 1e-9)
            best[s] = np.minimum(best[s], np.where(hit, sd, np.inf).min(axis=1))
    return np.maximum(best, 0.0)


def ray_exit(obs: ObstacleSet, origin: np.ndarray, direction: np.ndarray,
             max_dist) -> np.ndarray:
    """
    Return the distance along unit rays until the first obstacle edge or wall.

    Hits closer than 1e-7 are ignored (a ray leaving a vertex does not hit its own
    edges).  The result is capped at ``max_dist`` (broadcast with the rays).
    """
    return _ray_exit(kernels(), obs, origin, direction, max_dist)


def _ray_exit(k, obs: ObstacleSet, origin, direction, max_dist) -> np.ndarray:
    o, u = np.broadcast_arrays(np.asarray(origin, dtype=float),
                               np.asarray(direction, dtype=float))
    shape = o.shape[:-1]
    cap = np.ascontiguousarray(np.broadcast_to(np.asarray(max_dist, dtype=float),
                                               shape)).ravel()
    o2 = np.ascontiguousarray(o.reshape(-1, 2))
    u2 = np.ascontiguousarray(u.reshape(-1, 2))
    a = obs.a if len(obs.a) else np.zeros((0, 2))
    b = obs.b if len(obs.b) else np.zeros((0, 2))
    if k is None:
        return ray_np(o2, u2, cap, a, b, obs.width, obs.height).reshape(shape)
    out = np.empty(cap.shape[0])
    k.ray_kernel(o2, u2, cap, a, b, float(obs.width), float(obs.height), out)
    return out.reshape(shape)


def in_workspace(obs: ObstacleSet, pts: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Return True where points lie in the workspace shrunk by ``margin``."""
    pts = np.asarray(pts, dtype=float)
    return ((pts[..., 0] >= margin) & (pts[..., 1] >= margin)
            & (pts[..., 0] <= obs.width - margin) & (pts[..., 1] <= obs.height - margin))


def visible_from(scenario: Scenario, viewpoints: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """
    Return bool (N, P): point j is seen from viewpoint i (sight line and sensor ranges).

    The sensor is taken as omnidirectional (the turret servo keeps the camera on the
    target, Sec. 4.2); ``sensor.min_range`` <= distance <= ``sensor.max_range``.
    """
    obs = obstacle_set(scenario.workspace)
    v = np.asarray(viewpoints, dtype=float)[:, None, :]
    p = np.asarray(pts, dtype=float)[None, :, :]
    dist = np.hypot(*(p - v).transpose(2, 0, 1))
    ok = (dist >= scenario.sensor.min_range) & (dist <= scenario.sensor.max_range)
    return ok & ~sight_blocked(obs, v, p)


def unit(angle_rad: np.ndarray) -> np.ndarray:
    """Return unit vectors (..., 2) for the angles."""
    angle_rad = np.asarray(angle_rad, dtype=float)
    return np.stack([np.cos(angle_rad), np.sin(angle_rad)], axis=-1)


def wrap(angle_rad):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle_rad) + math.pi) % (2 * math.pi) - math.pi
