"""Tests of escape_tree against hand-made visibility regions with known escape paths."""

import math

import numpy as np
import pytest
from tracker_planner.mapfree.scan_model import LocalView
from tracker_planner.scenario import scenario_from_dict
from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
from tracker_planner.strategies.escape_tree import occluding_vertices, swung_edges


def _scenario(obstacles=(), max_range=math.inf):
    data = {'name': 't', 'workspace': [10.0, 10.0],
            'obstacles': [list(map(list, o)) for o in obstacles],
            'observer': {'start': [3.0, 5.0], 'radius': 0.2, 'max_speed': 1.0},
            'target': {'start': [5.0, 7.0], 'radius': 0.0, 'max_speed': 1.0,
                       'motion': {'type': 'random'}},
            'sensor': {'min_range': 0.0, 'max_range': max_range},
            'stage_period': 0.5}
    return scenario_from_dict(data)


def _view(origin, ranges, hit=None, on_target=None):
    """A hand-made view: beam i at angle 2 pi i / n from origin."""
    r = np.asarray(ranges, dtype=float)
    ang = 2 * math.pi * np.arange(len(r)) / len(r)
    pts = np.asarray(origin) + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    hit = np.ones(len(r), dtype=bool) if hit is None else np.asarray(hit)
    tgt = np.zeros(len(r), dtype=bool) if on_target is None else np.asarray(on_target)
    return LocalView(np.asarray(origin, dtype=float), pts, r, hit, tgt)


def test_occluding_vertices_are_the_near_ends_of_range_jumps():
    view = _view((0.0, 0.0), [2, 2, 2, 5, 5, 5, 2, 2])
    corners, far = occluding_vertices(view, 0.4)
    assert len(corners) == 2
    assert np.allclose(corners, view.points[[2, 6]])
    assert np.allclose(far, view.points[[3, 5]])


def test_range_limit_and_target_shadow_have_no_vertex():
    hit = [True, True, False, False, True, True, True, True]
    view = _view((0.0, 0.0), [2, 2, 6, 6, 2, 2, 2, 2], hit=hit)
    corners, far = occluding_vertices(view, 0.4)
    # Pieces 1-2 and 3-4 border the range limit: their vertices are the returns.
    assert np.allclose(corners, view.points[[1, 4]])
    tgt = [False] * 6 + [True, False]
    view = _view((0.0, 0.0), [2, 2, 2, 2, 2, 2, 1.0, 2], on_target=tgt,
                 hit=[True] * 6 + [False, True])
    corners, _ = occluding_vertices(view, 0.4)
    assert len(corners) == 0


def test_swung_edge_turns_about_its_corner_away_from_the_observer():
    pts = swung_edges(np.array([[3.0, 5.0], [3.0, 3.0]]), np.array([[5.0, 5.0]]), 1.0, 0.5)
    assert pts.shape == (2, 1, 3, 2)
    assert pts[0, 0].tolist() == [[5.0, 5.0], [5.5, 5.0], [6.0, 5.0]]
    assert pts[1, 0, 2] == pytest.approx([5 + 1 / math.sqrt(2), 5 + 1 / math.sqrt(2)])


def _one_edge_view():
    # The observer at (3, 5) sees a corner at (5, 5) with the view going on behind it
    # along +x: one occlusion edge, vertex (5, 5).
    return LocalView(np.array([3.0, 5.0]), np.array([[5.0, 5.0], [9.0, 5.0], [3.0, 9.0]]),
                     np.array([2.0, 6.0, 4.0]), np.array([True, True, True]),
                     np.zeros(3, dtype=bool))


@pytest.mark.parametrize('end, expected', [
    ((3.0, 5.0), 2.0),                      # perpendicular drop onto the edge y = 5
    ((3.0, 3.0), math.sqrt(2.0)),           # the edge swung up: closer to the target
    ((3.0, 9.0), 2.0),                      # swung away: the way out is the corner itself
])
def test_escape_distance_is_the_shortest_path_to_the_swung_edge(end, expected):
    sc = _scenario()
    s = make_strategy('escape_tree', sc, resolution_m=0.05, edge_step_m=0.02,
                      edge_length_m=4.0, target_speed_mps=1.0)
    tau = s.escape_times(np.array([end]), (5.0, 7.0), _one_edge_view())
    # Grid geodesics overestimate by at most ~8 % (8-connectivity) plus a cell.
    assert expected - 0.02 <= tau[0] <= 1.09 * expected + 0.1


