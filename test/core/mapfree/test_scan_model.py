"""Tests of the scan model: local visibility region, occupancy grid, planning map."""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import box
from sim_world.camera import Camera
from tracker_planner import geometry as geo
from tracker_planner import mapgen
from tracker_planner.geometry import Grid
from tracker_planner.geometry.grid import rasterize
from tracker_planner.mapfree.scan_model import (local_view, OccupancyGrid, ScanGeometry,
                                                ScanModel, ScanModelConfig)
from tracker_planner.scenario import scenario_from_dict


def _scenario(obstacles=(), width=10.0, height=10.0, max_range=6.0, min_range=0.0):
    data = {'name': 't', 'workspace': [width, height],
            'obstacles': [list(map(list, o)) for o in obstacles],
            'observer': {'start': [2.0, 5.0], 'radius': 0.2, 'max_speed': 1.0},
            'target': {'start': [8.0, 5.0], 'radius': 0.25, 'max_speed': 1.0,
                       'motion': {'type': 'random'}},
            'sensor': {'min_range': min_range, 'max_range': max_range},
            'stage_period': 1.0}
    return scenario_from_dict(data)


def _scan(sc, origin, yaw=0.0, target=None, n=720):
    """Return the simulator's LaserScan ranges at origin (true camera yaw ``yaw``)."""
    cam = Camera(sc)
    dist, _ = cam.cast(origin[0], origin[1], yaw, target)
    ok = (dist >= cam.min_range) & (dist <= cam.max_range)
    return np.where(ok, dist, np.inf)[::-1]


def test_scan_geometry_is_the_simulators_laser_scan():
    g = ScanGeometry.panorama(720)
    a = g.angles()
    assert a[0] == pytest.approx(-math.pi + math.pi / 720)
    assert np.diff(a) == pytest.approx(np.full(719, 2 * math.pi / 720))


def test_view_of_a_closed_room_has_no_occlusion_edges():
    sc = _scenario(max_range=math.inf)
    o = (5.0, 5.0)
    view = local_view(o, 0.0, _scan(sc, o), ScanGeometry.panorama(720))
    assert view.hit.all()
    assert shapely.Polygon(view.points).area == pytest.approx(100.0, rel=1e-3)
    assert len(view.occlusion_edges(0.4)) == 0


def test_an_occluder_gives_occlusion_edges_at_its_range_jumps():
    # A box in front of the observer: its two silhouette edges are range discontinuities.
    sc = _scenario([[(6, 4), (7, 4), (7, 6), (6, 6)]], max_range=math.inf)
    o = (3.0, 5.0)
    view = local_view(o, 0.0, _scan(sc, o), ScanGeometry.panorama(720))
    edges = view.occlusion_edges(0.4)
    assert len(edges) == 2
    # Each joins a point on the box's front (x = 6) to the far wall (x = 10).
    xs = np.sort(edges[:, :, 0], axis=1)
    assert xs[:, 0] == pytest.approx([6.0, 6.0], abs=0.05)
    assert xs[:, 1] == pytest.approx([10.0, 10.0], abs=0.05)
    # The silhouette corners: the box's corners (6, 4) and (6, 6) seen from o.
    near = edges[np.arange(2), np.argmin(edges[:, :, 0], axis=1)]
    assert sorted(near[:, 1]) == pytest.approx([4.0, 6.0], abs=0.05)


def test_range_limit_and_target_shadow_face_unknown_space():
    sc = _scenario(max_range=3.0)
    o = (5.0, 5.0)
    g = ScanGeometry.panorama(720, 0.0, 3.0)
    ranges = _scan(sc, o)
    assert np.isinf(ranges).all()          # every wall is beyond 3 m
    view = local_view(o, 0.0, ranges, g)
    assert not view.hit.any()
    assert np.hypot(*(view.points - o).T) == pytest.approx(np.full(720, 3.0))
    assert len(view.occlusion_edges(0.4)) == 720   # the whole range circle
    # The target's returns end the beams but are not surfaces.
    t = (6.5, 5.0)
    ranges = _scan(sc, o, target=t)
    view = local_view(o, 0.0, ranges, g, target_xy=t, target_radius_m=0.25)
    hit_target = np.isfinite(ranges)
    assert hit_target.any() and not view.hit.any()


def test_no_returns_next_to_a_near_return_are_a_surface_too_near():
    g = ScanGeometry.panorama(8, 0.3, 6.0)
    ranges = np.array([np.inf, np.inf, 0.35, np.inf, np.inf, 2.0, np.inf, np.inf])
    view = local_view((5.0, 5.0), 0.0, ranges, g)
    # Beams 3 and 4 (between the near return 0.35 and the return at 2.0) and the run 6, 7,
    # 0, 1 (between 2.0 and 0.35, cyclic) all touch a near return: taken as returns at 0.3.
    assert view.hit.all()
    assert view.ranges_m[[0, 1, 3, 4, 6, 7]] == pytest.approx(np.full(6, 0.3))
    far = np.array([np.inf, np.inf, 1.0, np.inf, np.inf, 2.0, np.inf, np.inf])
    view = local_view((5.0, 5.0), 0.0, far, g)
    assert view.hit.tolist() == [False, False, True, False, False, True, False, False]
    assert view.ranges_m[0] == 6.0


