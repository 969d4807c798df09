"""Target behaviours: waypoints follow the planner's schedule, random is bounded, evasive hides."""

import math

import numpy as np
import pytest
from sim_world.behaviours import make_behaviour
from sim_world.world import World
from tracker_planner import geometry
from tracker_planner.geometry import visible_mask
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import (EvasiveMotion, load_scenario, RandomMotion, TeleopMotion,
                                      WaypointMotion)


@pytest.fixture(scope='module')
def scen():
    return load_scenario(resolve_scenario('default'))


def _run(scen, motion, duration_s, seed=0, observer_cmd=(0.0, 0.0)):
    world = World(scen, seed=seed)
    beh = make_behaviour(scen, motion, seed=seed)
    log = []
    for _ in range(int(round(duration_s / 0.1))):
        cmd = beh.command(world.time_s, world.state('target'), world.state('observer'))
        world.command('target', *cmd)
        world.command('observer', *observer_cmd)
        world.step(0.1)
        s = world.state('target')
        log.append((world.time_s, s.x_m, s.y_m, s.speed_mps))
    return world, np.array(log)


def _clearance(scen, xy):
    return geometry.clearance(scen, xy)


def test_waypoints_follow_the_offline_schedule(scen):
    motion = WaypointMotion(speed=0.3, points=((3.5, 1.2), (5.5, 1.2), (5.5, 4.6), (8.0, 4.6),
                                               (8.0, 7.5), (1.2, 8.2)))
    _, log = _run(scen, motion, 70.0)
    ref = np.array([motion.position_at_time(t) for t in log[:, 0]])
    err = np.hypot(*(log[:, 1:3] - ref).T)
    assert np.mean(err) < 0.02
    assert np.max(err) < 0.1            # corners are cut within the turn-rate limit
    assert err[-1] < 0.02               # held at the end of the polyline
    # at the planner's stage times the positions match target_stage_positions-style lookups
    k = np.arange(10, 100, 10)
    np.testing.assert_allclose(log[k - 1, 1:3], ref[k - 1], atol=0.2)


def test_random_is_bounded_seeded_and_avoids_obstacles(scen):
    motion = RandomMotion(seed=7, speed=0.35, turn_period=2.0, max_turn=1.5)
    _, a = _run(scen, motion, 60.0, seed=1)
    _, b = _run(scen, motion, 60.0, seed=1)
    _, c = _run(scen, motion, 60.0, seed=2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.max(np.abs(a[:, 3])) <= 0.35 + 1e-9
    assert np.min(_clearance(scen, a[:, 1:3])) > scen.target.radius + 0.02
    travelled = np.sum(np.hypot(*np.diff(a[:, 1:3], axis=0).T))
    assert travelled > 0.5 * 0.35 * 60.0  # it keeps moving


def test_evasive_hides_from_a_static_observer(scen):
    world, log = _run(scen, EvasiveMotion(speed=0.4), 40.0)
    obs = world.state('observer')
    start_seen = visible_mask(scen, (obs.x_m, obs.y_m), np.array([[3.5, 1.2]]),
                              scen.sensor.min_range, scen.sensor.max_range)[0]
    assert start_seen
    seen = visible_mask(scen, (obs.x_m, obs.y_m), log[:, 1:3], scen.sensor.min_range,
                        scen.sensor.max_range)
    assert not seen[-1]
    assert not np.any(seen[-50:])     # and it stays hidden
    assert np.min(_clearance(scen, log[:, 1:3])) > scen.target.radius


def test_evasive_runs_from_a_moving_observer_without_collisions(scen):
    _, log = _run(scen, EvasiveMotion(), 40.0, observer_cmd=(0.3, 0.1))
    assert np.min(_clearance(scen, log[:, 1:3])) > scen.target.radius - 0.01
    assert np.all(np.abs(log[:, 3]) <= scen.target.max_speed + 1e-9)


def test_teleop_has_no_behaviour(scen):
    with pytest.raises(ValueError):
        make_behaviour(scen, TeleopMotion())


def test_default_motion_comes_from_the_scenario(scen):
    beh = make_behaviour(scen)
    world = World(scen)
    speed, rate = beh.command(0.0, world.state('target'), world.state('observer'))
    assert math.isfinite(speed) and math.isfinite(rate)