def test_escape_path_goes_around_a_wall_between_target_and_edge():
    # A wall from x = 4 to 7 at y = 6 lies between the target (5, 7) and the edge: the
    # shortest escape path goes round its left end (4, 6.1) to the corner (5, 5):
    # |(5, 7) - (4, 6.1)| + |(4, 6.1) - (5, 5)| = 1.345 + 1.487 = 2.83.
    sc = _scenario([[(4.0, 5.9), (7.0, 5.9), (7.0, 6.1), (4.0, 6.1)]])
    s = make_strategy('escape_tree', sc, resolution_m=0.05, edge_step_m=0.02,
                      edge_length_m=4.0, target_speed_mps=1.0)
    view = _one_edge_view()
    tau = s.escape_times(np.array([[3.0, 5.0]]), (5.0, 7.0), view)
    # Ends that do not see the target score 0: the wall hides it from (3, 5).
    assert tau[0] == 0.0
    open_sc = _scenario()
    s_open = make_strategy('escape_tree', open_sc, resolution_m=0.05, edge_step_m=0.02,
                           edge_length_m=4.0, target_speed_mps=1.0)
    end = np.array([[2.0, 8.0]])
    walled = s.escape_times(end, (5.0, 7.0), view)[0]
    free = s_open.escape_times(end, (5.0, 7.0), view)[0]
    assert free < walled
    assert 2.83 - 0.02 <= walled <= 1.09 * 2.83 + 0.1


def test_range_limit_is_a_way_out():
    sc = _scenario(max_range=3.0)
    s = make_strategy('escape_tree', sc, target_speed_mps=1.0)
    no_edges = _view((3.0, 5.0), [3.0] * 8, hit=[False] * 8)
    tau = s.escape_times(np.array([[3.0, 5.0], [4.0, 6.0]]), (5.0, 5.0), no_edges)
    assert tau == pytest.approx([1.0, 3.0 - math.sqrt(2.0)])


def test_decision_moves_to_swing_the_edge_away_from_the_target():
    # A box whose corner (5, 5) hides the space above it from an observer at (3, 4.5);
    # the target at (6, 5.6) is 0.34 m above the shadow's edge (the ray from the
    # observer through the corner). Moving up swings the edge down, away from the
    # target; moving down brings it onto the target.
    sc = _scenario([[(5.0, 2.0), (8.0, 2.0), (8.0, 5.0), (5.0, 5.0)]])
    s = make_strategy('escape_tree', sc, target_speed_mps=1.0, tie_s=0.0, resolution_m=0.05)
    obs = ObserverState((3.0, 4.5))
    belief = TargetBelief((6.0, 5.6), visible=True)
    corners, _ = occluding_vertices(s.view(obs), 0.4)
    assert np.min(np.hypot(*(corners - (5.0, 5.0)).T)) < 0.05
    actions = s.candidates(obs)
    tau = s.score_actions(actions, obs, belief, 0.0)
    assert 0.32 <= tau[0] <= 1.09 * 0.34 + 0.1                # stay: the edge is close
    dec = s.decide(obs, belief, 0.0)
    assert dec.score_name == 't_esc_s'
    assert dec.goal[1] > 4.5
    assert dec.score == pytest.approx(tau.max())
    assert tau.max() > tau[0] + 0.2


def test_a_wall_seen_at_a_grazing_angle_is_a_surface():
    sc = _scenario([[(4.0, 4.0), (9.0, 4.0), (9.0, 4.2), (4.0, 4.2)]])
    s = make_strategy('escape_tree', sc, n_rays=1440)
    view = s.view(ObserverState((3.0, 4.5)))
    corners, _ = occluding_vertices(view, 0.4)
    # The top face (y = 4.2), seen at grazing angles from 0.3 m above, has range jumps
    # of up to ~0.5 m between beams but no occlusion edge, except at its far end (9, 4.2):
    # there the last return on the face (within one beam's spacing along the face, ~0.5
    # m) is the vertex of the shadow behind the corner.
    on_face = np.abs(corners[:, 1] - 4.2) < 0.01
    assert on_face.sum() == 1
    assert 8.4 < corners[on_face][0, 0] <= 9.0
