"""
Visibility geometry against independent brute-force checks .

The brute force uses shapely's DE-9IM ``relate`` (does the segment meet the
interior of the obstacle union?) and exact point-distance tests, never the
module's own code paths.  Scenes live on a lattice (integer vertices, query
points at multiples of 1/2) so that collinear vertices, points on edges,
vertices on rays and touching obstacles happen often and are decided exactly.
"""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import box, LineString, Point, Polygon
from tracker_planner import visibility as vis
from tracker_planner.scenario import Workspace

W, H = 20, 16


def _valid(poly, room):
    shape = Polygon(poly)
    return shape.is_valid and shape.area > 0 and room.covers(shape)


def random_scene(rng: np.random.Generator) -> Workspace:
    """Lattice obstacles: rectangles, touching pairs, collinear vertices, stars."""
    room = box(0, 0, W, H)
    obstacles = []
    for _ in range(rng.integers(2, 5)):              # plain and overlapping rectangles
        x0, y0 = rng.integers(0, W - 2), rng.integers(0, H - 2)
        x1 = min(W, x0 + rng.integers(1, 6))
        y1 = min(H, y0 + rng.integers(1, 6))
        obstacles.append([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    # a pair sharing an edge, a pair sharing only a corner
    x0, y0 = rng.integers(1, W - 6), rng.integers(1, H - 6)
    obstacles.append([(x0, y0), (x0 + 2, y0), (x0 + 2, y0 + 2), (x0, y0 + 2)])
    obstacles.append([(x0 + 2, y0), (x0 + 4, y0), (x0 + 4, y0 + 3), (x0 + 2, y0 + 3)])
    obstacles.append([(x0 + 4, y0 + 3), (x0 + 5, y0 + 3), (x0 + 5, y0 + 5), (x0 + 4, y0 + 5)])
    # collinear vertices: a rectangle with midpoints on its edges, a wall-touching one
    x0, y0 = rng.integers(0, W - 4), rng.integers(0, H - 4)
    obstacles.append([(x0, y0), (x0 + 2, y0), (x0 + 4, y0), (x0 + 4, y0 + 2), (x0 + 4, y0 + 4),
                      (x0 + 2, y0 + 4), (x0, y0 + 4), (x0, y0 + 2)])
    y0 = rng.integers(0, H - 3)
    obstacles.append([(0, y0), (1, y0), (1, y0 + 1), (1, y0 + 2), (0, y0 + 2)])
    for _ in range(2):                               # star-shaped lattice polygons
        c = rng.integers(3, [W - 3, H - 3])
        k = rng.integers(3, 8)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(1, 3, k)
        pts = np.round(c + np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)).astype(int)
        obstacles.append([tuple(p) for p in pts])
    keep, union = [], Polygon()
    for poly in obstacles:
        poly = [(float(x), float(y)) for x, y in poly]
        if not _valid(poly, room):
            continue
        # keep the union's vertices on the lattice too (partial overlaps of slanted
        # edges would add rounded intersection points, and brute force and module
        # would then judge slightly different unions)
        merged = union.union(Polygon(poly))
        coords = shapely.get_coordinates(merged)
        if np.array_equal(coords, np.round(coords)):
            keep.append(tuple(poly))
            union = merged
    return Workspace(float(W), float(H), tuple(keep))


def brute_visible(ws: Workspace, union, p, q) -> bool:
    """Visible iff both ends in the rectangle and pq meets no interior of the union."""
    room = box(0, 0, ws.width, ws.height)
    if not (room.covers(Point(p)) and room.covers(Point(q))):
        return False
    seg = Point(p) if tuple(p) == tuple(q) else LineString([p, q])
    return not shapely.relate_pattern(seg, union, 'T********')


def observer_points(ws: Workspace, rng: np.random.Generator) -> list:
    """Observer positions: vertices, edge midpoints, lattice and generic points."""
    verts = np.array([v for poly in ws.obstacles for v in poly])
    mids = np.array([0.5 * (np.add(poly[i], poly[i - 1]))
                     for poly in ws.obstacles for i in range(len(poly))])
    pts = [verts[rng.integers(len(verts))] for _ in range(2)]
    pts += [mids[rng.integers(len(mids))] for _ in range(2)]
    pts += [rng.integers(0, [2 * W + 1, 2 * H + 1], 2) * 0.5 for _ in range(2)]
    pts += [rng.uniform(0, [W, H]) for _ in range(2)]
    pts.append(np.array([0.0, rng.integers(0, 2 * H + 1) * 0.5]))   # on the wall
    return [np.asarray(p, dtype=float) for p in pts]


def lattice_queries(rng, n):
    return rng.integers(0, [2 * W + 1, 2 * H + 1], (n, 2)) * 0.5


SEEDS = list(range(6))


@pytest.fixture(params=['numpy', 'numba'])
def kernel(request, monkeypatch):
    """Run a test with the numpy blocks or with the compiled kernel for every call."""
    if request.param == 'numba':
        if vis._numba_kernel() is None:
            pytest.skip('numba kernel disabled')
        monkeypatch.setattr(vis, 'NUMBA_MIN_WORK', 0)
    else:
        monkeypatch.setattr(vis, 'NUMBA_MIN_WORK', 1 << 62)
    return request.param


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


# --------------------------------------------------------------------------- grids, C-space

def test_grid_nodes():
    g = vis.Grid(10.0, 5.0, 0.5)
    assert (g.nx, g.ny) == (20, 10)
    xy = g.node_xy()
    assert xy.shape == (10, 20, 2)
    assert xy[3, 7].tolist() == [3.75, 1.75]
    assert g.index_of([[3.75, 1.75], [100.0, -1.0]])[0].tolist() == [3, 0]
    assert vis.Grid(3.1, 1.0, 1.0).nx == 3     # every node lies in the workspace
    with pytest.raises(ValueError):
        vis.Grid(1.0, 1.0, 0.0)


@pytest.mark.parametrize('seed', [0, 1])
def test_rasterize_matches_brute_force(seed):
    rng = np.random.default_rng(200 + seed)
    ws = random_scene(rng)
    g = vis.Grid(float(W), float(H), 0.5)        # nodes at odd quarters: off the lattice
    g2 = vis.Grid(float(W), float(H), 1.0 / 3.0)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    region = vis.visibility_polygon(ws, observer_points(ws, rng)[4])
    for geom in (union, region):
        for grid in (g, g2):
            got = vis.rasterize(geom, grid)
            xy = grid.node_xy()
            want = np.array([[geom.distance(Point(x, y)) == 0 for x, y in row] for row in xy])
            assert np.array_equal(got, want)
    # nodes exactly on edges count as inside: the square [0.5,1.5]^2 holds 4 nodes (h = 0.5)
    sq = box(0.25, 0.25, 0.75, 0.75)
    assert vis.rasterize(sq, vis.Grid(2.0, 2.0, 0.5)).sum() == 4


@pytest.mark.parametrize('radius', [0.0, 0.4, 1.0])
def test_free_mask_matches_distance_brute_force(radius):
    rng = np.random.default_rng(300)
    ws = random_scene(rng)
    union = shapely.union_all([Polygon(p) for p in ws.obstacles])
    grid = vis.Grid(float(W), float(H), 0.3)
    got = vis.free_mask(ws, radius, grid)
    xy = grid.node_xy().reshape(-1, 2)
    dist = shapely.distance(union, shapely.points(xy))
    wall = np.minimum.reduce([xy[:, 0], W - xy[:, 0], xy[:, 1], H - xy[:, 1]])
    if radius == 0:
        # blocked only strictly inside: at distance 0 from the union, > 0 from its boundary
        on_edge = shapely.distance(union.boundary, shapely.points(xy)) == 0
        assert np.array_equal(got.ravel(), (dist > 0) | on_edge)
        return
    want = (dist >= radius) & (wall >= radius)
    # the buffer's chords cut the true circle by at most r (1 - cos(pi / 64))
    band = radius * (1 - math.cos(math.pi / (4 * vis.BUFFER_QUAD_SEGS))) + 1e-9
    clear = (np.abs(dist - radius) > band) & (np.abs(wall - radius) > 1e-9)
    assert np.array_equal(got.ravel()[clear], want[clear])
    assert clear.mean() > 0.9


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
    band = radius * (1 - math.cos(math.pi / (4 * vis.BUFFER_QUAD_SEGS))) + 1e-9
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


def test_grown_obstacles_contents():
    ws = Workspace(10.0, 10.0, (((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)),))
    assert vis.grown_obstacles(ws, 0.0).area == pytest.approx(4.0)
    grown = vis.grown_obstacles(ws, 1.0)
    exact = 4 + 4 * 2 + math.pi + (100 - 64)
    assert grown.area == pytest.approx(exact, rel=1e-3)
    assert grown.covers(Point(0.5, 5.0)) and not grown.covers(Point(2.0, 5.0))
    with pytest.raises(ValueError):
        vis.grown_obstacles(ws, -1.0)


def test_numba_and_numpy_kernels_agree(monkeypatch):
    if vis._numba_kernel() is None:
        pytest.skip('numba kernel disabled')
    rng = np.random.default_rng(500)
    ws = random_scene(rng)
    a = np.concatenate([lattice_queries(rng, 3000), rng.uniform(0, [W, H], (3000, 2))])
    b = np.concatenate([lattice_queries(rng, 3000), a[3000:] + rng.normal(0, 2, (3000, 2))])
    monkeypatch.setattr(vis, 'NUMBA_MIN_WORK', 0)
    fast = vis.segments_visible(ws, a, b), vis.segments_free(ws, 0.3, a, b)
    monkeypatch.setattr(vis, 'NUMBA_MIN_WORK', 1 << 62)
    slow = vis.segments_visible(ws, a, b), vis.segments_free(ws, 0.3, a, b)
    assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
    assert 0.1 < fast[0].mean() < 0.9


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
