"""
The predicates (visible, blocked, free with a radius) against independent brute-force checks.

See ``geometry_scenes`` for the brute force and the lattice scenes.  Each test
runs with the compiled kernel and with its numpy twin.
"""

from conftest import (brute_visible, degenerate_segments, H, lattice_queries,
                      observer_points, random_scene, W)
import numpy as np
import pytest
import shapely
from shapely.geometry import box, LineString, Point, Polygon
from tracker_planner import geometry as vis
from tracker_planner.geometry import kernels
from tracker_planner.scenario import Workspace

SEEDS = list(range(6))


@pytest.fixture(params=['numpy', 'numba'])
def kernel(request):
    """Run a test with the numpy twins or with the compiled kernel."""
    if request.param == 'numba':
        if kernels.require('geometry') is None:
            pytest.skip(f'numba kernels off: {kernels.missing_reason("geometry")}')
        yield request.param
    else:
        with kernels.twins_only('geometry'):
            yield request.param


@pytest.mark.parametrize('seed, kernel', [(s, 'numpy') for s in SEEDS]
                         + [(s, 'numba') for s in SEEDS[:2]], indirect=['kernel'])
def test_visible_mask_matches_brute_force(seed, kernel):
    rng = np.random.default_rng(seed)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    checked = mismatches = 0
    for p in observer_points(ws, rng):
        verts = np.array([v for poly in ws.obstacles for v in poly], dtype=float)
        queries = np.concatenate([lattice_queries(rng, 50), rng.uniform(0, [W, H], (20, 2)),
                                  verts[rng.integers(len(verts), size=10)],
                                  [[-1.0, 3.0], [W + 0.5, 1.0]]])
        got = vis.visible_mask(ws, p, queries)
        want = np.array([brute_visible(ws, union, p, q) for q in queries])
        mismatches += int(np.count_nonzero(got != want))
        checked += len(queries)
        assert got.tolist() == [vis.is_visible(ws, p, q) for q in queries]
    assert checked >= 500
    assert mismatches == 0


def test_segments_visible_pairs_match_brute_force(kernel):
    rng = np.random.default_rng(11)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    a = lattice_queries(rng, 400)
    b = lattice_queries(rng, 400)
    b[:10] = a[:10]                                  # degenerate segments
    got = vis.segments_visible(ws, a, b)
    want = [brute_visible(ws, union, p, q) for p, q in zip(a, b)]
    assert got.tolist() == want
    grid_a = a.reshape(20, 20, 2)
    assert vis.segments_visible(ws, grid_a, b.reshape(20, 20, 2)).shape == (20, 20)


def test_grazing_cases_by_hand():
    ws = Workspace(10.0, 10.0, (((2.0, 2.0), (4.0, 2.0), (4.0, 4.0), (2.0, 4.0)),
                                ((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)),
                                ((6.0, 4.0), (8.0, 4.0), (8.0, 6.0), (6.0, 6.0))))
    p = (0.0, 0.0)
    cases = {
        (5.0, 5.0): False,       # inside an obstacle
        (9.0, 9.0): False,       # through the pinch point (4, 4) then the interior
        (1.0, 4.0): True,        # clear
        (2.0, 1.0): True,        # clear
        (6.0, 2.0): True,        # grazes corner (3, 1)? no: clear below
        (4.0, 2.0): True,        # a vertex, reached along the bottom edge line
        (6.0, 3.0): True,        # ray through (4, 2): touches the vertex only
    }
    for q, want in cases.items():
        assert vis.is_visible(ws, p, q) is want, q
    # running along an edge, and along the seam of two touching obstacles
    assert vis.is_visible(ws, (2.0, 1.0), (2.0, 4.5))
    assert vis.is_visible(ws, (0.0, 4.0), (4.0, 4.0))
    assert not vis.is_visible(ws, (6.0, 3.0), (6.0, 7.0))     # seam x = 6 is solid
    assert vis.is_visible(ws, (3.0, 5.0), (5.0, 3.0))          # pinch point (4, 4)
    # ranges and the distance band
    assert not vis.is_visible(ws, (1.0, 1.0), (1.0, 8.0), max_range=5.0)
    assert not vis.is_visible(ws, (1.0, 1.0), (1.0, 1.5), min_range=1.0)
    assert not vis.is_visible(ws, (1.0, 1.0), (1.0, 8.0), distance_band=(1.0, 3.0))
    assert vis.is_visible(ws, (1.0, 1.0), (1.0, 3.0), distance_band=(1.0, 3.0))


