"""
The segment and point predicates (the rule is in the package docstring), batched.

Each predicate runs the compiled kernel (``kernels.get('geometry')``) when it is
loaded (or the question is big enough to load it for) and its numpy twin here
otherwise; the private ``_name(k, ...)`` forms take
the kernel module (or None for the twin) explicitly, for the parity tests.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from tracker_planner.geometry import kernels
from tracker_planner.geometry.obstacles import (check_radius, Edges, obstacles, SceneLike,
                                                workspace_of)

#: Rows x edges per numpy block (bounds the temporaries).
_CHUNK_ELEMS = 1 << 20
#: Points from which the numpy inside test builds the status raster (when not built yet).
_RASTER_MIN = 4096


def _k(work: Optional[int] = None):
    return kernels.get('geometry', work)


def _edges_count(scene) -> int:
    return obstacles(scene).edges.count


def as_points(points) -> np.ndarray:
    """Return ``points`` as a float array of shape (..., 2); ValueError otherwise."""
    arr = np.asarray(points, dtype=float)
    if arr.shape[-1:] != (2,):
        raise ValueError(f'points must have shape (..., 2), got {arr.shape}')
    return arr


# ------------------------------------------------------------------ numpy twins

def _pseg(px, py, ax, ay, bx, by):
    """Return the distance from points p to segments a-b, broadcast (twin of ``_numba.pseg``)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    pos = L2 > 0
    t = np.where(pos, ((px - ax) * dx + (py - ay) * dy) / np.where(pos, L2, 1.0), 0.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    cx, cy = ax + t * dx - px, ay + t * dy - py
    return np.sqrt(cx * cx + cy * cy)


def _inside_np(edges: Edges, m: np.ndarray) -> np.ndarray:
    """Twin of ``_numba.inside_points``: strictly inside, farther than tol from every edge."""
    out = np.zeros(len(m), dtype=bool)
    if edges.count == 0 or len(m) == 0:
        return out
    if len(m) < _RASTER_MIN and 'status' not in edges.__dict__:
        return _inside_full(edges, m)         # too few points to build the raster for
    # the status raster first (as the kernel): cells no edge comes near are uniform
    x0, y0, cw, ch, gx, gy = edges.index[:6]
    status = edges.status
    sy, sx = status.shape
    fx, fy = (m[:, 0] - x0) * (sx / (gx * cw)), (m[:, 1] - y0) * (sy / (gy * ch))
    inb = (fx >= 0.0) & (fy >= 0.0) & (fx < sx) & (fy < sy)
    code = np.full(len(m), -2, dtype=np.int8)
    code[inb] = status[fy[inb].astype(np.int64), fx[inb].astype(np.int64)]
    out[:] = code == 1
    slow = np.flatnonzero(code == -1)
    if len(slow):
        out[slow] = _inside_full(edges, m[slow])
    return out


def _inside_full(edges: Edges, m: np.ndarray) -> np.ndarray:
    """Return the even-odd test of points m against all edges (no raster), beyond tol."""
    out = np.zeros(len(m), dtype=bool)
    ux, uy, vx, vy = edges.u[:, 0], edges.u[:, 1], edges.v[:, 0], edges.v[:, 1]
    ex, ey = vx - ux, vy - uy
    e2 = ex * ex + ey * ey
    tol = edges.tol
    step = max(1, _CHUNK_ELEMS // edges.count)
    for s in range(0, len(m), step):
        mx, my = m[s:s + step, 0:1], m[s:s + step, 1:2]
        # even-odd crossing number over all rings (the union's components have
        # disjoint interiors, so global parity is per-component parity)
        straddle = (uy > my) != (vy > my)
        with np.errstate(divide='ignore', invalid='ignore'):
            x_cross = ux + (my - uy) * ex / ey
        odd = np.count_nonzero(straddle & (mx < x_cross), axis=1) % 2 == 1
        t = np.clip(((mx - ux) * ex + (my - uy) * ey) / e2, 0.0, 1.0)
        d2 = (ux + t * ex - mx) ** 2 + (uy + t * ey - my) ** 2
        near = (d2 <= tol * tol).any(axis=1)
        out[s:s + step] = odd & ~near
    return out


def _blocked_np(edges: Edges, a: np.ndarray, b: np.ndarray, r: float = 0.0) -> np.ndarray:
    """Twin of ``_numba.blocked_segments``: a_i-b_i meets the interior, or is nearer than r."""
    n = len(a)
    out = np.zeros(n, dtype=bool)
    if edges.count == 0 or n == 0:
        return out
    # only edges whose box meets the segments' box (grown) can cross, touch or come near
    # one (the inside test still counts every edge)
    grow = max(r, 0.0) + edges.tol
    lo = np.minimum(a.min(axis=0), b.min(axis=0)) - grow
    hi = np.maximum(a.max(axis=0), b.max(axis=0)) + grow
    near = np.all((np.maximum(edges.u, edges.v) >= lo) & (np.minimum(edges.u, edges.v) <= hi),
                  axis=1)
    u, v = edges.u[near], edges.v[near]
    step = max(1, _CHUNK_ELEMS // max(1, len(u)))
    for s in range(0, n, step):
        out[s:s + step] = _blocked_block(edges, u, v, a[s:s + step], b[s:s + step], r)
    return out


def _blocked_block(edges: Edges, u: np.ndarray, v: np.ndarray, a: np.ndarray, b: np.ndarray,
                   r: float) -> np.ndarray:
    tol = edges.tol
    ux, uy = u[None, :, 0], u[None, :, 1]
    vx, vy = v[None, :, 0], v[None, :, 1]
    ax, ay = a[:, 0:1], a[:, 1:2]
    bx, by = b[:, 0:1], b[:, 1:2]
    dx, dy = bx - ax, by - ay
    len_d = np.sqrt(dx * dx + dy * dy)
    degenerate = len_d[:, 0] <= tol
    len_d = np.where(len_d > tol, len_d, 1.0)
    # orientations, as signed distances x length (cross products): u_j, v_j against line ab
    o1 = dx * (uy - ay) - dy * (ux - ax)
    o2 = dx * (vy - ay) - dy * (vx - ax)
    t_ab = tol * len_d
    s1 = np.sign(o1) * (np.abs(o1) > t_ab)
    s2 = np.sign(o2) * (np.abs(o2) > t_ab)
    blocked = np.zeros(len(a), dtype=bool)
    # a and b against edge j, only where u_j and v_j lie on opposite sides of line ab
    ri, ci = np.nonzero((s1 * s2) < 0)
    if len(ri):
        ex, ey = v[ci, 0] - u[ci, 0], v[ci, 1] - u[ci, 1]
        t_e = tol * np.hypot(ex, ey)
        o3 = ex * (a[ri, 1] - u[ci, 1]) - ey * (a[ri, 0] - u[ci, 0])
        o4 = ex * (b[ri, 1] - u[ci, 1]) - ey * (b[ri, 0] - u[ci, 0])
        s3 = np.sign(o3) * (np.abs(o3) > t_e)
        s4 = np.sign(o4) * (np.abs(o4) > t_e)
        blocked[ri[(s3 * s4) < 0]] = True
    if r > 0:
        d = np.minimum(np.minimum(_pseg(ax, ay, ux, uy, vx, vy), _pseg(bx, by, ux, uy, vx, vy)),
                       np.minimum(_pseg(ux, uy, ax, ay, bx, by), _pseg(vx, vy, ax, ay, bx, by)))
        blocked |= (d < r - tol).any(axis=1)
    # vertices u_j (every vertex starts one edge) touching the open segment
    ri, ci = np.nonzero((s1 == 0) & ~degenerate[:, None])
    t_u = ((u[ci, 0] - a[ri, 0]) * (b[ri, 0] - a[ri, 0])
           + (u[ci, 1] - a[ri, 1]) * (b[ri, 1] - a[ri, 1])) / (len_d[ri, 0] * len_d[ri, 0])
    t_tol = tol / len_d[ri, 0]
    hit_c = (t_u > t_tol) & (t_u < 1.0 - t_tol)
    ri, ci, t_u = ri[hit_c], ci[hit_c], t_u[hit_c]
    has_contact = np.zeros(len(a), dtype=bool)
    has_contact[ri] = True

    todo = ~blocked & ~has_contact
    if todo.any():
        mid = 0.5 * (a[todo] + b[todo])
        blocked[todo] = _inside_np(edges, mid)
    todo = np.flatnonzero(~blocked & has_contact)
    if len(todo):
        slot = np.full(len(a), -1)
        slot[todo] = np.arange(len(todo))
        keep = slot[ri] >= 0
        ts = np.full((len(todo), u.shape[0]), np.nan)
        ts[slot[ri[keep]], ci[keep]] = t_u[keep]
        ts = np.concatenate([np.zeros((len(todo), 1)), ts,
                             np.ones((len(todo), 1))], axis=1)
        ts.sort(axis=1)                              # NaNs go last
        lo, hi = ts[:, :-1], ts[:, 1:]
        ok = ~np.isnan(hi) & (hi - lo > 0.0)
        rows, cols = np.nonzero(ok)
        tm = 0.5 * (lo[rows, cols] + hi[rows, cols])
        aa, bb = a[todo[rows]], b[todo[rows]]
        pts = aa + tm[:, None] * (bb - aa)
        inside = _inside_np(edges, pts)
        hit = np.zeros(len(todo), dtype=bool)
        np.logical_or.at(hit, rows, inside)
        blocked[todo] = hit
    return blocked


def _blocked(k, edges: Edges, a: np.ndarray, b: np.ndarray, r: float = 0.0,
             todo: Optional[np.ndarray] = None) -> np.ndarray:
    """Return the blocked flags of a_i-b_i (N, 2) for the rows ``todo`` (bool, default all)."""
    n = len(a)
    todo = np.ones(n, dtype=bool) if todo is None else todo
    out = np.zeros(n, dtype=bool)
    if edges.count == 0 or not todo.any():
        return out
    if k is None:
        idx = np.flatnonzero(todo)
        out[idx] = _blocked_np(edges, a[idx], b[idx], r)
        return out
    out[:] = todo
    k.blocked_segments(np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float),
                       float(r), *edges.blocker, out)
    return out


# ------------------------------------------------------------------ public predicates

def in_workspace(scene: SceneLike, points, margin: float = 0.0) -> np.ndarray:
    """
    Return True where points (..., 2) lie in the closed workspace shrunk by ``margin``.

    With ``margin`` > 0 the test allows the tolerance (a point ``margin - tol``
    from a wall is inside).
    """
    ws = workspace_of(scene)
    p = as_points(points)
    tol = obstacles(ws).tol if margin > 0 else 0.0
    lo, hi_x, hi_y = margin - tol, ws.width - margin + tol, ws.height - margin + tol
    x, y = p[..., 0], p[..., 1]
    return (x >= lo) & (x <= hi_x) & (y >= lo) & (y <= hi_y)


def inside_obstacle(scene: SceneLike, points) -> np.ndarray:
    """Return True where a point (..., 2) lies strictly inside the obstacles (beyond tol)."""
    n = int(np.prod(np.shape(points)[:-1]))
    return _inside_obstacle(_k(n * _edges_count(scene)), scene, points)


def _inside_obstacle(k, scene: SceneLike, points) -> np.ndarray:
    edges = obstacles(scene).edges
    p = as_points(points)
    shape = p.shape[:-1]
    flat = np.ascontiguousarray(p.reshape(-1, 2))
    if k is None or edges.count == 0:
        return _inside_np(edges, flat).reshape(shape)
    out = np.zeros(len(flat), dtype=np.bool_)
    k.inside_points(flat, *edges.blocker, out)
    return out.reshape(shape)


def _range_ok(dist: np.ndarray, min_range: float, max_range: float,
              distance_band: Optional[tuple[float, float]]) -> np.ndarray:
    ok = (dist >= min_range) & (dist <= max_range)
    if distance_band is not None:
        ok &= (dist >= distance_band[0]) & (dist <= distance_band[1])
    return ok


def segments_visible(scene: SceneLike, a, b, min_range: float = 0.0,
                     max_range: float = math.inf,
                     distance_band: Optional[tuple[float, float]] = None) -> np.ndarray:
    """
    Return, for each pair (a_i, b_i), whether a_i sees b_i.

    ``a`` and ``b`` have shape (..., 2) (broadcast together); the result has
    the broadcast shape without the last axis.  True iff both points lie in
    the closed workspace, the segment meets no obstacle interior (grazing is
    visible) and ``min_range <= |ab| <= max_range`` (and within
    ``distance_band`` when given).

    Examples
    --------
    >>> from tracker_planner.scenario import Workspace
    >>> ws = Workspace(10, 10, (((4, 4), (6, 4), (6, 6), (4, 6)),))
    >>> segments_visible(ws, [[1, 5], [1, 4]], [[9, 5], [9, 4]]).tolist()
    [False, True]

    """
    n = max(int(np.prod(np.shape(a)[:-1])), int(np.prod(np.shape(b)[:-1])))
    return _segments_visible(_k(n * _edges_count(scene)), scene, a, b, min_range, max_range,
                             distance_band)


def _segments_visible(k, scene, a, b, min_range=0.0, max_range=math.inf,
                      distance_band=None) -> np.ndarray:
    ws = workspace_of(scene)
    a, b = np.broadcast_arrays(as_points(a), as_points(b))
    shape = a.shape[:-1]
    a, b = a.reshape(-1, 2), b.reshape(-1, 2)
    dist = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
    ok = in_workspace(ws, a) & in_workspace(ws, b)
    ok &= _range_ok(dist, min_range, max_range, distance_band)
    ok &= ~_blocked(k, obstacles(ws).edges, a, b, 0.0, ok)
    return ok.reshape(shape)


def visible_mask(scene: SceneLike, p, points, min_range: float = 0.0,
                 max_range: float = math.inf,
                 distance_band: Optional[tuple[float, float]] = None) -> np.ndarray:
    """
    Return which of ``points`` (shape (..., 2)) the observer at p sees.

    The result is a bool array of shape ``points.shape[:-1]``.  See
    :func:`segments_visible` for the rule.
    """
    p = as_points(p).reshape(2)
    return segments_visible(scene, p, as_points(points), min_range, max_range, distance_band)


def is_visible(scene: SceneLike, p, q, min_range: float = 0.0, max_range: float = math.inf,
               distance_band: Optional[tuple[float, float]] = None) -> bool:
    """Return whether the observer at p sees q (the scalar form of :func:`visible_mask`)."""
    return bool(segments_visible(scene, as_points(p).reshape(2), as_points(q).reshape(2),
                                 min_range, max_range, distance_band))


def visible_from(scenario, viewpoints, pts) -> np.ndarray:
    """
    Return bool (N, P): point j is seen from viewpoint i, within the scenario's sensor ranges.

    The sensor is taken as omnidirectional (the turret keeps the camera on the
    target, Sec. 4.2); the rule is :func:`segments_visible`'s.
    """
    n = int(np.prod(np.shape(viewpoints)[:-1])) * int(np.prod(np.shape(pts)[:-1]))
    return _visible_from(_k(n * _edges_count(scenario)), scenario, viewpoints, pts)


def _visible_from(k, scenario, viewpoints, pts) -> np.ndarray:
    views = np.ascontiguousarray(as_points(viewpoints).reshape(-1, 2))
    p = np.ascontiguousarray(as_points(pts).reshape(-1, 2))
    sensor = scenario.sensor
    if k is None:
        return _segments_visible(None, scenario, views[:, None, :], p[None, :, :],
                                 sensor.min_range, sensor.max_range)
    obs = obstacles(scenario)
    out = np.empty((len(views), len(p)), dtype=np.bool_)
    k.visible_pairs(views, p, float(sensor.min_range), float(sensor.max_range), obs.width,
                    obs.height, *obs.blocker, out)
    return out


def segments_free(scene: SceneLike, radius: float, a, b) -> np.ndarray:
    """
    Return, for each pair (a_i, b_i), whether a disc of ``radius`` can move straight a_i -> b_i.

    Shapes as in :func:`segments_visible`.  True iff both ends lie in the
    workspace shrunk by ``radius`` and the disc swept along the segment meets no
    obstacle interior: the segment is not blocked and no obstacle edge is nearer
    than ``radius`` (touching is free; both within the tolerance).  Radius 0 is
    the sight rule without ranges.
    """
    n = max(int(np.prod(np.shape(a)[:-1])), int(np.prod(np.shape(b)[:-1])))
    return _segments_free(_k(n * _edges_count(scene)), scene, radius, a, b)


def _segments_free(k, scene: SceneLike, radius: float, a, b) -> np.ndarray:
    ws = workspace_of(scene)
    r = check_radius(radius)
    a, b = np.broadcast_arrays(as_points(a), as_points(b))
    shape = a.shape[:-1]
    a, b = a.reshape(-1, 2), b.reshape(-1, 2)
    ok = in_workspace(ws, a, r) & in_workspace(ws, b, r)
    ok &= ~_blocked(k, obstacles(ws).edges, a, b, r, ok)
    return ok.reshape(shape)


def point_segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the distance from points to segments a-b (all broadcast over leading axes)."""
    return _pseg(pts[..., 0], pts[..., 1], a[..., 0], a[..., 1], b[..., 0], b[..., 1])


def clearance(scene: SceneLike, points) -> np.ndarray:
    """Return the distance from each (N, 2) point to the nearest obstacle edge or wall."""
    obs = obstacles(scene)
    pts = as_points(points).reshape(-1, 2)
    walls = np.minimum(np.minimum(pts[:, 0], obs.width - pts[:, 0]),
                       np.minimum(pts[:, 1], obs.height - pts[:, 1]))
    e = obs.edges
    if e.count == 0:
        return walls
    d = point_segment_distance(pts[:, None], e.u[None], e.v[None]).min(axis=1)
    return np.minimum(walls, d)


def points_free(scene: SceneLike, radius: float, points) -> np.ndarray:
    """Return True where a disc of ``radius`` centred on the point is free (a zero-length move)."""
    p = as_points(points)
    return segments_free(scene, radius, p, p)


def reach_max(ends: np.ndarray, grid: np.ndarray, value: np.ndarray, reach: float) -> np.ndarray:
    """Return (N, P): the largest ``value[g]`` (or 0) over the points grid_g within ``reach``."""
    return _reach_max(_k(len(ends) * len(grid)), ends, grid, value, reach)


def _reach_max(k, ends, grid, value, reach) -> np.ndarray:
    ends = np.ascontiguousarray(ends, dtype=float)
    grid = np.ascontiguousarray(grid, dtype=float)
    value = np.ascontiguousarray(value, dtype=float)
    if k is None:
        near = np.hypot(*(ends[:, None, :] - grid[None]).transpose(2, 0, 1)) <= reach
        return np.maximum(np.where(near[:, :, None], value[None], 0.0).max(axis=1, initial=0.0),
                          0.0)
    out = np.empty((len(ends), value.shape[1]))
    k.reach_max(ends, grid, value, float(reach), out)
    return out


def unit(angle_rad) -> np.ndarray:
    """Return unit vectors (..., 2) for the angles."""
    angle_rad = np.asarray(angle_rad, dtype=float)
    return np.stack([np.cos(angle_rad), np.sin(angle_rad)], axis=-1)


def wrap(angle_rad):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle_rad) + math.pi) % (2 * math.pi) - math.pi
