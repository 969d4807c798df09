"""
The map-free strategies decide on the scan alone: never on the scenario's obstacles.

Each strategy is handed an empty scenario map whose obstacles cannot even be read
(reading them fails the test), and scans from two worlds, one with a wall and one
without: the decisions must differ, and the one with the wall must respect it.
"""

from dataclasses import replace
import math

import numpy as np
import pytest
from sim_world.camera import Camera
from tracker_planner import geometry as geo
from tracker_planner.mapfree.planning import make_planner_strategy, MapFree
from tracker_planner.scenario import scenario_from_dict, Workspace
from tracker_planner.strategies import ObserverState, TargetBelief

WALL = [(3.5, 2.0), (3.7, 2.0), (3.7, 8.0), (3.5, 8.0)]


class SealedWorkspace(Workspace):
    """A workspace whose obstacles cannot be read (a map-free planner must not need them)."""

    def __getattribute__(self, name):
        if name == 'obstacles':
            raise AssertionError("a map-free strategy read the scenario's obstacles")
        return super().__getattribute__(name)


def _scenario(obstacles=()):
    return scenario_from_dict({
        'name': 't', 'workspace': [10.0, 10.0],
        'obstacles': [list(map(list, o)) for o in obstacles],
        'observer': {'start': [3.0, 5.0], 'radius': 0.2, 'max_speed': 1.0},
        'target': {'start': [4.5, 6.5], 'radius': 0.2, 'max_speed': 1.0,
                   'motion': {'type': 'random'}},
        'sensor': {'min_range': 0.0, 'max_range': 6.0}, 'stage_period': 0.5})


def _sealed_empty():
    sc = _scenario()
    ws = sc.workspace
    return replace(sc, workspace=SealedWorkspace(ws.width, ws.height, ()))


def _scan(world, origin, target):
    cam = Camera(world)
    dist, _ = cam.cast(origin[0], origin[1], 0.0, target)
    ok = (dist >= cam.min_range) & (dist <= cam.max_range)
    return np.where(ok, dist, np.inf)[::-1]


def _decide(name, world, observer, target, visible=True):
    strategy = make_planner_strategy(name, _sealed_empty(), 'scan')
    assert isinstance(strategy, MapFree)
    strategy.on_scan(observer, 0.0, _scan(world, observer, target),
                     target if visible else None)
    dec = strategy.decide(ObserverState(observer), TargetBelief(target, visible=visible), 0.0)
    return strategy, dec


@pytest.mark.parametrize('name', ['reach_guard', 'escape_tree', 'chase', 'visibility_chase',
                                  'max_escape_time'])
def test_decisions_use_only_the_scan(name):
    observer, target = (3.0, 5.0), (5.5, 6.0)
    open_room = _scenario()
    s_open, d_open = _decide(name, open_room, observer, target)
    assert not d_open.action.is_stay
    # Put a box where the open room's decision goes: only the scan can tell.
    x, y = d_open.action.end
    box = [(x - 0.15, y - 0.15), (x + 0.15, y - 0.15), (x + 0.15, y + 0.15),
           (x - 0.15, y + 0.15)]
    with_box = _scenario([box])
    s_box, d_box = _decide(name, with_box, observer, target)
    # The scan decides: the box changes the decision ...
    assert d_box.action.end != pytest.approx(d_open.action.end, abs=1e-6)
    # ... and the move never runs into it (the planning map holds what was seen).
    assert geo.segments_free(with_box, with_box.observer.radius,
                             np.array([observer]), np.array([d_box.action.end]))[0]
    # The planning map is what the scan showed: the box is blocked, and so is the
    # space behind it, never seen; in the open room the same point is free.
    behind = np.array([[x, y]]) + 0.9 * (np.array([[x, y]]) - observer)
    assert not geo.points_free(s_box.scenario, 0.0, np.array([[x, y]]))[0]
    assert not geo.points_free(s_box.scenario, 0.0, behind)[0]
    assert geo.points_free(s_open.scenario, 0.0, behind)[0]


def test_unknown_space_is_not_free_before_the_first_scan():
    strategy = make_planner_strategy('reach_guard', _sealed_empty(), 'scan')
    dec = strategy.decide(ObserverState((3.0, 5.0)), TargetBelief((4.0, 5.0), visible=True),
                          0.0)
    assert dec.action.is_stay


def test_map_free_search_stays_in_seen_space():
    # The target is lost: the search's moves stay in the space the scan showed free.
    observer = (3.0, 5.0)
    world = _scenario([WALL])
    s, dec = _decide('reach_guard', world, observer, (2.0, 7.0), visible=False)
    r = world.observer.radius
    assert geo.segments_free(s.scenario, r, np.array([observer]),
                             np.array([dec.action.end]))[0]
    assert math.dist(dec.action.end, observer) <= world.observer.max_speed * 0.5 + 1e-9
