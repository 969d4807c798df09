"""
The observer's own map, built from its range scan and pose alone (map-free mode).

Three pieces, each a pure function of its inputs:

- :func:`local_view`: one scan + the pose at its stamp -> the *local visibility
  region* (the polygon of the beam endpoints, counter-clockwise) with, per beam,
  whether it ended on a return (a surface) or not (range limit, too near, the target);
- :class:`OccupancyGrid`: log-odds per cell over the map frame's rectangle,
  accumulating every view: a cell whose centre lies in a view's polygon is seen
  free (``l_free``), a cell holding a return is seen occupied (``l_occ``), every
  other cell keeps its value; a cell never seen stays 0, *unknown*;
- :class:`ScanModel`: the grid, the latest view and the map the strategies plan on.

What unknown space means
------------------------
- **For motion it is not free.** The planning map's obstacles are every cell that
  is not known free (occupied *or* unknown), so the strategies' free-space
  predicates, their geodesic grids and the controller's keep-clear check never
  send the robot where it has not looked.
- **For the target it is where it may hide.** Unknown cells block sight in the
  planning map as obstacles do, so a target position in or behind unknown space
  does not count as visible; the boundary between seen-free and unknown space --
  the view's *occlusion edges* (:meth:`LocalView.occlusion_edges`: range
  discontinuities, the range limit and the target's own shadow) -- is where it
  can leave the view (``escape_tree`` scores exactly these edges).

A stale planning map errs on the safe side: between refreshes (``map_period_s``)
only unknown cells turn free (the map is then too small, never too large), since
returns from the target are not written as occupied (``target_margin_m``) and the
static world does not move.

Scan conventions (sensor_msgs/LaserScan, the simulator's): beam i looks at
``angle_min + i * angle_increment`` in the camera frame; +inf (no return in
[range_min, range_max]) is free out to ``range_max``, except in a run of no-return
beams next to a return within ``near_margin_m`` of ``range_min``: there the surface
is nearer than ``range_min`` (the robot is close to a wall), and the run is taken
as a return at ``range_min``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional

import numpy as np
from tracker_planner.geometry import Grid
from tracker_planner.geometry.raster import winding_numbers
from tracker_planner.scenario import Scenario, Workspace


@dataclass(frozen=True)
class ScanGeometry:
    """The beams of a scan: angles in the camera frame and the valid range interval (m)."""

    angle_min_rad: float
    angle_increment_rad: float
    n_beams: int
    range_min_m: float = 0.0
    range_max_m: float = math.inf

    @classmethod
    def panorama(cls, n_beams: int, range_min_m: float = 0.0,
                 range_max_m: float = math.inf) -> 'ScanGeometry':
        """Return the simulator's 360 deg scan of ``n_beams`` (angle_min = -pi + pi/n)."""
        inc = 2.0 * math.pi / int(n_beams)
        return cls(-math.pi + inc / 2, inc, int(n_beams), float(range_min_m),
                   float(range_max_m))

    def angles(self) -> np.ndarray:
        """Return the beam angles in the camera frame (rad)."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.n_beams)


@dataclass(frozen=True)
class ScanModelConfig:
    """
    Settings of the scan model.

    ``resolution_m``: grid cell size; ``l_free`` / ``l_occ``: log-odds added per view
    for a cell seen free / holding a return, clamped to +-``l_clamp``; a cell is
    known free at log-odds <= ``free_below``; ``gap_m``: a jump in range between
    neighbouring returns larger than this is an occlusion edge; ``near_margin_m``:
    see the module docstring; ``target_margin_m``: returns within the target's
    radius plus this of its estimate are the target, not a surface;
    ``map_period_s``: least time between rebuilds of the planning map.
    """

    resolution_m: float = 0.1
    l_free: float = -0.85
    l_occ: float = 1.4
    l_clamp: float = 4.0
    free_below: float = -0.4
    gap_m: float = 0.4
    near_margin_m: float = 0.1
    target_margin_m: float = 0.15
    map_period_s: float = 1.0


@dataclass(frozen=True)
class LocalView:
    """
    One scan's local visibility region, map frame.

    ``points`` (N, 2) are the beam endpoints in beam order (counter-clockwise
    around ``origin``), ``ranges_m`` their distances, ``hit`` (N,) True where the
    beam ended on a surface (a wall, an obstacle, a post), ``on_target`` (N,) True
    where it ended on the target.
    """

    origin: np.ndarray
    points: np.ndarray
    ranges_m: np.ndarray
    hit: np.ndarray
    on_target: Optional[np.ndarray] = None

    def surface(self, gap_m: float, collinear_m: float = 0.05) -> np.ndarray:
        """
        Return (N,) bool: boundary piece i (endpoints i and i+1, cyclic) is a surface.

        Both beams ended on a surface, and either their ranges differ by at most
        ``gap_m`` or the piece continues the straight surface on both sides (a wall
        seen at a grazing angle: each endpoint within ``collinear_m`` of the line
        through the other and its outer neighbour).
        """
        p, r = self.points, self.ranges_m
        n = len(p)
        i = np.arange(n)
        j, before, after = (i + 1) % n, (i - 1) % n, (i + 2) % n
        both = self.hit & self.hit[j]
        near = np.abs(r - r[j]) <= gap_m
        straight = (_line_distance(p[j], p[before], p[i]) <= collinear_m) & \
            (_line_distance(p[i], p[after], p[j]) <= collinear_m) & \
            self.hit[before] & self.hit[after]
        return both & (near | straight)

    def occlusion_edges(self, gap_m: float) -> np.ndarray:
        """
        Return (K, 2, 2) segments of the region's boundary that face unknown space.

        Boundary piece i joins endpoints i and i+1 (cyclic); every piece that is not
        a surface (:meth:`surface`: a range discontinuity, the range limit, the
        target's shadow) borders space the scan did not see: the target can leave the
        view through it.  Consecutive such pieces are returned as they are.
        """
        nxt = np.roll(np.arange(len(self.points)), -1)
        k = np.flatnonzero(~self.surface(gap_m))
        return np.stack([self.points[k], self.points[nxt[k]]], axis=1)


def _line_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the distance of points q from the lines through a and b (a == b: from a)."""
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    cross = np.abs(d[:, 0] * (q[:, 1] - a[:, 1]) - d[:, 1] * (q[:, 0] - a[:, 0]))
    return np.where(length > 1e-12, cross / np.maximum(length, 1e-12),
                    np.hypot(*(q - a).T))


def local_view(origin, yaw_rad: float, ranges_m, geometry: ScanGeometry,
               config: ScanModelConfig = ScanModelConfig(),
               target_xy=None, target_radius_m: float = 0.0,
               max_extent_m: float = 1e3) -> LocalView:
    """
    Return the local visibility region of a scan taken at ``origin`` with camera yaw ``yaw_rad``.

    ``ranges_m`` are the (calibrated) beam ranges; NaN counts as no return.  Beams
    without a return end at ``range_max_m`` (at most ``max_extent_m``); returns
    from the target (``target_xy``, when known) end the beam without a surface.
    """
    r = np.asarray(ranges_m, dtype=float).copy()
    if len(r) != geometry.n_beams:
        raise ValueError(f'scan has {len(r)} ranges, the scan geometry {geometry.n_beams}')
    r[~np.isfinite(r)] = np.inf
    hit = np.isfinite(r)
    near = geometry.range_min_m + config.near_margin_m
    if (~hit).any() and hit.any() and geometry.range_min_m > 0:
        # Runs of no-return beams bounded by a return near range_min: a surface too near.
        n = len(r)
        idx = np.arange(n)
        near_hit = hit & (r <= near)
        # For every beam, the nearest return before and after it (cyclic).
        last = np.where(hit, idx, -n)
        prev = np.maximum.accumulate(np.concatenate([last - n, last]))[n:]
        first = np.where(hit, idx, 3 * n)
        nxt = np.minimum.accumulate(np.concatenate([first, first + n])[::-1])[::-1][:n]
        close = ~hit & (near_hit[prev % n] | near_hit[nxt % n])
        r[close] = geometry.range_min_m
        hit = hit | close
    cap = min(geometry.range_max_m, max_extent_m)
    r = np.where(hit, r, cap)
    ang = yaw_rad + geometry.angles()
    o = np.asarray(origin, dtype=float)
    pts = o + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    on_target = np.zeros(len(r), dtype=bool)
    if target_xy is not None:
        on_target = hit & (np.hypot(*(pts - np.asarray(target_xy, dtype=float)).T)
                           <= target_radius_m + config.target_margin_m)
        hit = hit & ~on_target
    return LocalView(o, pts, r, hit, on_target)


class OccupancyGrid:
    """
    Log-odds occupancy of the map frame's rectangle (see the module docstring).

    ``log_odds[iy, ix]`` is cell (ix, iy) of ``grid`` (centres at ((ix + 0.5) h,
    (iy + 0.5) h)); 0 = never seen (unknown).
    """

    def __init__(self, width_m: float, height_m: float,
                 config: ScanModelConfig = ScanModelConfig()) -> None:
        self.config = config
        self.grid = Grid(float(width_m), float(height_m), float(config.resolution_m))
        self.log_odds = np.zeros(self.grid.shape)

    def integrate(self, view: LocalView, robot_radius_m: float = 0.0) -> None:
        """Add one view: cells in its polygon seen free, its returns' cells seen occupied."""
        cfg = self.config
        inside = winding_numbers([view.points], self.grid) != 0
        iy, ix = self.grid.index_of(view.points[view.hit])
        occupied = np.zeros_like(inside)
        occupied[iy, ix] = True
        if robot_radius_m > 0:
            # The robot stands here: its own disc is free space.
            xs, ys = self.grid.xs(), self.grid.ys()
            o = view.origin
            disc = np.hypot(xs[None, :] - o[0], ys[:, None] - o[1]) <= robot_radius_m
            inside |= disc
            occupied &= ~disc
        lo = self.log_odds
        lo[inside & ~occupied] += cfg.l_free
        lo[occupied] += cfg.l_occ
        np.clip(lo, -cfg.l_clamp, cfg.l_clamp, out=lo)

    def known_free(self) -> np.ndarray:
        """Return bool[ny, nx]: cells known to be free."""
        return self.log_odds <= self.config.free_below

    def occupied(self) -> np.ndarray:
        """Return bool[ny, nx]: cells seen to hold a surface (log-odds > 0)."""
        return self.log_odds > 0

    def unknown(self) -> np.ndarray:
        """Return bool[ny, nx]: cells neither known free nor occupied."""
        return ~self.known_free() & ~self.occupied()

    def blocked_rectangles(self) -> tuple[tuple[tuple[float, float], ...], ...]:
        """
        Return the cells not known free as axis-aligned rectangles (counter-clockwise rings).

        Runs of blocked cells along each row; a run repeated in the next rows is
        merged into one taller rectangle, so a wall or an unknown block costs one
        rectangle, not one per cell.
        """
        blocked = ~self.known_free()
        h = self.grid.resolution
        ny, nx = blocked.shape
        pad = np.zeros((ny, nx + 2), dtype=np.int8)
        pad[:, 1:-1] = blocked
        step = np.diff(pad, axis=1)
        row, x0 = np.nonzero(step == 1)
        _, x1 = np.nonzero(step == -1)       # the same rows, in the same order
        # A run continues the rectangle above it when the previous row has the same run.
        order = np.lexsort((row, x1, x0))
        row, x0, x1 = row[order], x0[order], x1[order]
        new = np.ones(len(row), dtype=bool)
        new[1:] = (x0[1:] != x0[:-1]) | (x1[1:] != x1[:-1]) | (row[1:] != row[:-1] + 1)
        first = np.flatnonzero(new)
        last = np.append(first[1:], len(row)) - 1
        rects = list(zip(zip(x0[first].tolist(), x1[first].tolist()), row[first].tolist(),
                         (row[last] + 1).tolist()))
        w, ht = self.grid.width, self.grid.height
        out = []
        for (x0, x1), y0, y1 in sorted(rects, key=lambda q: (q[1], q[0])):
            xa, xb = x0 * h, (w if x1 == nx else x1 * h)
            ya, yb = y0 * h, (ht if y1 == ny else y1 * h)
            out.append(((xa, ya), (xb, ya), (xb, yb), (xa, yb)))
        return tuple(out)


class ScanModel:
    """
    The map-free observer's knowledge: an occupancy grid, the latest view, the planning map.

    ``scenario`` is the planning scenario: the robots, sensor and schedule of
    ``template`` (whose obstacles are never read) on the workspace rectangle with
    :meth:`OccupancyGrid.blocked_rectangles` as obstacles.  It is rebuilt by
    ``refresh`` at most every ``map_period_s``; before the first scan everything is
    unknown (blocked).
    """

    def __init__(self, template: Scenario, n_beams: int = 720,
                 config: ScanModelConfig = ScanModelConfig()) -> None:
        ws = template.workspace
        self.config = config
        self.geometry = ScanGeometry.panorama(n_beams, template.sensor.min_range,
                                              template.sensor.max_range)
        self.robot_radius_m = float(template.observer.radius)
        self.target_radius_m = float(template.target.radius)
        self.grid = OccupancyGrid(ws.width, ws.height, config)
        self._template = replace(template, workspace=Workspace(ws.width, ws.height, ()))
        self._extent = math.hypot(ws.width, ws.height)
        self.view: Optional[LocalView] = None
        self.scenario = self._build()
        self.refreshed_s = -math.inf
        self.dirty = False

    def set_geometry(self, geometry: ScanGeometry) -> None:
        """Use another scan layout (a LaserScan's angle_min, increment, ranges)."""
        self.geometry = geometry

    def integrate(self, origin, camera_yaw_rad: float, ranges_m, target_xy=None) -> LocalView:
        """Add one scan taken at ``origin`` (map frame) and return its view."""
        view = local_view(origin, camera_yaw_rad, ranges_m, self.geometry, self.config,
                          target_xy, self.target_radius_m, self._extent)
        self.grid.integrate(view, self.robot_radius_m)
        self.view = view
        self.dirty = True
        return view

    def refresh(self, now_s: float, force: bool = False) -> bool:
        """Rebuild the planning map if new scans came and it is due; True when rebuilt."""
        if not self.dirty or (not force and now_s - self.refreshed_s
                              < self.config.map_period_s - 1e-9):
            return False
        self.scenario = self._build()
        self.refreshed_s = now_s
        self.dirty = False
        return True

    def _build(self) -> Scenario:
        t = self._template
        ws = Workspace(t.workspace.width, t.workspace.height, self.grid.blocked_rectangles())
        return replace(t, workspace=ws)

    def occlusion_edges(self) -> np.ndarray:
        """Return the latest view's occlusion edges, (K, 2, 2) (none before a scan)."""
        if self.view is None:
            return np.zeros((0, 2, 2))
        return self.view.occlusion_edges(self.config.gap_m)
