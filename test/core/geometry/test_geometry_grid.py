"""Grids, rasterisation, grown obstacles and free masks against brute force."""

import math

from conftest import H, observer_points, random_scene, W
import numpy as np
import pytest
import shapely
from shapely.geometry import box, Point, Polygon
from tracker_planner import geometry as vis
from tracker_planner.scenario import Workspace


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
    # exact up to the tolerance; touching is free
    band = 1e-7
    clear = (np.abs(dist - radius) > band) & (np.abs(wall - radius) > band)
    assert np.array_equal(got.ravel()[clear], want[clear])
    assert clear.mean() > 0.99
    # the mask is the point predicate at the nodes
    assert np.array_equal(got.ravel(), vis.points_free(ws, radius, xy))


def test_grown_obstacles_contents():
    ws = Workspace(10.0, 10.0, (((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)),))
    assert vis.grown_obstacles(ws, 0.0).area == pytest.approx(4.0)
    grown = vis.grown_obstacles(ws, 1.0)
    exact = 4 + 4 * 2 + math.pi + (100 - 64)
    assert grown.area == pytest.approx(exact, rel=1e-3)
    assert grown.covers(Point(0.5, 5.0)) and not grown.covers(Point(2.0, 5.0))
    with pytest.raises(ValueError):
        vis.grown_obstacles(ws, -1.0)
