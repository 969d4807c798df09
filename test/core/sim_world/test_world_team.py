"""A World with a team of observers: one robot and one camera each; mates occlude."""

import os

from conftest import REPO
import numpy as np
import pytest
from sim_world.camera import HIT_OBSTACLE, HIT_TARGET
from sim_world.world import World
from tracker_planner import mapgen
from tracker_planner.scenario import load_scenario

DEFAULT = os.path.join(REPO, 'config', 'scenarios', 'default.yaml')


@pytest.fixture(scope='module')
def one():
    return load_scenario(DEFAULT)


def test_with_observers_is_seeded_and_free(one):
    a, b = mapgen.with_observers(one, 3, 4), mapgen.with_observers(one, 3, 4)
    assert a.team_names == ('observer', 'observer_2', 'observer_3')
    assert [m.start for m in a.team] == [m.start for m in b.team]
    assert a.team[0].start == one.observer.start
    from tracker_planner import geometry
    starts = np.array([m.start for m in a.team])
    assert (geometry.clearance(a, starts) > a.observer.radius).all()
    assert mapgen.with_observers(one, 1, 4).team == (a.team[0],)


def test_each_observer_moves_and_renders(one):
    sc = mapgen.with_observers(one, 3, 1)
    w = World(sc, seed=0)
    assert w.observers == sc.team_names
    w.command('observer_3', 0.4, 0.0)
    before = {n: w.state(n).position for n in w.observers}
    for _ in range(10):
        w.step(0.1)
    moved = {n: np.hypot(*np.subtract(w.state(n).position, before[n])) for n in w.observers}
    assert moved['observer_3'] > 0.2 and moved['observer'] < 1e-9
    assert w.state('observer') == w.state(w.observers[0])
    frames = [w.render_camera(n) for n in w.observers]
    assert all(f.image.shape == frames[0].image.shape for f in frames)


def test_a_mate_between_occludes_the_target(one):
    sc = mapgen.with_observers(one, 2, 1)
    w = World(sc, seed=0)
    o, t = w.state('observer'), w.state('target')
    assert (w.render_camera('observer').hit == HIT_TARGET).any()
    w.set_pose('observer_2', (o.x_m + t.x_m) / 2, (o.y_m + t.y_m) / 2, 0.0)
    frame = w.render_camera('observer')
    assert not (frame.hit == HIT_TARGET).any()
    bearing = np.arctan2(t.y_m - o.y_m, t.x_m - o.x_m) - o.yaw_rad
    col = int((np.pi - bearing) % (2 * np.pi) / (2 * np.pi) * frame.hit.size)
    assert frame.hit[col] == HIT_OBSTACLE
    assert frame.ranges_m[col] < np.hypot(t.x_m - o.x_m, t.y_m - o.y_m)


def test_team_of_one_renders_as_the_single_observer(one):
    a = World(one, seed=3).render_camera()
    b = World(mapgen.with_observers(one, 1, 0), seed=3).render_camera('observer')
    assert np.array_equal(a.image, b.image)
