"""
Fast scan conversion of polygon rings onto a node grid (Sec. 3, step 2).

Used by the offline DP for its stage visibility and swept-motion masks; the
winding numbers run in the C kernel (``kernels.require('c')``) when it is
built, in numpy otherwise (the same arithmetic).

A node (cell centre) is classified by the winding number of the rings
around it, accumulated column by column: each edge adds its direction sign
(+1 left-to-right, -1 right-to-left) to every node above it, so one
``bincount`` and one ``cumsum`` fill any number of rings at once.  Nodes
within rounding of an edge may go either way (measure zero for the
scenarios used here).
"""

from __future__ import annotations

from typing import Iterable, Optional

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from tracker_planner.geometry import kernels
from tracker_planner.geometry.grid import Grid


def winding_numbers(rings: Iterable[np.ndarray], grid: Grid,
                    ambiguous: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Return int[ny, nx]: the winding number of the closed rings around each node.

    Each ring is an (n, 2) array of vertices (closing edge implied; a repeated
    first vertex is harmless).  Counter-clockwise rings count +1 inside,
    clockwise rings -1, so a union of CCW pieces is ``winding > 0``.
    ``ambiguous`` (bool[ny, nx]), if given, is set True at nodes within 1e-7
    cells (vertically) of an edge, where rounding decides.
    """
    ny, nx = grid.ny, grid.nx
    us, vs = [], []
    for ring in rings:
        ring = np.asarray(ring, dtype=float)
        if len(ring) < 2:
            continue
        us.append(ring)
        vs.append(np.roll(ring, -1, axis=0))
    if not us:
        return np.zeros((ny, nx), dtype=np.int32)
    return _winding_edges(np.concatenate(us), np.concatenate(vs), grid, ambiguous)


def _winding_edges(u: np.ndarray, v: np.ndarray, grid: Grid,
                   ambiguous: Optional[np.ndarray]) -> np.ndarray:
    """Return the winding numbers of the edges u -> v (see :func:`winding_numbers`)."""
    ny, nx, h = grid.ny, grid.nx, grid.resolution
    ckernel = kernels.require('c')
    if ckernel is not None:
        # the same arithmetic in C (one pass over the edges' columns, one cumulative sum)
        out = np.empty((ny, nx), dtype=np.int32)
        amb = None if ambiguous is None else np.zeros((ny, nx), dtype=np.uint8)
        ckernel.winding(np.ascontiguousarray(u[:, 0]), np.ascontiguousarray(u[:, 1]),
                        np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1]),
                        float(h), ny, nx, out, amb)
        if amb is not None:
            ambiguous |= amb.view(bool)
        return out
    x0, y0, x1, y1 = u[:, 0], u[:, 1], v[:, 0], v[:, 1]
    lo = np.minimum(x0, x1)
    hi = np.maximum(x0, x1)
    # columns whose centre xc = (i + 0.5) h lies in [lo, hi)
    i0 = np.clip(np.ceil(lo / h - 0.5), 0, nx).astype(np.int64)
    i1 = np.clip(np.ceil(hi / h - 0.5), 0, nx).astype(np.int64)
    count = i1 - i0
    keep = count > 0
    if not keep.any():
        return np.zeros((ny, nx), dtype=np.int32)
    x0, y0, x1, y1 = x0[keep], y0[keep], x1[keep], y1[keep]
    i0, count = i0[keep], count[keep]
    edge = np.repeat(np.arange(len(count)), count)
    starts = np.cumsum(count) - count
    col = i0[edge] + (np.arange(len(edge)) - starts[edge])
    xc = (col + 0.5) * h
    t = (xc - x0[edge]) / (x1[edge] - x0[edge])
    yx = y0[edge] + t * (y1[edge] - y0[edge])
    # rows whose centre yc = (j + 0.5) h lies at or above the crossing
    row = np.clip(np.ceil(yx / h - 0.5), 0, ny).astype(np.int64)
    if ambiguous is not None:
        q = yx / h - 0.5
        r = np.ceil(q)
        for near, rr in ((r - q < 1e-7, r), (r - q > 1.0 - 1e-7, r - 1)):
            ok = near & (rr >= 0) & (rr < ny)
            ambiguous[rr[ok].astype(np.int64), col[ok]] = True
    sign = np.where(x1[edge] > x0[edge], 1, -1)
    flat = row * nx + col
    size = (ny + 1) * nx
    acc = (np.bincount(flat[sign > 0], minlength=size)
           - np.bincount(flat[sign < 0], minlength=size)).reshape(ny + 1, nx)
    return np.cumsum(acc[:ny], axis=0, dtype=np.int32)


def ring_edges(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Return (u, v), each (E, 2): the edges u -> v of closed rings (see winding_numbers)."""
    if not rings:
        return np.zeros((0, 2)), np.zeros((0, 2))
    rings = [np.asarray(r, dtype=float) for r in rings]
    return (np.concatenate(rings),
            np.concatenate([np.roll(r, -1, axis=0) for r in rings]))


def shadow_polygons(edges: tuple[np.ndarray, np.ndarray], t: np.ndarray,
                    reach: float) -> np.ndarray:
    """
    Return (E, 5, 2) counter-clockwise polygons: the shadows the edges (u, v) cast from t.

    The shadow of edge (u, v) is the set of points q whose segment t-q crosses
    the edge: the part of the cone from t through u and v beyond the edge,
    closed by two chords at distance ``reach`` (along the two rays and the
    bisector, so every chord stays at least 0.7 ``reach`` from t).  A point's
    view of t meets the interior of the region bounded by the edges (closed
    rings, see :func:`ring_edges`) exactly when it lies in some edge's shadow
    (up to boundaries, measure zero), so the visible set is the complement of
    their union.  Edges in line with t cast none.
    """
    u, v = edges
    if not len(u):
        return np.zeros((0, 5, 2))
    t = np.asarray(t, dtype=float)
    du, dv = u - t, v - t
    cross = du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0]
    lu = np.hypot(du[:, 0], du[:, 1])
    lv = np.hypot(dv[:, 0], dv[:, 1])
    keep = (np.abs(cross) > 1e-12 * np.maximum(lu * lv, 1e-300)) & (lu > 0) & (lv > 0)
    u, v, du, dv, lu, lv, cross = (a[keep] for a in (u, v, du, dv, lu, lv, cross))
    eu = du / lu[:, None]
    ev = dv / lv[:, None]
    mid = eu + ev          # the edge subtends less than 180 degrees, so this is not zero
    mid /= np.hypot(mid[:, 0], mid[:, 1])[:, None]
    poly = np.stack([u, v, t + reach * ev, t + reach * mid, t + reach * eu], axis=1)
    # u -> v -> far v -> far mid -> far u is clockwise when u -> v turns CCW around t
    return np.where((cross > 0)[:, None, None], poly[:, ::-1], poly)


