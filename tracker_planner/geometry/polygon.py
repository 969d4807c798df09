"""
The exact visibility polygon (Sec. 2 of the paper): the region a point sees, by angular sweep.

The region is the closed set of q whose segment to the point meets no obstacle
interior (the predicates' rule, see the package docstring), clipped to the
sensor annulus.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from tracker_planner.geometry.obstacles import (Edges, free_space, free_space_edges, SceneLike,
                                                workspace_of)
from tracker_planner.geometry.predicates import as_points, in_workspace

# --------------------------------------------------------------------------- visibility polygon

ANG_EPS = 1e-12          # directions closer than this (rad) are one sweep event
RANGE_QUAD_SEGS = 64     # chords per quarter circle of the sensor-range discs


class _ActiveEdges:
    """
    Indexed binary min-heap of the edges crossed by the current sweep ray.

    Ordered by "closer to p along a common ray".  Edges never cross, so that
    order is the same for every ray both edges span: a heap built under earlier
    rays stays valid.  The comparison uses orientation tests only (edges are
    relative to p at the origin, oriented counter-clockwise as seen from p).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, tol: float) -> None:
        self.ax, self.ay = a[:, 0].tolist(), a[:, 1].tolist()
        self.bx, self.by = b[:, 0].tolist(), b[:, 1].tolist()
        self.tol = (tol * np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])).tolist()
        self.heap: list[int] = []
        self.pos: dict[int, int] = {}
        self.mid = (1.0, 0.0)

    def _side(self, e: int, x: float, y: float) -> int:
        """Return +1 (p's side of edge e's line), -1 (far side) or 0 (on it)."""
        ax, ay = self.ax[e], self.ay[e]
        o = (self.bx[e] - ax) * (y - ay) - (self.by[e] - ay) * (x - ax)
        return 1 if o > self.tol[e] else (-1 if o < -self.tol[e] else 0)

    def _range(self, e: int) -> float:
        dx, dy = self.mid
        ex, ey = self.bx[e] - self.ax[e], self.by[e] - self.ay[e]
        return (self.ax[e] * ey - self.ay[e] * ex) / (dx * ey - dy * ex)

    def closer(self, e: int, f: int) -> bool:
        """Return True when edge e is in front of edge f (nearer p)."""
        s1 = self._side(e, self.bx[f], self.by[f])
        s2 = self._side(e, self.ax[f], self.ay[f])
        if s1 <= 0 and s2 <= 0 and (s1 or s2):
            return True                      # f lies behind e's line
        if s1 >= 0 and s2 >= 0 and (s1 or s2):
            return False                     # f lies on p's side of e's line
        s1 = self._side(f, self.bx[e], self.by[e])
        s2 = self._side(f, self.ax[e], self.ay[e])
        if s1 <= 0 and s2 <= 0 and (s1 or s2):
            return False
        if s1 >= 0 and s2 >= 0 and (s1 or s2):
            return True
        return self._range(e) < self._range(f)   # collinear: either is right

    def top(self) -> Optional[int]:
        """Return the nearest active edge, or None."""
        return self.heap[0] if self.heap else None

    def _swap(self, i: int, j: int) -> None:
        h = self.heap
        h[i], h[j] = h[j], h[i]
        self.pos[h[i]] = i
        self.pos[h[j]] = j

    def _up(self, i: int) -> None:
        h = self.heap
        while i > 0:
            parent = (i - 1) >> 1
            if not self.closer(h[i], h[parent]):
                break
            self._swap(i, parent)
            i = parent

    def _down(self, i: int) -> None:
        h = self.heap
        n = len(h)
        while True:
            best, left = i, 2 * i + 1
            if left < n and self.closer(h[left], h[best]):
                best = left
            if left + 1 < n and self.closer(h[left + 1], h[best]):
                best = left + 1
            if best == i:
                return
            self._swap(i, best)
            i = best

    def push(self, e: int) -> None:
        """Insert edge e."""
        self.heap.append(e)
        self.pos[e] = len(self.heap) - 1
        self._up(len(self.heap) - 1)

    def remove(self, e: int) -> None:
        """Remove edge e (it must be present)."""
        i = self.pos.pop(e)
        last = self.heap.pop()
        if i < len(self.heap):
            self.heap[i] = last
            self.pos[last] = i
            self._up(i)
            self._down(self.pos[last])


