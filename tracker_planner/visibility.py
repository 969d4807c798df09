"""
Exact visibility geometry in a polygonal workspace (Sec. 2 of the paper).

The observer at p sees a point q when the segment pq meets no obstacle
interior (grazing a boundary -- touching a vertex, running along an edge --
is visible), both points lie in the closed workspace rectangle and the range
conditions hold.  Obstacles are solid: touching obstacles form one solid, so
the *union* of the obstacles is what blocks (a seam between two obstacles that
share an edge blocks sight; a single shared corner does not).

Decisions are exact up to a distance tolerance of ``EPS_REL`` times the
workspace size: a segment passing that close to a vertex or an edge counts as
grazing it.  Scenario coordinates on a lattice (integers, multiples of 1/2^k)
are decided exactly.

The module uses numpy and shapely, plus a numba kernel for large segment
batches (``_visibility_numba``, same decisions); no ROS, no plotting.
Everything accepts a ``Scenario`` or a ``Workspace``; per-workspace geometry
and edge arrays are cached.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Optional, Union

import numpy as np
import shapely
from shapely.geometry import box, Polygon
from shapely.geometry.base import BaseGeometry
from tracker_planner.scenario import Scenario, Workspace

SceneLike = Union[Scenario, Workspace]

EPS_REL = 1e-9           # distance tolerance relative to max(width, height)
_CHUNK_ELEMS = 1 << 20   # rows * edges per numpy block (bounds temporary memory)
BUFFER_QUAD_SEGS = 16    # arc segments per quarter circle in grown obstacles


def _workspace(scene: SceneLike) -> Workspace:
    ws = getattr(scene, 'workspace', scene)
    if not isinstance(ws, Workspace):
        raise TypeError(f'expected a Scenario or Workspace, got {type(scene).__name__}')
    return ws


# --------------------------------------------------------------------------- edge sets

@dataclass(frozen=True, eq=False)
class _Edges:
    """The boundary rings of a polygonal region, as edge arrays (u_j -> v_j)."""

    u: np.ndarray      # (E, 2)
    v: np.ndarray      # (E, 2)
    tol: float         # distance tolerance

    @property
    def count(self) -> int:
        return len(self.u)

    @functools.cached_property
    def index(self) -> tuple:
        """
        Return a uniform-grid index of the edges for the compiled kernel.

        (x0, y0, cell_w, cell_h, gx, gy, start, items): the edges overlapping
        cell c = iy * gx + ix (bounding boxes grown by 4 tol) are
        ``items[start[c]:start[c + 1]]``.
        """
        margin = 4.0 * self.tol
        lo = np.minimum(self.u, self.v) - margin
        hi = np.maximum(self.u, self.v) + margin
        x0, y0 = lo.min(axis=0)
        x1, y1 = hi.max(axis=0)
        g = int(np.clip(math.ceil(math.sqrt(self.count)), 1, 256))
        cw, ch = (x1 - x0) / g, (y1 - y0) / g       # > 0: the margin is > 0

        def cell(x, origin, size):
            return np.clip(np.floor((x - origin) / size), 0, g - 1).astype(np.int64)

        ix0, ix1 = cell(lo[:, 0], x0, cw), cell(hi[:, 0], x0, cw)
        iy0, iy1 = cell(lo[:, 1], y0, ch), cell(hi[:, 1], y0, ch)
        cells, edges = [], []
        for j in range(self.count):
            xs = np.arange(ix0[j], ix1[j] + 1)
            ys = np.arange(iy0[j], iy1[j] + 1)
            cells.append((ys[:, None] * g + xs[None, :]).ravel())
            edges.append(np.full(len(xs) * len(ys), j, dtype=np.int64))
        cells_a, edges_a = np.concatenate(cells), np.concatenate(edges)
        order = np.argsort(cells_a, kind='stable')
        start = np.searchsorted(cells_a[order], np.arange(g * g + 1)).astype(np.int64)
        return (float(x0), float(y0), float(cw), float(ch), g, g, start,
                np.ascontiguousarray(edges_a[order]))

    def strictly_inside(self, m: np.ndarray) -> np.ndarray:
        """
        Return, for points m (M, 2), whether each lies in the region's interior.

        A point within ``tol`` of the boundary is not strictly inside.
        """
        out = np.zeros(len(m), dtype=bool)
        if self.count == 0 or len(m) == 0:
            return out
        ux, uy, vx, vy = self.u[:, 0], self.u[:, 1], self.v[:, 0], self.v[:, 1]
        ex, ey = vx - ux, vy - uy
        e2 = ex * ex + ey * ey
        step = max(1, _CHUNK_ELEMS // self.count)
        for s in range(0, len(m), step):
            mx, my = m[s:s + step, 0:1], m[s:s + step, 1:2]
            # even-odd crossing number over all rings (the union's components
            # have disjoint interiors, so global parity is per-component parity)
            straddle = (uy > my) != (vy > my)
            with np.errstate(divide='ignore', invalid='ignore'):
                x_cross = ux + (my - uy) * ex / ey
            odd = np.count_nonzero(straddle & (mx < x_cross), axis=1) % 2 == 1
            # distance to the boundary
            t = np.clip(((mx - ux) * ex + (my - uy) * ey) / e2, 0.0, 1.0)
            d2 = (ux + t * ex - mx) ** 2 + (uy + t * ey - my) ** 2
            near = (d2 <= self.tol * self.tol).any(axis=1)
            out[s:s + step] = odd & ~near
        return out

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """
        Return, for segments a_i-b_i (N, 2), whether each meets the region's interior.

        Blocked iff the segment properly crosses an edge, or the midpoint of a
        sub-segment between consecutive boundary contacts lies strictly inside.
        """
        n = len(a)
        out = np.zeros(n, dtype=bool)
        if self.count == 0 or n == 0:
            return out
        if n * self.count >= NUMBA_MIN_WORK and _numba_kernel() is not None:
            a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
            _numba_kernel().blocked_indexed(a, b, self.u, self.v, self.tol, *self.index, out)
            return out
        step = max(1, _CHUNK_ELEMS // self.count)
        for s in range(0, n, step):
            out[s:s + step] = self._blocked_block(a[s:s + step], b[s:s + step])
        return out

    def _blocked_block(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        tol = self.tol
        ux, uy = self.u[None, :, 0], self.u[None, :, 1]
        vx, vy = self.v[None, :, 0], self.v[None, :, 1]
        ax, ay = a[:, 0:1], a[:, 1:2]
        bx, by = b[:, 0:1], b[:, 1:2]
        dx, dy = bx - ax, by - ay
        len_d = np.hypot(dx, dy)
        degenerate = len_d[:, 0] <= tol
        len_d = np.where(len_d > tol, len_d, 1.0)
        ex, ey = vx - ux, vy - uy
        len_e = np.hypot(ex, ey)
        # orientations, as signed distances x length (cross products)
        o1 = dx * (uy - ay) - dy * (ux - ax)      # u_j relative to line ab
        o2 = dx * (vy - ay) - dy * (vx - ax)      # v_j relative to line ab
        o3 = ex * (ay - uy) - ey * (ax - ux)      # a relative to edge j
        o4 = ex * (by - uy) - ey * (bx - ux)      # b relative to edge j
        t_ab = tol * len_d
        t_e = tol * len_e
        s1 = np.sign(o1) * (np.abs(o1) > t_ab)
        s2 = np.sign(o2) * (np.abs(o2) > t_ab)
        s3 = np.sign(o3) * (np.abs(o3) > t_e)
        s4 = np.sign(o4) * (np.abs(o4) > t_e)
        proper = ((s1 * s2) < 0) & ((s3 * s4) < 0)
        blocked = proper.any(axis=1)
        # vertices u_j (every vertex starts one edge) touching the open segment
        t_u = ((ux - ax) * dx + (uy - ay) * dy) / (len_d * len_d)
        t_tol = tol / len_d
        contact = (s1 == 0) & (t_u > t_tol) & (t_u < 1.0 - t_tol) & ~degenerate[:, None]
        has_contact = contact.any(axis=1)

        todo = ~blocked & ~has_contact
        if todo.any():
            mid = 0.5 * (a[todo] + b[todo])
            blocked[todo] = self.strictly_inside(mid)
        todo = np.flatnonzero(~blocked & has_contact)
        if len(todo):
            ts = np.where(contact[todo], t_u[todo], np.nan)
            ts = np.concatenate([np.zeros((len(todo), 1)), ts,
                                 np.ones((len(todo), 1))], axis=1)
            ts.sort(axis=1)                              # NaNs go last
            lo, hi = ts[:, :-1], ts[:, 1:]
            ok = ~np.isnan(hi) & (hi - lo > 0.0)
            rows, cols = np.nonzero(ok)
            tm = 0.5 * (lo[rows, cols] + hi[rows, cols])
            aa, bb = a[todo[rows]], b[todo[rows]]
            pts = aa + tm[:, None] * (bb - aa)
            inside = self.strictly_inside(pts)
            hit = np.zeros(len(todo), dtype=bool)
            np.logical_or.at(hit, rows, inside)
            blocked[todo] = hit
        return blocked


NUMBA_MIN_WORK = 20_000    # segments x edges from which the compiled kernel is used


@functools.lru_cache(maxsize=1)
def _numba_kernel():
    """Return the compiled kernel module, or None (no numba, or TRACKER_PLANNER_NO_NUMBA set)."""
    import os
    if os.environ.get('TRACKER_PLANNER_NO_NUMBA'):
        return None
    try:
        from tracker_planner import _visibility_numba
    except ImportError:        # pragma: no cover - numba is a declared dependency
        return None
    return _visibility_numba


def _rings_of(geometry: BaseGeometry) -> list[np.ndarray]:
    rings = []
    for part in shapely.get_parts(geometry):
        if isinstance(part, Polygon) and not part.is_empty:
            rings.append(np.asarray(part.exterior.coords, dtype=float))
            rings.extend(np.asarray(r.coords, dtype=float) for r in part.interiors)
    return rings


def _edges_of(geometry: BaseGeometry, scale: float) -> _Edges:
    us, vs = [], []
    for ring in _rings_of(geometry):
        us.append(ring[:-1])
        vs.append(ring[1:])
    if us:
        u, v = np.concatenate(us), np.concatenate(vs)
        keep = np.any(u != v, axis=1)
        u, v = u[keep], v[keep]
    else:
        u = v = np.zeros((0, 2))
    return _Edges(u=np.ascontiguousarray(u), v=np.ascontiguousarray(v),
                  tol=EPS_REL * scale)


def _scale(ws: Workspace) -> float:
    return max(ws.width, ws.height)


def obstacle_union(scenario_or_workspace: SceneLike) -> BaseGeometry:
    """
    Return the union of the obstacles (a prepared, cached shapely geometry).

    Empty ``Polygon()`` when there are no obstacles.  Do not modify it.
    """
    return _union(_workspace(scenario_or_workspace))


@functools.lru_cache(maxsize=64)
def _union(ws: Workspace) -> BaseGeometry:
    if not ws.obstacles:
        return Polygon()
    geom = shapely.union_all([Polygon(p) for p in ws.obstacles])
    shapely.prepare(geom)
    return geom


@functools.lru_cache(maxsize=64)
def _obstacle_edges(ws: Workspace) -> _Edges:
    return _edges_of(obstacle_union(ws), _scale(ws))


@functools.lru_cache(maxsize=64)
def _grown_edges(ws: Workspace, radius: float) -> _Edges:
    return _edges_of(grown_obstacles(ws, radius), _scale(ws))


# --------------------------------------------------------------------------- visibility

def _as_points(points) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.shape[-1:] != (2,):
        raise ValueError(f'points must have shape (..., 2), got {arr.shape}')
    return arr


def _in_workspace(ws: Workspace, pts: np.ndarray) -> np.ndarray:
    x, y = pts[..., 0], pts[..., 1]
    return (x >= 0.0) & (x <= ws.width) & (y >= 0.0) & (y <= ws.height)


def _range_ok(dist: np.ndarray, min_range: float, max_range: float,
              distance_band: Optional[tuple[float, float]]) -> np.ndarray:
    ok = (dist >= min_range) & (dist <= max_range)
    if distance_band is not None:
        ok &= (dist >= distance_band[0]) & (dist <= distance_band[1])
    return ok


def segments_visible(scenario_or_workspace: SceneLike, a, b, min_range: float = 0.0,
                     max_range: float = math.inf,
                     distance_band: Optional[tuple[float, float]] = None) -> np.ndarray:
    """
    Return, for each pair (a_i, b_i), whether a_i sees b_i.

    ``a`` and ``b`` have shape (..., 2) (broadcast together); the result has
    the broadcast shape without the last axis.  True iff both points lie in
    the closed workspace, the segment meets no obstacle interior (grazing is
    visible) and ``min_range <= |ab| <= max_range`` (and within
    ``distance_band`` when given).  Cost O(N x E) with E obstacle edges.

    Examples
    --------
    >>> from tracker_planner.scenario import Workspace
    >>> ws = Workspace(10, 10, (((4, 4), (6, 4), (6, 6), (4, 6)),))
    >>> segments_visible(ws, [[1, 5], [1, 4]], [[9, 5], [9, 4]]).tolist()
    [False, True]

    """
    ws = _workspace(scenario_or_workspace)
    a, b = np.broadcast_arrays(_as_points(a), _as_points(b))
    shape = a.shape[:-1]
    a, b = a.reshape(-1, 2), b.reshape(-1, 2)
    dist = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
    ok = _in_workspace(ws, a) & _in_workspace(ws, b)
    ok &= _range_ok(dist, min_range, max_range, distance_band)
    idx = np.flatnonzero(ok)
    if len(idx):
        ok[idx] = ~_obstacle_edges(ws).blocked(a[idx], b[idx])
    return ok.reshape(shape)


def visible_mask(scenario_or_workspace: SceneLike, p, points, min_range: float = 0.0,
                 max_range: float = math.inf,
                 distance_band: Optional[tuple[float, float]] = None) -> np.ndarray:
    """
    Return which of ``points`` (shape (..., 2), e.g. (N, 2)) the observer at p sees.

    The result is a bool array of shape ``points.shape[:-1]``.  See
    :func:`segments_visible` for the exact rule.
    """
    p = _as_points(p).reshape(2)
    return segments_visible(scenario_or_workspace, p, _as_points(points), min_range,
                            max_range, distance_band)


def is_visible(scenario_or_workspace: SceneLike, p, q, min_range: float = 0.0,
               max_range: float = math.inf,
               distance_band: Optional[tuple[float, float]] = None) -> bool:
    """Return whether the observer at p sees q (the scalar form of visible_mask)."""
    return bool(segments_visible(scenario_or_workspace, _as_points(p).reshape(2),
                                 _as_points(q).reshape(2), min_range, max_range,
                                 distance_band))


# --------------------------------------------------------------------------- grids

@dataclass(frozen=True)
class Grid:
    """
    A grid over [0, width] x [0, height] whose nodes are cell centres.

    Node (ix, iy) is at ((ix + 0.5) h, (iy + 0.5) h); arrays are indexed
    ``[iy, ix]``.  ``nx = floor(width / h + 0.5)`` so every node lies in the
    workspace.

    Examples
    --------
    >>> g = Grid(10.0, 5.0, 1.0)
    >>> g.nx, g.ny, g.node_xy()[0, 2].tolist()
    (10, 5, [2.5, 0.5])

    """

    width: float
    height: float
    resolution: float

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise ValueError(f'grid resolution must be finite and > 0, got {self.resolution}')
        if self.nx < 1 or self.ny < 1:
            raise ValueError(f'grid resolution {self.resolution} is too coarse for a '
                             f'{self.width} x {self.height} workspace')

    @classmethod
    def for_scene(cls, scenario_or_workspace: SceneLike, resolution: float) -> 'Grid':
        """Return the grid covering a scenario's workspace."""
        ws = _workspace(scenario_or_workspace)
        return cls(ws.width, ws.height, resolution)

    @property
    def nx(self) -> int:
        """Return the number of node columns."""
        return int(math.floor(self.width / self.resolution + 0.5))

    @property
    def ny(self) -> int:
        """Return the number of node rows."""
        return int(math.floor(self.height / self.resolution + 0.5))

    @property
    def shape(self) -> tuple[int, int]:
        """Return (ny, nx)."""
        return (self.ny, self.nx)

    def xs(self) -> np.ndarray:
        """Return node x coordinates, shape (nx,)."""
        return (np.arange(self.nx) + 0.5) * self.resolution

    def ys(self) -> np.ndarray:
        """Return node y coordinates, shape (ny,)."""
        return (np.arange(self.ny) + 0.5) * self.resolution

    def node_xy(self) -> np.ndarray:
        """Return node coordinates, shape (ny, nx, 2), ``[iy, ix] = (x, y)``."""
        x, y = np.meshgrid(self.xs(), self.ys())
        return np.stack([x, y], axis=-1)

    def index_of(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Return (iy, ix) of the nearest node to each point, clipped to the grid."""
        xy = _as_points(xy)
        ix = np.clip(np.floor(xy[..., 0] / self.resolution), 0, self.nx - 1).astype(int)
        iy = np.clip(np.floor(xy[..., 1] / self.resolution), 0, self.ny - 1).astype(int)
        return iy, ix


def rasterize(geometry: BaseGeometry, grid: Grid) -> np.ndarray:
    """Return bool[ny, nx]: True where a node lies inside or on the closed geometry."""
    xy = grid.node_xy()
    if geometry is None or geometry.is_empty:
        return np.zeros(grid.shape, dtype=bool)
    shapely.prepare(geometry)
    return shapely.intersects_xy(geometry, xy[..., 0], xy[..., 1])


# --------------------------------------------------------------------------- C-space

@functools.lru_cache(maxsize=64)
def _grown(ws: Workspace, radius: float) -> BaseGeometry:
    parts = [Polygon(p) for p in ws.obstacles]
    if radius > 0:
        parts = [p.buffer(radius, quad_segs=BUFFER_QUAD_SEGS) for p in parts]
        room = box(0.0, 0.0, ws.width, ws.height)
        if 2 * radius >= min(ws.width, ws.height):
            parts.append(room)
        else:
            inner = box(radius, radius, ws.width - radius, ws.height - radius)
            parts.append(room.difference(inner))
    geom = shapely.union_all(parts) if parts else Polygon()
    shapely.prepare(geom)
    return geom


def grown_obstacles(scenario_or_workspace: SceneLike, radius: float) -> BaseGeometry:
    """
    Return the C-space obstacles of a disc robot of the given radius.

    The union of the obstacles buffered by ``radius`` (arcs approximated by
    ``BUFFER_QUAD_SEGS`` chords per quarter circle, inscribed) and the strip
    within ``radius`` of the workspace border.  For radius 0 it is the union
    of the obstacles.  The result is prepared and cached; do not modify it.
    """
    if not (radius >= 0 and math.isfinite(radius)):
        raise ValueError(f'radius must be finite and >= 0, got {radius}')
    return _grown(_workspace(scenario_or_workspace), float(radius))


def free_mask(scenario_or_workspace: SceneLike, radius: float, grid: Grid) -> np.ndarray:
    """
    Return bool[ny, nx]: True where a robot of this radius centred on the node is free.

    Free means outside the interior of :func:`grown_obstacles` (touching is free).
    """
    grown = grown_obstacles(scenario_or_workspace, radius)
    xy = grid.node_xy()
    if grown.is_empty:
        return np.ones(grid.shape, dtype=bool)
    return ~shapely.contains_xy(grown, xy[..., 0], xy[..., 1])


def segments_free(scenario_or_workspace: SceneLike, radius: float, a, b) -> np.ndarray:
    """
    Return, for each pair (a_i, b_i), whether the straight motion a_i -> b_i is free.

    Shapes as in :func:`segments_visible`.  True iff both ends lie in the closed
    workspace and the segment meets no interior of :func:`grown_obstacles`.
    """
    ws = _workspace(scenario_or_workspace)
    if not (radius >= 0 and math.isfinite(radius)):
        raise ValueError(f'radius must be finite and >= 0, got {radius}')
    a, b = np.broadcast_arrays(_as_points(a), _as_points(b))
    shape = a.shape[:-1]
    a, b = a.reshape(-1, 2), b.reshape(-1, 2)
    ok = _in_workspace(ws, a) & _in_workspace(ws, b)
    idx = np.flatnonzero(ok)
    if len(idx):
        ok[idx] = ~_grown_edges(ws, float(radius)).blocked(a[idx], b[idx])
    return ok.reshape(shape)


# --------------------------------------------------------------------------- visibility polygon

ANG_EPS = 1e-12          # directions closer than this (rad) are one sweep event
RANGE_QUAD_SEGS = 64     # chords per quarter circle of the sensor-range discs


def free_space(scenario_or_workspace: SceneLike) -> BaseGeometry:
    """
    Return the closed free space: the workspace rectangle minus the obstacles.

    Prepared and cached (do not modify it); a Polygon or MultiPolygon.
    """
    return _free_space(_workspace(scenario_or_workspace))


@functools.lru_cache(maxsize=64)
def _free_space(ws: Workspace) -> BaseGeometry:
    room = box(0.0, 0.0, ws.width, ws.height)
    geom = room.difference(_union(ws)) if ws.obstacles else room
    shapely.prepare(geom)
    return geom


@functools.lru_cache(maxsize=64)
def _free_edges(ws: Workspace) -> _Edges:
    return _edges_of(_free_space(ws), _scale(ws))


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


def _even_odd(rings: _Edges, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Even-odd crossing test of points (x, y) against all rings, no tolerance."""
    ux, uy, vx, vy = rings.u[:, 0], rings.u[:, 1], rings.v[:, 0], rings.v[:, 1]
    xs, ys = x[:, None], y[:, None]
    straddle = (uy > ys) != (vy > ys)
    with np.errstate(divide='ignore', invalid='ignore'):
        x_cross = ux + (ys - uy) * (vx - ux) / (vy - uy)
    return np.count_nonzero(straddle & (xs < x_cross), axis=1) % 2 == 1


def _sweep(rings: _Edges, p: np.ndarray) -> BaseGeometry:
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


def _blocked_wedges(rings: _Edges, p: np.ndarray, mid_dirs: np.ndarray) -> np.ndarray:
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
    ws = _workspace(scenario_or_workspace)
    p = _as_points(point).reshape(2)
    if not np.all(np.isfinite(p)):
        raise ValueError(f'point must be finite, got {p.tolist()}')
    rings = _free_edges(ws)
    if not _in_workspace(ws, p) or not shapely.dwithin(free_space(ws), shapely.Point(p),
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