def winding_of_polygons(polygons: np.ndarray, grid: Grid,
                        ambiguous: Optional[np.ndarray] = None) -> np.ndarray:
    """Return int[ny, nx]: the winding number of polygons (E, n, 2) around each node."""
    polygons = np.asarray(polygons, dtype=float)
    if not len(polygons):
        return np.zeros((grid.ny, grid.nx), dtype=np.int32)
    u = polygons.reshape(-1, 2)
    v = np.roll(polygons, -1, axis=1).reshape(-1, 2)
    return _winding_edges(u, v, grid, ambiguous)


def oriented_rings(geometry: BaseGeometry) -> list[np.ndarray]:
    """Return the rings of a (multi)polygon, exteriors CCW and holes CW."""
    rings = []
    for part in shapely.get_parts(geometry):
        if not isinstance(part, Polygon) or part.is_empty:
            continue
        part = shapely.geometry.polygon.orient(part, 1.0)
        rings.append(np.asarray(part.exterior.coords, dtype=float)[:-1])
        rings.extend(np.asarray(r.coords, dtype=float)[:-1] for r in part.interiors)
    return rings


def fill_geometry(geometry: BaseGeometry, grid: Grid) -> np.ndarray:
    """Return bool[ny, nx]: True where a node lies inside the (multi)polygon."""
    return winding_numbers(oriented_rings(geometry), grid) > 0


def swept_mask(rings: list[np.ndarray], d: np.ndarray, grid: Grid) -> np.ndarray:
    """
    Return bool[ny, nx]: True where the segment node -> node + d meets the region.

    ``rings`` are the region's oriented rings (see :func:`oriented_rings`).
    The set is the Minkowski sum of the region with the segment [-d, 0]: the
    region, its copy translated by -d, and one parallelogram per boundary
    edge swept along -d (all CCW, so their union is winding > 0).
    """
    d = np.asarray(d, dtype=float)
    if not rings:
        return np.zeros((grid.ny, grid.nx), dtype=bool)
    u, v = ring_edges(rings)
    # the region and its copy shifted by -d, edge by edge
    us, vs = [u, u - d], [v, v - d]
    if np.any(d != 0):
        # signed area of the parallelogram u, v, v-d, u-d is -(v-u) x d
        cross = (v[:, 0] - u[:, 0]) * d[1] - (v[:, 1] - u[:, 1]) * d[0]
        quads = np.stack([u, v, v - d, u - d], axis=1)
        quads = np.where((cross < 0)[:, None, None], quads, quads[:, ::-1])
        quads = quads[np.abs(cross) > 0]
        us.append(quads.reshape(-1, 2))
        vs.append(np.roll(quads, -1, axis=1).reshape(-1, 2))
    return _winding_edges(np.concatenate(us), np.concatenate(vs), grid, None) > 0