def _even_odd(rings: Edges, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Even-odd crossing test of points (x, y) against all rings, no tolerance."""
    ux, uy, vx, vy = rings.u[:, 0], rings.u[:, 1], rings.v[:, 0], rings.v[:, 1]
    xs, ys = x[:, None], y[:, None]
    straddle = (uy > ys) != (vy > ys)
    with np.errstate(divide='ignore', invalid='ignore'):
        x_cross = ux + (ys - uy) * (vx - ux) / (vy - uy)
    return np.count_nonzero(straddle & (xs < x_cross), axis=1) % 2 == 1


def _sweep(rings: Edges, p: np.ndarray) -> BaseGeometry:
    """
    Return the region of points seen from p inside the closed region bounded by rings.

    An angular sweep over the ring vertices (sorted once, O(n log n)) with the
    edges crossed by the sweep ray kept in :class:`_ActiveEdges`.  Between two
    consecutive event directions the nearest edge is fixed, so the region is
    a fan of triangles (p, hit at theta_k, hit at theta_k+1).
    """
    tol = rings.tol
    u, v = rings.u - p, rings.v - p
    cr = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    len_e = np.hypot(*(v - u).T)
    # vertices: directions and event groups
    pts = np.concatenate([u, v])
    r = np.hypot(pts[:, 0], pts[:, 1])
    far = r > tol
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    ang = np.where(ang > math.pi - ANG_EPS, ang - 2 * math.pi, ang)
    idx = np.flatnonzero(far)
    if len(idx) == 0:
        return Polygon()
    order = idx[np.argsort(ang[idx], kind='stable')]
    sorted_ang = ang[order]
    new_group = np.concatenate([[True], np.diff(sorted_ang) > ANG_EPS])
    gid_sorted = np.cumsum(new_group) - 1
    n_groups = int(gid_sorted[-1]) + 1
    gid = np.full(len(pts), -1)
    gid[order] = gid_sorted
    first = order[new_group]                      # representative vertex per group
    theta = sorted_ang[new_group]
    rep = pts[first]
    n_edges = len(u)
    gu, gv = gid[:n_edges], gid[n_edges:]
    # edges seen edge-on (p on their line) or within one direction hide nothing
    use = (np.abs(cr) > tol * len_e) & (gu >= 0) & (gv >= 0) & (gu != gv)
    ccw = cr > 0
    a = np.where(ccw[:, None], u, v)
    b = np.where(ccw[:, None], v, u)
    g_start = np.where(ccw, gu, gv)
    g_end = np.where(ccw, gv, gu)
    starts: list[list[int]] = [[] for _ in range(n_groups)]
    ends: list[list[int]] = [[] for _ in range(n_groups)]
    for e in np.flatnonzero(use).tolist():
        starts[int(g_start[e])].append(e)
        ends[int(g_end[e])].append(e)
    theta_next = np.append(theta[1:], theta[0] + 2 * math.pi)
    mids = 0.5 * (theta + theta_next)
    mid_dirs = np.stack([np.cos(mids), np.sin(mids)], axis=1)
    blocked = _blocked_wedges(rings, p, mid_dirs)

    act = _ActiveEdges(a, b, tol)
    act.mid = tuple(mid_dirs[-1])
    for e in np.flatnonzero(use & (g_start > g_end)).tolist():
        act.push(e)                                # edges across the start direction
    a_l, b_l = a.tolist(), b.tolist()
    gs_l, ge_l = g_start.tolist(), g_end.tolist()
    rep_l = rep.tolist()

    def hit(e: int, k: int) -> tuple[float, float]:
        if gs_l[e] == k:
            return tuple(a_l[e])
        if ge_l[e] == k:
            return tuple(b_l[e])
        (ax, ay), (bx, by) = a_l[e], b_l[e]
        dx, dy = rep_l[k]
        ex, ey = bx - ax, by - ay
        s = (ax * ey - ay * ex) / (dx * ey - dy * ex)
        return (s * dx, s * dy)

    fan = []                                       # per interval: (start, end) or None
    for k in range(n_groups):
        for e in ends[k]:
            act.remove(e)
        act.mid = tuple(mid_dirs[k])
        for e in starts[k]:
            act.push(e)
        e = act.top()
        if e is None or blocked[k]:
            fan.append(None)
        else:
            fan.append((hit(e, k), hit(e, (k + 1) % n_groups), e))
    return _fan_polygon(fan, p)


def _blocked_wedges(rings: Edges, p: np.ndarray, mid_dirs: np.ndarray) -> np.ndarray:
    """
    Return, per sweep interval, whether rays from p leave the region at once.

    Only possible when p lies on the boundary; then the test points at a
    distance below the nearest non-incident edge are classified exactly.
    """
    ux, uy = rings.u[:, 0] - p[0], rings.u[:, 1] - p[1]
    ex, ey = rings.v[:, 0] - rings.u[:, 0], rings.v[:, 1] - rings.u[:, 1]
    t = np.clip(-(ux * ex + uy * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    dist = np.hypot(ux + t * ex, uy + t * ey)
    if dist.min() > rings.tol:
        return np.zeros(len(mid_dirs), dtype=bool)
    others = dist[dist > rings.tol]
    reach = 0.25 * (others.min() if len(others) else rings.tol * 1e6)
    test = p + reach * mid_dirs
    return ~_even_odd(rings, test[:, 0], test[:, 1])


def _fan_polygon(fan: list, p: np.ndarray) -> BaseGeometry:
    """Assemble the sweep's triangle fan (relative to p) into shapely polygons."""
    px, py = float(p[0]), float(p[1])
    n = len(fan)
    if all(f is not None for f in fan):
        runs = [list(range(n))]
        closed = True
    else:
        closed = False
        k0 = next(k for k in range(n) if fan[k] is None)
        runs, cur = [], []
        for j in range(1, n + 1):
            k = (k0 + j) % n
            if fan[k] is None:
                if cur:
                    runs.append(cur)
                cur = []
            else:
                cur.append(k)
        if cur:
            runs.append(cur)
    polys = []
    for run in runs:
        ring = [] if closed else [(0.0, 0.0)]
        for j, k in enumerate(run):
            start, end, edge = fan[k]
            # consecutive intervals on one edge: their shared ray point is not a vertex
            prev = run[j - 1] if (j or closed) else None
            if prev is None or fan[prev][2] != edge:
                ring.append(start)
            nxt = run[(j + 1) % len(run)] if (j + 1 < len(run) or closed) else None
            if nxt is None or fan[nxt][2] != edge:
                ring.append(end)
        if not closed:
            ring.append((0.0, 0.0))
        ring = [pt for i, pt in enumerate(ring) if pt != ring[i - 1]] or ring[:1]
        poly = Polygon([(x + px, y + py) for x, y in ring]) if len(ring) >= 3 else Polygon()
        if not poly.is_valid:
            poly = shapely.make_valid(poly)
        polys.append(poly)
    polygonal = [g for poly in polys for g in shapely.get_parts(poly)
                 if isinstance(g, Polygon) and not g.is_empty and g.area > 0]
    if not polygonal:
        return Polygon()
    return polygonal[0] if len(polygonal) == 1 else shapely.union_all(polygonal)


def visibility_polygon(scenario_or_workspace: SceneLike, point, min_range: float = 0.0,
                       max_range: float = math.inf) -> BaseGeometry:
    """
    Return the exact region seen from ``point``, clipped to the sensor annulus.

    The closed set of q with the segment point-q in the free space (see
    :func:`segments_visible`), as a shapely Polygon (MultiPolygon when the
    point sits where obstacles touch); empty when the point is not in the
    closed free space :func:`free_space` (outside the workspace, inside an
    obstacle, or where only a zero-area set is visible).  Computed by an angular sweep over the
    obstacle and workspace vertices, O(n log n) for n vertices.  Its vertices
    are obstacle vertices and ray-edge intersections; zero-width spikes (a
    ray threading a single point where two obstacles touch) are left out.
    With ``min_range > 0`` or a finite ``max_range`` the region is clipped
    by discs of ``RANGE_QUAD_SEGS`` chords per quarter circle, inscribed in
    the true circles.

    Examples
    --------
    >>> from tracker_planner.scenario import Workspace
    >>> ws = Workspace(10, 10, (((4, 4), (6, 4), (6, 6), (4, 6)),))
    >>> round(visibility_polygon(ws, (5, 1)).area, 6)   # 100 - square 4 - shadow 20
    76.0

    """
    ws = workspace_of(scenario_or_workspace)
    p = as_points(point).reshape(2)
    if not np.all(np.isfinite(p)):
        raise ValueError(f'point must be finite, got {p.tolist()}')
    rings = free_space_edges(ws)
    if not in_workspace(ws, p) or not shapely.dwithin(free_space(ws), shapely.Point(p),
                                                      rings.tol):
        return Polygon()     # outside, inside an obstacle, or on a wall-side obstacle edge
    region = _sweep(rings, p)
    if region.is_empty:
        return region
    centre = shapely.Point(p)
    if math.isfinite(max_range):
        region = region.intersection(centre.buffer(max_range, quad_segs=RANGE_QUAD_SEGS))
    if min_range > 0:
        region = region.difference(centre.buffer(min_range, quad_segs=RANGE_QUAD_SEGS))
    return region