def test_grid_marks_seen_free_occupied_and_leaves_the_rest_unknown():
    sc = _scenario([[(6, 4), (7, 4), (7, 6), (6, 6)]], max_range=math.inf)
    o = (3.0, 5.0)
    grid = OccupancyGrid(10.0, 10.0, ScanModelConfig(resolution_m=0.1))
    view = local_view(o, 0.0, _scan(sc, o), ScanGeometry.panorama(720))
    grid.integrate(view, 0.2)
    free, occ, unk = grid.known_free(), grid.occupied(), grid.unknown()
    assert not (free & occ).any() and not (free & unk).any() and not (occ & unk).any()
    iy, ix = grid.grid.index_of(np.array([[2.0, 2.0], [6.05, 5.0], [8.5, 5.0]]))
    assert free[iy[0], ix[0]]            # open floor in view
    assert occ[iy[1], ix[1]]             # the box's front face
    assert unk[iy[2], ix[2]]             # behind the box: never seen
    # No cell seen free lies inside the box (beyond the half-cell of its face).
    inner = rasterize(box(6.1, 4.1, 6.9, 5.9), grid.grid)
    assert not (free & inner).any()
    assert unk[inner].all()


def test_blocked_rectangles_cover_exactly_the_cells_not_known_free():
    rng = np.random.default_rng(3)
    grid = OccupancyGrid(3.0, 2.0, ScanModelConfig(resolution_m=0.25))
    grid.log_odds[:] = rng.choice([-1.0, 0.0, 2.0], size=grid.log_odds.shape)
    rects = grid.blocked_rectangles()
    union = shapely.union_all([shapely.Polygon(r) for r in rects])
    covered = rasterize(union, grid.grid)
    assert np.array_equal(covered, ~grid.known_free())
    # Merging: far fewer rectangles than blocked cells.
    grid.log_odds[:] = 0.0
    grid.log_odds[2:5, 3:9] = -1.0
    assert len(grid.blocked_rectangles()) == 4


def test_planning_map_unknown_is_not_free_and_hides_the_target():
    # The template's obstacles are never used: the planning map holds only what was seen.
    sc = _scenario([[(6, 4), (7, 4), (7, 6), (6, 6)]], max_range=math.inf)
    model = ScanModel(sc, 720, ScanModelConfig(resolution_m=0.1))
    assert len(model.scenario.obstacles) == 1          # before any scan: all unknown
    assert not geo.points_free(model.scenario, 0.0, np.array([[3.0, 5.0]]))[0]
    o = (3.0, 5.0)
    model.integrate(o, 0.0, _scan(sc, o))
    assert model.refresh(0.0)
    m = model.scenario
    pts = np.array([[3.0, 5.0], [2.0, 8.0], [8.5, 5.0], [6.5, 5.0]])
    free = geo.points_free(m, 0.0, pts)
    assert free.tolist() == [True, True, False, False]
    # Sight: open floor is visible, the space behind the box (unknown) is not.
    vis = geo.visible_from(m, np.array([o]), np.array([[2.0, 8.0], [8.5, 5.0]]))[0]
    assert vis.tolist() == [True, False]
    # Refresh waits for map_period_s and for new scans.
    model.integrate((3.0, 6.0), 0.0, _scan(sc, (3.0, 6.0)))
    assert not model.refresh(0.1)
    assert model.refresh(1.1)
    assert not model.refresh(5.0)


def test_views_accumulate_and_never_free_a_true_obstacle_on_unseen_maps():
    sc = mapgen.generate('clutter', 4242)
    model = ScanModel(sc, 720, ScanModelConfig(resolution_m=0.1))
    free_before = 0
    start = np.array(sc.observer.start)
    for k, step in enumerate([(0, 0), (0.5, 0), (1.0, 0.3), (1.5, 0.3)]):
        o = start + step
        if not geo.points_free(sc, sc.observer.radius, o[None])[0]:
            continue
        model.integrate(o, 0.0, _scan(sc, o))
        free = int(model.grid.known_free().sum())
        assert free >= free_before
        free_before = free
    grid = model.grid.grid
    inner = rasterize(geo.obstacle_union(sc).buffer(-0.1), grid)
    assert free_before > 0
    assert not (model.grid.known_free() & inner).any()


def test_grid_needs_a_resolution_that_fits():
    with pytest.raises(ValueError, match='resolution'):
        Grid(1.0, 1.0, 0.0)
