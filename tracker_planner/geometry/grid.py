"""Node grids over the workspace, rasterised geometry and free masks."""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry
from tracker_planner.geometry.obstacles import (check_radius, obstacle_union, SceneLike,
                                                workspace_of)
from tracker_planner.geometry.predicates import as_points, in_workspace, points_free

#: Nodes whose shapely distance is this close to the radius are decided by the predicate.
_BAND_M = 1e-6


@functools.lru_cache(maxsize=64)
def _shrunk(ws) -> BaseGeometry:
    """Return the obstacles' union eroded by the band (prepared; its arcs err by ~5e-9 m)."""
    geom = obstacle_union(ws).buffer(-_BAND_M, quad_segs=16)
    shapely.prepare(geom)
    return geom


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
    def for_scene(cls, scene: SceneLike, resolution: float) -> 'Grid':
        """Return the grid covering a scenario's workspace."""
        ws = workspace_of(scene)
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
        xy = as_points(xy)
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


def free_mask(scene: SceneLike, radius: float, grid: Grid) -> np.ndarray:
    """
    Return bool[ny, nx]: True where a disc of ``radius`` centred on the node is free.

    The rule of :func:`~tracker_planner.geometry.predicates.points_free` (touching
    is free).  Shapely's prepared tests decide the nodes clearly off the radius;
    the predicate decides those within 1e-6 m of it.
    """
    r = check_radius(radius)
    ws = workspace_of(scene)
    xy = grid.node_xy().reshape(-1, 2)
    ok = in_workspace(ws, xy, r)
    union = obstacle_union(ws)
    if union.is_empty:
        return ok.reshape(grid.shape)
    x, y = xy[:, 0], xy[:, 1]
    if r > 0:
        pts = shapely.points(xy)
        clear = ~shapely.dwithin(union, pts, r + _BAND_M)         # prepared: fast
        unsure = ~clear
        idx = np.flatnonzero(unsure)
        sure = shapely.dwithin(union, pts[idx], r - _BAND_M) if r > 2 * _BAND_M else \
            np.zeros(len(idx), dtype=bool)
        unsure[idx[sure]] = False                 # nearer than r: blocked
    else:
        inside = shapely.contains_xy(union, x, y)                 # the open interior
        clear = ~inside
        # strictly inside and farther than the band from the boundary: blocked for sure
        unsure = inside & ~shapely.contains_xy(_shrunk(ws), x, y)
    free = ok & clear
    idx = np.flatnonzero(ok & unsure)
    if len(idx):
        free[idx] = points_free(ws, r, xy[idx])
    return free.reshape(grid.shape)
