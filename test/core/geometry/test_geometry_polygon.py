"""The exact visibility polygon against brute-force visibility (lattice scenes)."""

import math

from conftest import brute_visible, H, observer_points, random_scene, W
import numpy as np
import pytest
import shapely
from shapely.geometry import box, LineString, Point, Polygon
from tracker_planner import geometry as vis
from tracker_planner.scenario import Workspace

SEEDS = list(range(6))


def _boundary_samples(region, rng, n):
    rings = [r for part in shapely.get_parts(region) for r in
             [part.exterior, *part.interiors]]
    out = []
    for _ in range(n):
        ring = rings[rng.integers(len(rings))]
        out.append(ring.interpolate(rng.uniform(0, ring.length)).coords[0])
    return np.array(out)


def _tolerant_visible(room, shrunk, p, q):
    # visible unless the segment goes deeper than 1e-7 into an obstacle: for
    # points computed on the region's boundary (rounded to ~1e-15)
    if not (room.buffer(1e-9).covers(Point(p)) and room.buffer(1e-9).covers(Point(q))):
        return False
    return not LineString([p, q]).intersects(shrunk)


@pytest.mark.parametrize('seed', SEEDS)
def test_visibility_polygon_matches_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    shrunk = union.buffer(-1e-7)
    room = box(0, 0, W, H)
    mismatches = checked = 0
    for p in observer_points(ws, rng):
        region = vis.visibility_polygon(ws, p)
        assert region.is_valid
        assert region.is_empty or region.geom_type in ('Polygon', 'MultiPolygon')
        # generic queries: membership (closed, within 1e-9) == brute-force visibility
        queries = rng.uniform(0, [W, H], (60, 2))
        inside = shapely.dwithin(region, shapely.points(queries), 1e-9)
        want = np.array([brute_visible(ws, union, p, q) for q in queries])
        mismatches += int(np.count_nonzero(inside != want))
        checked += len(queries)
        # points on the region's boundary are visible; and the region is star-shaped at p
        if not region.is_empty:
            edge_pts = _boundary_samples(region, rng, 15)
            seen = [_tolerant_visible(room, shrunk, p, q) for q in edge_pts]
            mismatches += seen.count(False)
            checked += len(edge_pts)
            assert region.area <= room.area - union.area + 1e-9
    assert checked >= 500
    assert mismatches == 0


def test_visibility_polygon_simple_cases():
    ws = Workspace(10.0, 10.0, (((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)),))
    assert vis.visibility_polygon(ws, (5.0, 1.0)).area == pytest.approx(76.0)
    assert vis.visibility_polygon(ws, (5.0, 5.0)).is_empty              # inside
    assert vis.visibility_polygon(ws, (11.0, 5.0)).is_empty             # outside
    assert vis.visibility_polygon(Workspace(3.0, 2.0), (1.0, 1.0)).area == pytest.approx(6.0)
    # on the obstacle's bottom edge: every upward ray enters the obstacle at once
    assert vis.visibility_polygon(ws, (5.0, 4.0)).area == pytest.approx(40.0)
    # at an obstacle vertex: the half-plane below y = 4 plus the quadrant x > 6 ... no:
    # rays into the obstacle's quadrant are blocked; others see past it
    corner = vis.visibility_polygon(ws, (6.0, 4.0))
    assert not corner.contains(Point(5.0, 5.0)) and corner.covers(Point(9.0, 9.0))
    # at a workspace corner: the shadow behind the silhouette corners (6, 4) and (4, 6)
    shadow = Polygon([(6, 4), (10, 20 / 3), (10, 10), (20 / 3, 10), (4, 6), (6, 6)])
    assert vis.visibility_polygon(ws, (0.0, 0.0)).area == pytest.approx(96 - shadow.area)


def test_visibility_polygon_annulus():
    ws = Workspace(20.0, 20.0, ())
    region = vis.visibility_polygon(ws, (10.0, 10.0), min_range=2.0, max_range=5.0)
    assert region.area == pytest.approx(math.pi * (25 - 4), rel=1e-3)
    rng = np.random.default_rng(5)
    ws = random_scene(rng)
    p = (7.5, 8.0)
    queries = rng.uniform(0, [W, H], (2000, 2))
    d = np.hypot(*(queries - p).T)
    band = 1e-3                      # the inscribed range polygons are within 1e-4 R
    ok = (np.abs(d - 2.0) > band) & (np.abs(d - 6.0) > band)
    region = vis.visibility_polygon(ws, p, min_range=2.0, max_range=6.0)
    inside = shapely.dwithin(region, shapely.points(queries), 1e-9)
    want = vis.visible_mask(ws, p, queries, min_range=2.0, max_range=6.0)
    assert np.array_equal(inside[ok], want[ok])
    assert want[ok].any()


def test_visibility_polygon_many_vertices_is_valid():
    # a room full of thin lattice-aligned walls with collinear vertices
    obstacles = []
    for i in range(1, 19, 2):
        obstacles.append(((float(i), 1.0), (i + 0.5, 1.0), (i + 0.5, 7.0), (i + 0.5, 14.0),
                          (float(i), 14.0), (float(i), 7.0)))
    ws = Workspace(20.0, 16.0, tuple(obstacles))
    region = vis.visibility_polygon(ws, (0.25, 15.0))
    assert region.is_valid and region.area > 0
    rng = np.random.default_rng(3)
    q = rng.uniform(0, [20, 16], (3000, 2))
    inside = shapely.dwithin(region, shapely.points(q), 1e-9)
    assert np.array_equal(inside, vis.visible_mask(ws, (0.25, 15.0), q))


def test_visibility_polygon_at_a_pinch_point_and_on_a_seam():
    ws = Workspace(8.0, 8.0, (((2.0, 2.0), (4.0, 2.0), (4.0, 4.0), (2.0, 4.0)),
                              ((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0))))
    rng = np.random.default_rng(8)
    q = rng.uniform(0, 8, (3000, 2))
    for p in [(4.0, 4.0), (3.0, 4.0), (4.0, 3.0), (0.0, 4.0)]:
        region = vis.visibility_polygon(ws, p)
        assert region.is_valid and region.area > 0
        inside = shapely.dwithin(region, shapely.points(q), 1e-9)
        assert np.array_equal(inside, vis.visible_mask(ws, p, q)), p
    # from the pinch point both free quadrants are seen: two parts touching at p
    assert len(shapely.get_parts(vis.visibility_polygon(ws, (4.0, 4.0)))) == 2
