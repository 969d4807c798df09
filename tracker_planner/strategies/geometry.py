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


def sight_blocked(obs: ObstacleSet, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """
    Return True where segment p-q properly crosses an obstacle edge (broadcast shapes).

    ``p`` and ``q`` broadcast to (..., 2).  Grazing a vertex or running along an
    edge is not a crossing (the shared visibility convention: grazing is visible).
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    shape = np.broadcast_shapes(p.shape, q.shape)[:-1]
    if len(obs.a) == 0:
        return np.zeros(shape, dtype=bool)
    px, py = p[..., 0, None], p[..., 1, None]
    dx, dy = q[..., 0, None] - px, q[..., 1, None] - py
    ax, ay = obs.a[:, 0], obs.a[:, 1]
    ex, ey = obs.b[:, 0] - ax, obs.b[:, 1] - ay
    # orientation of edge endpoints w.r.t. segment, and of segment endpoints w.r.t. edge
    o1 = _cross(dx, dy, ax - px, ay - py)
    o2 = _cross(dx, dy, ax + ex - px, ay + ey - py)
    o3 = _cross(ex, ey, px - ax, py - ay)
    o4 = _cross(ex, ey, px + dx - ax, py + dy - ay)
    scale = np.abs(dx) + np.abs(dy) + 1.0
    tol = _EPS * scale * (np.abs(ex) + np.abs(ey) + 1.0)
    hit = (o1 * o2 < -tol * tol) & (o3 * o4 < -tol * tol)
    return hit.any(axis=-1).reshape(shape)


def inside_obstacle(obs: ObstacleSet, pts: np.ndarray) -> np.ndarray:
    """Return True where a point lies strictly inside some obstacle (even-odd rule)."""
    pts = np.asarray(pts, dtype=float)
    if len(obs.a) == 0:
        return np.zeros(pts.shape[:-1], dtype=bool)
    out = np.zeros(pts.shape[:-1], dtype=bool)
    start = 0
    x, y = pts[..., 0, None], pts[..., 1, None]
    for n in obs.n_poly_edges:
        a, b = obs.a[start:start + n], obs.b[start:start + n]
        start += n
        ay, by = a[:, 1], b[:, 1]
        straddle = (ay > y) != (by > y)
        with np.errstate(divide='ignore', invalid='ignore'):
            xint = a[:, 0] + (y - ay) * (b[:, 0] - a[:, 0]) / (by - ay)
        out |= (np.sum(straddle & (x < xint), axis=-1) % 2) == 1
    return out


def point_segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the distance from points to segments a-b (all broadcast over leading axes)."""
    d = b - a
    L2 = np.sum(d * d, axis=-1)
    t = np.sum((pts - a) * d, axis=-1) / np.where(L2 > 0, L2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    c = a + t[..., None] * d
    return np.hypot(pts[..., 0] - c[..., 0], pts[..., 1] - c[..., 1])


def segments_free(scenario_or_workspace, radius: float, a: np.ndarray,
                  b: np.ndarray) -> np.ndarray:
    """
    Return bool (N,): a disk of ``radius`` swept along a_i-b_i meets no obstacle interior.

    It also stays inside the workspace shrunk by ``radius``.  Same contract as
    ``tracker_planner.visibility.segments_free`` (touching a grown boundary is free).
    """
    obs = obstacle_set(_ws(scenario_or_workspace))
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    r = float(radius)
    tol = 1e-9
    ok = ((np.minimum(a, b).min(axis=1) >= r - tol)
          & (np.maximum(a[:, 0], b[:, 0]) <= obs.width - r + tol)
          & (np.maximum(a[:, 1], b[:, 1]) <= obs.height - r + tol))
    if len(obs.a) == 0:
        return ok
    ok &= ~sight_blocked(obs, a, b)
    ok &= ~inside_obstacle(obs, b) & ~inside_obstacle(obs, a)
    if r > 0:
        A, B = a[:, None, :], b[:, None, :]
        ea, eb = obs.a[None], obs.b[None]
        dmin = np.minimum.reduce([point_segment_distance(A, ea, eb),
                                  point_segment_distance(B, ea, eb),
                                  point_segment_distance(ea, A, B),
                                  point_segment_distance(eb, A, B)])
        ok &= (dmin >= r - tol).all(axis=1)
    return ok


def ray_exit(obs: ObstacleSet, origin: np.ndarray, direction: np.ndarray,
             max_dist: np.ndarray) -> np.ndarray:
    """
    Return the distance along unit rays until the first obstacle edge or wall.

    Hits closer than 1e-7 are ignored (a ray leaving a vertex does not hit its own
    edges).  The result is capped at ``max_dist`` (broadcast with the rays).
    """
    o = np.asarray(origin, dtype=float)
    u = np.asarray(direction, dtype=float)
    ox, oy = o[..., 0], o[..., 1]
    ux, uy = u[..., 0], u[..., 1]
    with np.errstate(divide='ignore', invalid='ignore'):
        tx = np.where(ux > 1e-12, (obs.width - ox) / ux,
                      np.where(ux < -1e-12, -ox / ux, np.inf))
        ty = np.where(uy > 1e-12, (obs.height - oy) / uy,
                      np.where(uy < -1e-12, -oy / uy, np.inf))
    best = np.minimum(np.minimum(tx, ty), max_dist)
    if len(obs.a):
        ax, ay = obs.a[:, 0], obs.a[:, 1]
        ex, ey = obs.b[:, 0] - ax, obs.b[:, 1] - ay
        wx, wy = ax - ox[..., None], ay - oy[..., None]
        den = _cross(ux[..., None], uy[..., None], ex, ey)
        with np.errstate(divide='ignore', invalid='ignore'):
            s = _cross(wx, wy, ex, ey) / den
            t = _cross(wx, wy, ux[..., None], uy[..., None]) / den
        valid = (np.abs(den) > 1e-12) & (s > 1e-7) & (t >= -1e-9) & (t <= 1 + 1e-9)
        best = np.minimum(best, np.where(valid, s, np.inf).min(axis=-1))
    return np.maximum(best, 0.0)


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
