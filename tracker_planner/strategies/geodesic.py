"""
Geodesic (shortest free path) distance fields on a grid, for strategies.

``GeodesicGrid(scenario, radius, resolution)`` builds, once per workspace, the
8-connected graph of free grid nodes (a disc of ``radius`` centred on the node is
free, ``geometry.free_mask``); ``field(source)`` runs Dijkstra from the node
nearest the source and returns distances in metres, +inf where unreachable.
Dijkstra is scipy's (the ``csgraph`` kernel of ``geometry.kernels``); while the
kernels are deferred (a restarted planner: the scipy import costs ~0.4 s of CPU
before its first goal) a pure-Python heap Dijkstra on the same CSR graph stands
in until the loader has brought csgraph in, e.g. in the background.  Both give the
same distances, bit for bit: a node's distance is the minimum of ``d[u] + w`` over
its settled neighbours either way.
Distances overestimate the true geodesic by at most ~8% (8-connectivity) plus one
cell; ``lookup`` reads the field at arbitrary points (nearest free node).
"""

from __future__ import annotations

from collections import OrderedDict
import functools
import heapq
import math
from typing import Optional
import weakref

import numpy as np
from tracker_planner.geometry import free_mask, Grid, kernels
from tracker_planner.scenario import Workspace

#: Dijkstra fields kept per GeodesicGrid (one per source node, 38 kB each on
#: the default scenario at 0.15 m: at most ~10 MB per grid).
FIELD_CACHE = 256
#: Search limits (m) of ``min_distance``, tried in turn.
LIMITS_M = (3.0, math.inf)
#: Every GeodesicGrid alive (for clear_field_caches).
_GRIDS: 'weakref.WeakSet[GeodesicGrid]' = weakref.WeakSet()
#: Directed edges above which the pure-Python Dijkstra (~0.3 µs per edge) would
#: cost more than importing scipy: such graphs load scipy even when deferred.
PY_MAX_EDGES = 100_000


def _csgraph(n_edges: int = 0):
    if n_edges > PY_MAX_EDGES:
        return kernels.require('csgraph')
    return kernels.get('csgraph')


