"""
Geodesic (shortest free path) distance fields on a grid, for strategies.

``GeodesicGrid(scenario, radius, resolution)`` builds, once per workspace, the
8-connected graph of free grid nodes (a disc of ``radius`` centred on the node is
free, ``visibility.free_mask``); ``field(source)`` runs Dijkstra (scipy) from the
node nearest the source and returns distances in metres, +inf where unreachable.
Distances overestimate the true geodesic by at most ~8% (8-connectivity) plus one
cell; ``lookup`` reads the field at arbitrary points (nearest free node).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from tracker_planner.scenario import Workspace
from tracker_planner.visibility import free_mask, Grid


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
        ij = (np.concatenate([r, c]), np.concatenate([c, r]))
        self.graph = coo_matrix((np.concatenate([ww, ww]), ij), shape=(n, n)).tocsr()
        xy = self.grid.node_xy().reshape(-1, 2)
        self._free_xy = xy[self.free.ravel()]
        self._free_idx = np.flatnonzero(self.free.ravel())

    def nearest_free(self, point) -> int:
        """Return the flat index of the free node nearest to ``point``."""
        p = np.asarray(point, dtype=float)
        if len(self._free_idx) == 0:
            return 0
        iy, ix = self.grid.index_of(p)
        flat = int(iy) * self.grid.nx + int(ix)
        if self.free.ravel()[flat]:
            return flat
        d = np.hypot(*(self._free_xy - p).T)
        return int(self._free_idx[np.argmin(d)])

    def field(self, source, limit_m: float = np.inf) -> np.ndarray:
        """Return geodesic distances (ny, nx) from ``source``; +inf beyond ``limit_m``."""
        src = self.nearest_free(source)
        d = dijkstra(self.graph, directed=False, indices=src, limit=limit_m)
        start = self.grid.node_xy().reshape(-1, 2)[src]
        d = d + math.hypot(start[0] - source[0], start[1] - source[1])
        return d.reshape(self.grid.shape)

    def lookup(self, dist: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Return the field at points (nearest node; blocked nodes are +inf)."""
        iy, ix = self.grid.index_of(np.asarray(pts, dtype=float))
        return dist[iy, ix]


@functools.lru_cache(maxsize=32)
def geodesic_grid(workspace: Workspace, radius: float, resolution: float) -> GeodesicGrid:
    """Return the cached GeodesicGrid for a workspace, robot radius and resolution."""
    return GeodesicGrid(workspace, float(radius), float(resolution))
