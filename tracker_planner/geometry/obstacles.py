"""
The obstacle and edge set of a workspace, built once and cached (used by every predicate).

:func:`obstacles` returns one :class:`Obstacles` per workspace: the obstacles'
union (a prepared shapely geometry), its boundary edges with a uniform-grid
index for the segment predicates, the obstacles' own counter-clockwise edges and
vertices (for occlusion gaps), and the obstacle and wall edges the ray caster
uses.  Grown obstacles and the free space are cached per workspace as well.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Union

import numpy as np
import shapely
from shapely.geometry import box, Polygon
from shapely.geometry.base import BaseGeometry
from tracker_planner.scenario import Scenario, Workspace

SceneLike = Union[Scenario, Workspace]

#: Distance tolerance of every predicate, relative to max(width, height).
EPS_REL = 1e-9
#: Arc segments per quarter circle in grown obstacles.
BUFFER_QUAD_SEGS = 16


def workspace_of(scene: SceneLike) -> Workspace:
    """Return the Workspace of a Scenario (or the Workspace itself); TypeError otherwise."""
    ws = getattr(scene, 'workspace', scene)
    if not isinstance(ws, Workspace):
        raise TypeError(f'expected a Scenario or Workspace, got {type(scene).__name__}')
    return ws


@dataclass(frozen=True, eq=False)
class Edges:
    """
    The boundary rings of a polygonal region as edge arrays u_j -> v_j, with a grid index.

    ``tol`` is the distance tolerance; ``index`` (see :meth:`index`) serves the
    compiled kernels.
    """

    u: np.ndarray      # (E, 2)
    v: np.ndarray      # (E, 2)
    tol: float

    @property
    def count(self) -> int:
        """Return the number of edges."""
        return len(self.u)

    @functools.cached_property
    def index(self) -> tuple:
        """
        Return a uniform-grid index of the edges for the compiled kernels.

        (x0, y0, cell_w, cell_h, gx, gy, start, items): the edges overlapping
        cell c = iy * gx + ix (bounding boxes grown by 4 tol) are
        ``items[start[c]:start[c + 1]]``.
        """
        if self.count == 0:
            return (0.0, 0.0, 1.0, 1.0, 1, 1, np.zeros(2, dtype=np.int64),
                    np.zeros(0, dtype=np.int64))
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
        # Every edge's block of cells, row by row (all edges at once).
        w = ix1 - ix0 + 1
        counts = w * (iy1 - iy0 + 1)
        edges_a = np.repeat(np.arange(self.count, dtype=np.int64), counts)
        k = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(np.cumsum(counts) - counts,
                                                                     counts)
        wk = w[edges_a]
        cells_a = (iy0[edges_a] + k // wk) * g + ix0[edges_a] + k % wk
        order = np.argsort(cells_a, kind='stable')
        start = np.searchsorted(cells_a[order], np.arange(g * g + 1)).astype(np.int64)
        return (float(x0), float(y0), float(cw), float(ch), g, g, start,
                np.ascontiguousarray(edges_a[order]))

    @functools.cached_property
    def status(self) -> np.ndarray:
        """
        Return int8 (gy * f, gx * f): the index cells split f x f, -1 near an edge, else 1 / 0.

        A cell that no edge comes near (within half a cell) is entirely inside (1) or
        outside (0) the region, so the compiled inside test reads it from here.
        """
        x0, y0, cw, ch, gx, gy = self.index[:6]
        f = max(1, 256 // max(gx, gy))
        nx, ny = gx * f, gy * f
        sw, sh = cw / f, ch / f
        status = np.zeros((ny, nx), dtype=np.int8)
        if self.count == 0:
            return status
        # even-odd parity of every cell centre: per row (scan line), the number of
        # boundary crossings right of the centre; all rows in one sorted search.
        xc = x0 + (np.arange(nx) + 0.5) * sw
        ux, uy, vx, vy = self.u[:, 0], self.u[:, 1], self.v[:, 0], self.v[:, 1]
        y = y0 + (np.arange(ny) + 0.5) * sh
        straddle = (uy[None, :] > y[:, None]) != (vy[None, :] > y[:, None])
        dy = np.where(vy != uy, vy - uy, 1.0)
        xs = ux + (y[:, None] - uy) * (vx - ux) / dy
        beyond = max(float(xc[-1]), float(np.max(np.maximum(ux, vx)))) + 1.0
        xs = np.sort(np.where(straddle, xs, beyond), axis=1)
        left = np.empty((ny, nx), dtype=np.int64)
        for iy in range(ny):
            left[iy] = np.searchsorted(xs[iy], xc, side='right')
        status[:] = (straddle.sum(axis=1)[:, None] - left) % 2
        # cells an edge passes near: samples every half cell, each marking its 3 x 3 block
        step = 0.5 * min(sw, sh)
        length = np.hypot(vx - ux, vy - uy)
        n = np.ceil(length / step).astype(np.int64) + 1
        edge = np.repeat(np.arange(self.count), n)
        t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n).clip(1)
        px = ux[edge] + t * (vx[edge] - ux[edge])
        py = uy[edge] + t * (vy[edge] - uy[edge])
        cx = np.floor((px - x0) / sw).astype(np.int64)
        cy = np.floor((py - y0) / sh).astype(np.int64)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ok = (cx + dx >= 0) & (cx + dx < nx) & (cy + dy >= 0) & (cy + dy < ny)
                status[cy[ok] + dy, cx[ok] + dx] = -1
        return status

    @functools.cached_property
    def blocker(self) -> tuple:
        """Return (u, v, tol, *index, status): the arguments the compiled predicates take."""
        return (self.u, self.v, float(self.tol)) + self.index + (self.status,)


@dataclass(frozen=True, eq=False)
class Obstacles:
    """
    Everything the predicates need about a workspace's obstacles, as arrays.

    - ``width``, ``height``, ``tol`` (= ``EPS_REL * max(width, height)``);
    - ``union``: the obstacles' union, prepared (empty Polygon without obstacles);
    - ``edges``: the union's boundary (:class:`Edges`): what blocks sight and motion;
    - ``a``, ``b`` (E, 2): each obstacle's own edges, counter-clockwise, with
      ``vert`` (V, 2) its vertices and ``prev`` / ``next`` their neighbours;
    - ``seg_a``, ``seg_b``: the obstacle edges then the four walls (the ray caster's).
    """

    workspace: Workspace
    tol: float
    union: BaseGeometry
    edges: Edges
    a: np.ndarray
    b: np.ndarray
    vert: np.ndarray
    prev: np.ndarray
    next: np.ndarray  # noqa: A003 - the neighbour's name
    seg_a: np.ndarray
    seg_b: np.ndarray

    @property
    def width(self) -> float:
        """Return the workspace width."""
        return float(self.workspace.width)

    @property
    def height(self) -> float:
        """Return the workspace height."""
        return float(self.workspace.height)

    @property
    def blocker(self) -> tuple:
        """Return the union edges' kernel arguments (see :attr:`Edges.blocker`)."""
        return self.edges.blocker


def _rings_of(geometry: BaseGeometry) -> list[np.ndarray]:
    rings = []
    for part in shapely.get_parts(geometry):
        if isinstance(part, Polygon) and not part.is_empty:
            rings.append(np.asarray(part.exterior.coords, dtype=float))
            rings.extend(np.asarray(r.coords, dtype=float) for r in part.interiors)
    return rings


def edges_of(geometry: BaseGeometry, tol: float) -> Edges:
    """Return the boundary edges of a (multi)polygon (closed rings, zero-length edges dropped)."""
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
    return Edges(u=np.ascontiguousarray(u), v=np.ascontiguousarray(v), tol=float(tol))


def polygon_edges(polygons) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the closed boundary edges of polygons as (starts, ends), each (E, 2) float.

    Every polygon contributes one edge per vertex (the last vertex joins the
    first; a repeated closing vertex is dropped).
    """
    starts, ends = [], []
    for poly in polygons:
        pts = np.asarray(poly, dtype=float)
        if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]
        starts.append(pts)
        ends.append(np.roll(pts, -1, axis=0))
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(starts), np.concatenate(ends)


def rect_edges(width: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the four border edges of the rectangle [0, width] x [0, height]."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    return corners, np.roll(corners, -1, axis=0)


def obstacles(scene: SceneLike) -> Obstacles:
    """Return the (cached) :class:`Obstacles` of a scenario's workspace."""
    return _obstacles(workspace_of(scene))


def _ccw_vertices(polygons) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (vertices (V, 2), next (V,), previous (V,)) of polygons made counter-clockwise.

    Polygon by polygon in order (a repeated closing vertex dropped, a clockwise one
    reversed); ``next`` / ``previous`` index each vertex's neighbours in its polygon.
    """
    pts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
    pts = [p[:-1] if len(p) > 1 and (p[0] == p[-1]).all() else p for p in pts]
    if not pts:
        empty = np.zeros(0, dtype=np.intp)
        return np.zeros((0, 2)), empty, empty
    lens = np.array([len(p) for p in pts], dtype=np.intp)
    v = np.concatenate(pts)
    start = np.repeat(np.cumsum(lens) - lens, lens)
    size = np.repeat(lens, lens)
    local = np.arange(len(v)) - start
    nxt = start + (local + 1) % size
    x, y = v[:, 0], v[:, 1]
    owner = np.repeat(np.arange(len(pts)), lens)
    area2 = np.bincount(owner, x * y[nxt] - x[nxt] * y, minlength=len(pts))
    flip = (area2 < 0)[owner]
    v = np.ascontiguousarray(np.where(flip[:, None], v[start + size - 1 - local], v))
    return v, nxt, start + (local - 1) % size


@functools.lru_cache(maxsize=64)
def _obstacles(ws: Workspace) -> Obstacles:
    tol = EPS_REL * max(ws.width, ws.height)
    vert, nxt, prv = _ccw_vertices(ws.obstacles)
    union = _union(ws)
    a, b, prev = vert, vert[nxt], vert[prv]
    wa, wb = rect_edges(ws.width, ws.height)
    c = np.ascontiguousarray
    return Obstacles(workspace=ws, tol=tol, union=union, edges=edges_of(union, tol),
                     a=c(a), b=c(b), vert=c(vert), prev=c(prev), next=c(b),
                     seg_a=c(np.concatenate([a, wa])), seg_b=c(np.concatenate([b, wb])))


@functools.lru_cache(maxsize=64)
def _union(ws: Workspace) -> BaseGeometry:
    if not ws.obstacles:
        return Polygon()
    # One vectorised construction of the polygons (a Python Polygon per obstacle costs
    # more than the union on maps of many small obstacles, such as the scan model's).
    coords = [np.asarray(p, dtype=float).reshape(-1, 2) for p in ws.obstacles]
    ring = np.repeat(np.arange(len(coords)), [len(c) for c in coords])
    polys = shapely.polygons(shapely.linearrings(np.concatenate(coords), indices=ring))
    geom = shapely.union_all(polys)
    shapely.prepare(geom)
    return geom


def obstacle_union(scene: SceneLike) -> BaseGeometry:
    """
    Return the union of the obstacles (a prepared, cached shapely geometry).

    Empty ``Polygon()`` when there are no obstacles.  Do not modify it.
    """
    return _union(workspace_of(scene))


def check_radius(radius: float) -> float:
    """Return ``radius`` as a float; ValueError unless finite and >= 0."""
    if not (radius >= 0 and math.isfinite(radius)):
        raise ValueError(f'radius must be finite and >= 0, got {radius}')
    return float(radius)


def grown_obstacles(scene: SceneLike, radius: float) -> BaseGeometry:
    """
    Return the C-space obstacles of a disc robot of the given radius (a shapely polygon).

    The union of the obstacles buffered by ``radius`` (arcs approximated by
    ``BUFFER_QUAD_SEGS`` chords per quarter circle, inscribed) and the strip
    within ``radius`` of the workspace border.  For radius 0 it is the union
    of the obstacles.  Used for pictures and rasterised masks; the predicates
    (``segments_free``, ``free_mask``) use exact distances instead.  The result
    is prepared and cached; do not modify it.
    """
    return _grown(workspace_of(scene), check_radius(radius))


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


def free_space(scene: SceneLike) -> BaseGeometry:
    """
    Return the closed free space: the workspace rectangle minus the obstacles.

    Prepared and cached (do not modify it); a Polygon or MultiPolygon.
    """
    return _free_space(workspace_of(scene))


@functools.lru_cache(maxsize=64)
def _free_space(ws: Workspace) -> BaseGeometry:
    room = box(0.0, 0.0, ws.width, ws.height)
    geom = room.difference(_union(ws)) if ws.obstacles else room
    shapely.prepare(geom)
    return geom


@functools.lru_cache(maxsize=64)
def free_space_edges(ws: Workspace) -> Edges:
    """Return the (cached) boundary edges of :func:`free_space` (the sweep's rings)."""
    return edges_of(_free_space(ws), EPS_REL * max(ws.width, ws.height))