def dijkstra_py(indptr, indices, weights, source: int, limit_m: float = math.inf) -> np.ndarray:
    """
    Return Dijkstra distances from ``source`` on a CSR graph (Python lists), as scipy's.

    Distances above ``limit_m`` are +inf (scipy's ``limit``). A heap of
    (distance, node) with lazy deletion; ~0.3 µs per edge (8 ms for the default
    scenario's 0.15 m grid, 27,000 edges).
    """
    inf = math.inf
    dist = [inf] * (len(indptr) - 1)
    dist[source] = 0.0
    done = bytearray(len(dist))
    heap = [(0.0, source)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        d, u = pop(heap)
        if done[u]:
            continue
        done[u] = 1
        for k in range(indptr[u], indptr[u + 1]):
            v = indices[k]
            nd = d + weights[k]
            if nd < dist[v] and nd <= limit_m:
                dist[v] = nd
                push(heap, (nd, v))
    return np.array(dist)


class GeodesicGrid:
    """Free-space grid graph of a workspace for a disc robot (see module docstring)."""

    def __init__(self, workspace: Workspace, radius: float, resolution: float) -> None:
        self.grid = Grid(workspace.width, workspace.height, resolution)
        self.free = free_mask(workspace, radius, self.grid)
        ny, nx = self.grid.shape
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, w = [], [], []
        h = resolution
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = idx[0:ny - dy, max(0, -dx):nx - max(0, dx)]
            b = idx[dy:ny, max(0, dx):nx - max(0, -dx)]
            ok = self.free.ravel()[a.ravel()] & self.free.ravel()[b.ravel()]
            rows.append(a.ravel()[ok])
            cols.append(b.ravel()[ok])
            w.append(np.full(int(ok.sum()), h * math.hypot(dx, dy)))
        n = ny * nx
        r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        # Both directions of every edge, in CSR order (by source node).
        src, dst, wt = np.concatenate([r, c]), np.concatenate([c, r]), np.concatenate([ww, ww])
        order = np.lexsort((dst, src))
        self._indices, self._weights = dst[order].astype(np.int32), wt[order]
        self._indptr = np.searchsorted(src[order], np.arange(n + 1)).astype(np.int32)
        self._n = n
        self._graph = None   # scipy csr_matrix, built on first use
        self._py_graph = None  # the same as Python lists, for dijkstra_py
        self._xy = self.grid.node_xy().reshape(-1, 2)
        self._free_xy = self._xy[self.free.ravel()]
        self._free_idx = np.flatnonzero(self.free.ravel())
        self._free_flat = self.free.ravel()
        self._fields: OrderedDict[int, tuple[np.ndarray, float]] = OrderedDict()
        _GRIDS.add(self)

    def nearest_free(self, point) -> int:
        """Return the flat index of the free node nearest to ``point``."""
        p = np.asarray(point, dtype=float)
        if len(self._free_idx) == 0:
            return 0
        h, nx, ny = self.grid.resolution, self.grid.nx, self.grid.ny
        ix = min(max(int(math.floor(float(p[0]) / h)), 0), nx - 1)
        iy = min(max(int(math.floor(float(p[1]) / h)), 0), ny - 1)
        flat = iy * nx + ix
        if self._free_flat[flat]:
            return flat
        d = np.hypot(*(self._free_xy - p).T)
        return int(self._free_idx[np.argmin(d)])

    def node_field(self, node: int, limit_m: float = math.inf) -> tuple[np.ndarray, float]:
        """
        Return (d, limit): read-only flat Dijkstra distances (m) from grid node ``node``.

        ``d`` is exact wherever it is <= ``limit`` (>= ``limit_m``) and +inf beyond.
        Cached per node (the last FIELD_CACHE sources): a slowly moving target is
        planned from the same cell for several decisions.
        """
        hit = self._fields.get(node)
        if hit is not None and hit[1] >= limit_m:
            self._fields.move_to_end(node)
            return hit
        d = self._dijkstra(node, limit_m)
        d.setflags(write=False)
        self._fields[node] = (d, limit_m)
        self._fields.move_to_end(node)
        if len(self._fields) > FIELD_CACHE:
            self._fields.popitem(last=False)
        return d, limit_m

    @property
    def graph(self):
        """Return the graph as a scipy CSR matrix (imports scipy)."""
        if self._graph is None:
            from scipy.sparse import csr_matrix
            self._graph = csr_matrix((self._weights, self._indices, self._indptr),
                                     shape=(self._n, self._n))
        return self._graph

    def _dijkstra(self, node: int, limit_m: float) -> np.ndarray:
        csgraph = _csgraph(len(self._indices))
        if csgraph is not None:
            # The graph holds both directions of every edge, so the directed search is
            # the undirected one without scipy converting the matrix on each call.
            return csgraph.dijkstra(self.graph, directed=True, indices=node, limit=limit_m)
        if self._py_graph is None:
            self._py_graph = (self._indptr.tolist(), self._indices.tolist(),
                              self._weights.tolist())
        return dijkstra_py(*self._py_graph, node, limit_m)

    def field(self, source, limit_m: float = np.inf) -> np.ndarray:
        """Return geodesic distances (ny, nx) from ``source``; +inf beyond ``limit_m``."""
        src = self.nearest_free(source)
        d, got = self.node_field(src, limit_m)
        if got > limit_m:
            d = np.where(d <= limit_m, d, np.inf)
        start = self._xy[src]
        d = d + math.hypot(start[0] - source[0], start[1] - source[1])
        return d.reshape(self.grid.shape)

    def min_distance(self, source, rows: np.ndarray, pts: np.ndarray, n: int,
                     cap: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Return (n,): ``min(cap[i], min over j with rows[j] == i of field(source) at pts[j])``.

        Equal to reading the full ``field(source)`` with ``lookup`` (+inf for a row with
        no point and no cap), but the Dijkstra search grows its limit (LIMITS_M) only
        until every row is settled, so near boundaries cost a small search.
        """
        rows = np.asarray(rows, dtype=np.intp)
        flat = self.flat_index(pts)
        cap = np.full(n, np.inf) if cap is None else np.asarray(cap, dtype=float)
        src = self.nearest_free(source)
        start = self._xy[src]
        off = math.hypot(start[0] - source[0], start[1] - source[1])
        has = np.bincount(rows, minlength=n)[:n] > 0
        for limit in LIMITS_M:
            d, got = self.node_field(src, limit)
            best = np.full(n, np.inf)
            np.minimum.at(best, rows, d[flat])
            # Rows whose nearest point is beyond the search limit may have a nearer
            # point than the cap only past ``got``: search further unless the cap wins.
            if math.isinf(got) or not np.any(has & np.isinf(best) & (cap > got + off)):
                return np.minimum(best + off, cap)
        return np.minimum(best + off, cap)  # pragma: no cover - LIMITS_M ends with inf

    def flat_index(self, pts: np.ndarray) -> np.ndarray:
        """Return the flat index of the node nearest each point (clipped to the grid)."""
        p = np.asarray(pts, dtype=float)
        inv = 1.0 / self.grid.resolution
        ix = np.clip((p[..., 0] * inv).astype(np.intp), 0, self.grid.nx - 1)
        iy = np.clip((p[..., 1] * inv).astype(np.intp), 0, self.grid.ny - 1)
        return iy * self.grid.nx + ix

    def lookup(self, dist: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Return the field at points (nearest node, clipped to the grid; blocked: +inf)."""
        return dist.reshape(-1)[self.flat_index(pts)]


def clear_field_caches() -> None:
    """Forget every grid's cached Dijkstra fields (benchmarks: measure cold decisions)."""
    for g in list(_GRIDS):
        g._fields.clear()


@functools.lru_cache(maxsize=32)
def geodesic_grid(workspace: Workspace, radius: float, resolution: float) -> GeodesicGrid:
    """Return the cached GeodesicGrid for a workspace, robot radius and resolution."""
    return GeodesicGrid(workspace, float(radius), float(resolution))


#: Clearance (m) added to the target's radius for its shortest paths to destinations.
DESTINATION_CLEARANCE_M = 0.1
#: Grid resolution (m) of the destination fields.
DESTINATION_RESOLUTION_M = 0.15


def destination_fields(scenario, destinations, filled: bool = False,
                       clearance_m: float = DESTINATION_CLEARANCE_M,
                       resolution_m: float = DESTINATION_RESOLUTION_M) -> tuple:
    """
    Return (GeodesicGrid, [field (ny, nx) per destination]) of the target's free space.

    Each field is the geodesic distance (m) to a destination for a disc of the target's
    radius plus ``clearance_m`` (+inf where blocked): the shortest free paths a
    goal-directed target follows and the progress the observer's intent model
    measures.  ``filled``: blocked nodes (the grown obstacles' band a target may
    graze) hold the nearest reachable node's distance plus the straight distance to
    it, so the field is finite at any position a target can be.  Cached per
    (workspace, radius, resolution, destination).
    """
    gg = geodesic_grid(scenario.workspace, scenario.target.radius + clearance_m, resolution_m)
    pts = [(float(d[0]), float(d[1])) for d in destinations]
    if filled:
        return gg, [_filled_field(gg, p) for p in pts]
    return gg, [gg.field(p) for p in pts]


@functools.lru_cache(maxsize=256)
def _filled_field(gg: GeodesicGrid, point) -> np.ndarray:
    from scipy.ndimage import distance_transform_edt
    d = gg.field(point)
    reach = np.isfinite(d)
    if reach.all() or not reach.any():
        return d
    dist, (iy, ix) = distance_transform_edt(~reach, return_indices=True)
    out = d[iy, ix] + dist * gg.grid.resolution
    out.setflags(write=False)
    return out


def descent_heading(gg, dist: np.ndarray, x: float, y: float, probe_m: float = 0.45,
                    n_dirs: int = 32) -> Optional[float]:
    """
    Return the heading (rad) of steepest descent of ``dist`` from (x, y), None if none.

    The probe points ``probe_m`` away in ``n_dirs`` directions are read from the field;
    the lowest finite one below the value here wins (a shortest free path's direction).
    """
    ang = 2 * math.pi * np.arange(n_dirs) / n_dirs
    pts = np.array([x, y]) + probe_m * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    vals = gg.lookup(dist, pts)
    i = int(np.argmin(vals))
    if not np.isfinite(vals[i]):
        return None
    return float(ang[i])
