"""
Batched planar geometry for the strategies: many observer positions at once, in numpy.

The shared ``tracker_planner.visibility`` module answers one viewpoint at a time;
strategies score ~65 candidate viewpoints per decision within a few milliseconds,
so this module evaluates the same predicates (segment meets no obstacle interior,
grazing a boundary is visible; robot disk clear of obstacles and walls) broadcast
over (candidates x points x edges).  ``ObstacleSet`` is built once per workspace.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numba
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


@numba.njit(cache=True, nogil=True)
def _blocked_kernel(p, q, a, b, out):  # pragma: no cover - compiled
    m = p.shape[0]
    e = a.shape[0]
    for i in range(m):
        px, py = p[i, 0], p[i, 1]
        dx, dy = q[i, 0] - px, q[i, 1] - py
        hit = False
        for j in range(e):
            ax, ay = a[j, 0], a[j, 1]
            ex, ey = b[j, 0] - ax, b[j, 1] - ay
            o1 = dx * (ay - py) - dy * (ax - px)
            o2 = dx * (ay + ey - py) - dy * (ax + ex - px)
            tol = _EPS * (abs(dx) + abs(dy) + 1.0) * (abs(ex) + abs(ey) + 1.0)
            tol2 = tol * tol
            if o1 * o2 < -tol2:
                o3 = ex * (py - ay) - ey * (px - ax)
                o4 = ex * (py + dy - ay) - ey * (px + dx - ax)
                if o3 * o4 < -tol2:
                    hit = True
                    break
        out[i] = hit


def sight_blocked(obs: ObstacleSet, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """
    Return True where segment p-q properly crosses an obstacle edge (broadcast shapes).

    ``p`` and ``q`` broadcast to (..., 2).  Grazing a vertex or running along an
    edge is not a crossing (the shared visibility convention: grazing is visible).
    """
    p, q = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(q, dtype=float))
    shape = p.shape[:-1]
    out = np.zeros(int(np.prod(shape)), dtype=np.bool_)
    if len(obs.a) == 0:
        return out.reshape(shape)
    _blocked_kernel(np.ascontiguousarray(p.reshape(-1, 2)), np.ascontiguousarray(
        q.reshape(-1, 2)), obs.a, obs.b, out)
    return out.reshape(shape)


@numba.njit(cache=True, nogil=True)
def _inside_kernel(pts, a, b, counts, out):  # pragma: no cover - compiled
    for i in range(pts.shape[0]):
        x, y = pts[i, 0], pts[i, 1]
        start = 0
        for n in counts:
            crossings = 0
            for j in range(start, start + n):
                ay, by = a[j, 1], b[j, 1]
                if (ay > y) != (by > y):
                    xint = a[j, 0] + (y - ay) * (b[j, 0] - a[j, 0]) / (by - ay)
                    if x < xint:
                        crossings += 1
            start += n
            if crossings % 2 == 1:
                out[i] = True
                break


def inside_obstacle(obs: ObstacleSet, pts: np.ndarray) -> np.ndarray:
    """Return True where a point lies strictly inside some obstacle (even-odd rule)."""
    pts = np.asarray(pts, dtype=float)
    shape = pts.shape[:-1]
    out = np.zeros(int(np.prod(shape)), dtype=np.bool_)
    if len(obs.a):
        _inside_kernel(np.ascontiguousarray(pts.reshape(-1, 2)), obs.a, obs.b,
                       np.asarray(obs.n_poly_edges, dtype=np.int64), out)
    return out.reshape(shape)


def point_segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the distance from points to segments a-b (all broadcast over leading axes)."""
    d = b - a
    L2 = np.sum(d * d, axis=-1)
    t = np.sum((pts - a) * d, axis=-1) / np.where(L2 > 0, L2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    c = a + t[..., None] * d
    return np.hypot(pts[..., 0] - c[..., 0], pts[..., 1] - c[..., 1])


@numba.njit(cache=True, nogil=True)
def _pseg(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 <= 0 else ((px - ax) * dx + (py - ay) * dy) / L2
    t = min(max(t, 0.0), 1.0)
    cx, cy = ax + t * dx - px, ay + t * dy - py
    return np.sqrt(cx * cx + cy * cy)


@numba.njit(cache=True, nogil=True)
def _free_kernel(a, b, ea, eb, r, out):  # pragma: no cover - compiled
    for i in range(a.shape[0]):
        if not out[i]:
            continue
        px, py, qx, qy = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        dx, dy = qx - px, qy - py
        for j in range(ea.shape[0]):
            ax, ay, bx, by = ea[j, 0], ea[j, 1], eb[j, 0], eb[j, 1]
            ex, ey = bx - ax, by - ay
            o1 = dx * (ay - py) - dy * (ax - px)
            o2 = dx * (by - py) - dy * (bx - px)
            o3 = ex * (py - ay) - ey * (px - ax)
            o4 = ex * (qy - ay) - ey * (qx - ax)
            tol = 1e-9 * (abs(dx) + abs(dy) + 1.0) * (abs(ex) + abs(ey) + 1.0)
            if o1 * o2 < -tol * tol and o3 * o4 < -tol * tol:
                out[i] = False
                break
            if r > 0:
                d = min(min(_pseg(px, py, ax, ay, bx, by), _pseg(qx, qy, ax, ay, bx, by)),
                        min(_pseg(ax, ay, px, py, qx, qy), _pseg(bx, by, px, py, qx, qy)))
                if d < r - 1e-9:
                    out[i] = False
                    break


def segments_free(scenario_or_workspace, radius: float, a: np.ndarray,
                  b: np.ndarray) -> np.ndarray:
    """
    Return bool (N,): a disk of ``radius`` swept along a_i-b_i meets no obstacle interior.

    It also stays inside the workspace shrunk by ``radius``.  Same contract as
    ``tracker_planner.visibility.segments_free`` (touching a grown boundary is free).
    """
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
    ok &= ~inside_obstacle(obs, b) & ~inside_obstacle(obs, a)
    _free_kernel(a, b, obs.a, obs.b, r, ok)
    return ok


@numba.njit(cache=True, nogil=True)
def _ray_kernel(o, u, cap, a, b, width, height, out):  # pragma: no cover - compiled
    for i in range(o.shape[0]):
        ox, oy, ux, uy = o[i, 0], o[i, 1], u[i, 0], u[i, 1]
        best = cap[i]
        if ux > 1e-12:
            best = min(best, (width - ox) / ux)
        elif ux < -1e-12:
            best = min(best, -ox / ux)
        if uy > 1e-12:
            best = min(best, (height - oy) / uy)
        elif uy < -1e-12:
            best = min(best, -oy / uy)
        for j in range(a.shape[0]):
            ax, ay = a[j, 0], a[j, 1]
            ex, ey = b[j, 0] - ax, b[j, 1] - ay
            den = ux * ey - uy * ex
            if abs(den) <= 1e-12:
                continue
            wx, wy = ax - ox, ay - oy
            s = (wx * ey - wy * ex) / den
            t = (wx * uy - wy * ux) / den
            if s > 1e-7 and s < best and t >= -1e-9 and t <= 1.0 + 1e-9:
                best = s
        out[i] = max(best, 0.0)


def ray_exit(obs: ObstacleSet, origin: np.ndarray, direction: np.ndarray,
             max_dist) -> np.ndarray:
    """
    Return the distance along unit rays until the first obstacle edge or wall.

    Hits closer than 1e-7 are ignored (a ray leaving a vertex does not hit its own
    edges).  The result is capped at ``max_dist`` (broadcast with the rays).
    """
    o, u = np.broadcast_arrays(np.asarray(origin, dtype=float),
                               np.asarray(direction, dtype=float))
    shape = o.shape[:-1]
    cap = np.ascontiguousarray(np.broadcast_to(np.asarray(max_dist, dtype=float),
                                               shape)).ravel()
    out = np.empty(cap.shape[0])
    _ray_kernel(np.ascontiguousarray(o.reshape(-1, 2)), np.ascontiguousarray(u.reshape(-1, 2)),
                cap, obs.a if len(obs.a) else np.zeros((0, 2)),
                obs.b if len(obs.b) else np.zeros((0, 2)), obs.width, obs.height, out)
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
