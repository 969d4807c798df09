"""
The geometry of the workspace: what is visible, what is free, where rays hit (one engine).

Every part of the package -- the strategies, the offline and optimal DPs, the
evaluator, the trial metrics, the simulator (``sim_world``) and the synthetic
perception -- asks these questions here, so they all get the same answers.

The rule
--------
Obstacles are solid: their *union* blocks (a seam between two obstacles that
share an edge blocks; a single shared corner does not).  With the tolerance
``tol = EPS_REL * max(width, height)`` (``EPS_REL`` = 1e-9):

- **blocked(a, b)**: the segment meets the interior of the union: it properly
  crosses a boundary edge (each endpoint farther than ``tol`` from the other
  line), or the midpoint of a piece between consecutive boundary contacts lies
  inside the union farther than ``tol`` from its boundary.  *Grazing is not
  blocked*: touching a vertex, running along an edge, or ending on the
  boundary.
- **visible(a, b)**: both points lie in the closed workspace rectangle, the
  distance is within the sensor's [min_range, max_range] (and the distance
  band, when given), and the segment is not blocked.
- **free(a, b, r)**: a disc of radius r moving from a to b: both ends lie in
  the workspace shrunk by r (within ``tol``), the segment is not blocked, and
  no boundary edge is nearer than ``r - tol`` (touching is free).  free with
  r = 0 is visible without the ranges; a point is free when the zero-length
  move is.

Scenario coordinates on a lattice (integers, multiples of 1/2^k) are decided
exactly.  The planner's scores, the evaluator's and the bag metric's visible
fractions, the target behaviours and the controller's keep-clear check all use
these predicates.

The ray caster (:mod:`~tracker_planner.geometry.raycast`) serves the
simulator's camera and scan, the synthetic perception and the escape rays; its
rule is in that module.

Modules
-------
- :mod:`.obstacles`: the obstacle and edge set, built once per workspace and
  cached; grown obstacles and the free space;
- :mod:`.predicates`: the batched predicates above, plus clearance;
- :mod:`.raycast`: the ray caster;
- :mod:`.grid`: node grids, rasterisation, free masks; :mod:`.raster`: fast
  scan conversion for the offline DP;
- :mod:`.polygon`: the exact visibility polygon;
- :mod:`.kernels`: the one loader of the optional numba and C kernels (defer,
  load in the background, ``TRACKER_PLANNER_NO_NUMBA``).

Every compiled kernel (``_numba``) has a numpy twin with the same decisions;
the core needs only numpy and shapely.
"""

from tracker_planner.geometry.grid import free_mask, Grid, rasterize
from tracker_planner.geometry.obstacles import (BUFFER_QUAD_SEGS, EPS_REL, free_space,
                                                grown_obstacles, obstacle_union, Obstacles,
                                                obstacles, polygon_edges, rect_edges, SceneLike)
from tracker_planner.geometry.polygon import visibility_polygon
from tracker_planner.geometry.predicates import (clearance, in_workspace, inside_obstacle,
                                                 is_visible, point_segment_distance,
                                                 points_free, reach_max, segments_free,
                                                 segments_visible, unit, visible_from,
                                                 visible_mask, wrap)
from tracker_planner.geometry.raycast import cast, ray_exit

__all__ = [
    'BUFFER_QUAD_SEGS', 'cast', 'clearance', 'EPS_REL', 'free_mask', 'free_space', 'Grid',
    'grown_obstacles', 'in_workspace', 'inside_obstacle', 'is_visible', 'obstacle_union',
    'obstacles', 'Obstacles', 'point_segment_distance', 'points_free', 'polygon_edges',
    'rasterize', 'ray_exit', 'reach_max', 'rect_edges', 'SceneLike', 'segments_free',
    'segments_visible', 'unit', 'visibility_polygon', 'visible_from', 'visible_mask', 'wrap',
]