@pytest.mark.parametrize('radius', [0.0, 0.5])
def test_segments_free_matches_brute_force(radius, kernel):
    rng = np.random.default_rng(400)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    a = rng.uniform(-0.5, [W + 0.5, H + 0.5], (600, 2))
    b = a + rng.normal(0, 3, (600, 2))
    got = vis.segments_free(ws, radius, a, b)
    room = box(0, 0, W, H)
    inner = box(radius, radius, W - radius, H - radius)
    band = 1e-7                      # the rule is exact up to its tolerance (2e-8 here)
    checked = 0
    for i, (p, q) in enumerate(zip(a, b)):
        seg = LineString([p, q])
        in_room = room.covers(Point(p)) and room.covers(Point(q))
        if radius == 0:
            want = in_room and not shapely.relate_pattern(seg, union, 'T********')
        else:
            d = seg.distance(union)
            if abs(d - radius) <= band:
                continue
            want = in_room and d >= radius and inner.covers(seg)
        assert bool(got[i]) == want, (p, q)
        checked += 1
    assert checked > 500


@pytest.mark.parametrize('seed', range(3))
def test_batched_predicates_equal_the_exact_ones_on_degenerate_segments(seed, kernel):
    """Grazing a vertex, collinear with an edge, ending on an edge: batched == exact."""
    rng = np.random.default_rng(600 + seed)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    a, b = degenerate_segments(ws, rng, 400)
    a = np.concatenate([a, lattice_queries(rng, 200)])
    b = np.concatenate([b, lattice_queries(rng, 200)])
    got = vis.segments_visible(ws, a, b)
    want = np.array([brute_visible(ws, union, p, q) for p, q in zip(a, b)])
    assert np.array_equal(got, want)
    assert 0.1 < got.mean() < 0.9
    # the scalar form, the pairwise form and free with radius 0 give the same answers
    assert got.tolist() == [vis.is_visible(ws, p, q) for p, q in zip(a, b)]
    assert np.array_equal(vis.segments_free(ws, 0.0, a, b), got)
    sc_like = _as_scenario(ws)
    pairs = vis.visible_from(sc_like, a[:40], b[:50])
    assert np.array_equal(pairs, [[brute_visible(ws, union, p, q) for q in b[:50]]
                                  for p in a[:40]])


def _as_scenario(ws):
    from tracker_planner.scenario import scenario_from_dict
    return scenario_from_dict({
        'name': 'lattice', 'workspace': [ws.width, ws.height],
        'obstacles': [list(map(list, p)) for p in ws.obstacles],
        'observer': {'start': [0.5, 0.5], 'radius': 0.25, 'max_speed': 1.0},
        'target': {'start': [1.0, 0.5], 'max_speed': 0.5, 'motion': {'type': 'random'}},
        'sensor': {'min_range': 0.0, 'max_range': float('inf')}, 'stage_period': 0.5})


def test_free_with_a_radius_is_exact_at_the_touching_distance(kernel):
    """A disc passing exactly r from an edge, a corner or a wall is free; closer is not."""
    ws = Workspace(10.0, 10.0, (((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)),))
    r = 0.5
    cases = [
        ((1.0, 3.5), (9.0, 3.5), True),      # along the bottom edge at exactly r
        ((1.0, 3.49), (9.0, 3.49), True),    # farther
        ((1.0, 3.51), (9.0, 3.51), False),   # closer
        ((3.5, 1.0), (3.5, 9.0), True),      # along the left edge at exactly r
        ((0.5, 1.0), (0.5, 9.0), True),      # along the wall at exactly r
        ((0.49, 1.0), (0.49, 9.0), False),   # closer to the wall
        ((6.4, 6.3), (6.3, 6.4), True),      # past the corner (6, 6): |.| = 0.35 * sqrt(2) ...
        ((1.0, 1.0), (5.0, 5.0), False),     # into the obstacle
        ((5.0, 5.0), (5.0, 5.0), False),     # a point inside
        ((5.0, 3.5), (5.0, 3.5), True),      # a point at exactly r
    ]
    a = np.array([c[0] for c in cases])
    b = np.array([c[1] for c in cases])
    want = [c[2] for c in cases]
    want[6] = bool(np.hypot(0.35, 0.35) >= r)   # the corner case, computed
    assert vis.segments_free(ws, r, a, b).tolist() == want
    assert vis.points_free(ws, r, a[[8, 9]]).tolist() == [False, True]


def test_inside_obstacle_matches_brute_force(kernel):
    rng = np.random.default_rng(700)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    pts = np.concatenate([lattice_queries(rng, 500), rng.uniform(0, [W, H], (500, 2))])
    got = vis.inside_obstacle(ws, pts)
    want = shapely.contains_xy(union, pts[:, 0], pts[:, 1]) & (
        shapely.distance(union.boundary, shapely.points(pts)) > 1e-7)
    assert np.array_equal(got, want)
    assert got.any() and not got.all()
