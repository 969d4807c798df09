"""Target behaviours: waypoints follow the planner's schedule, random is bounded, evasive hides."""

import math

import numpy as np
import pytest
from sim_world.behaviours import make_behaviour
from sim_world.world import World
from tracker_planner import geometry
from tracker_planner.geometry import visible_mask
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import (EvasiveMotion, GoalsMotion, load_scenario, RandomMotion,
                                      TeleopMotion, WaypointMotion)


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


GOALS = GoalsMotion(destinations=((1.2, 8.0), (10.8, 8.0), (10.8, 1.0), (5.5, 4.6)),
                    speed=0.4, pause_s=1.0, change_of_mind_p=0.0, heading_noise=0.2, seed=3)


@pytest.fixture(scope='module')
def goals_runs(scen):
    return [_run(scen, GOALS, 70.0, seed=s) for s in (1, 1, 2)]


def test_goals_visits_destinations_along_free_shortest_paths(scen, goals_runs):
    from tracker_planner.strategies.geodesic import destination_fields
    world, log = goals_runs[0]
    dest = np.array(GOALS.destinations)
    near = np.hypot(*(log[:, None, 1:3] - dest[None]).transpose(2, 0, 1)) < 0.35
    visits = [j for j in range(len(dest)) if near[:, j].any()]
    assert len(visits) >= 2                         # reached several destinations in 70 s
    assert np.all(_clearance(scen, log[:, 1:3]) > scen.target.radius - 0.02)
    assert np.max(np.abs(log[:, 3])) <= 0.4 + 1e-9
    # each leg is close to the geodesic length: the distance driven between arrivals
    first = [int(np.argmax(near[:, j])) for j in visits]
    i0, i1 = sorted(first)[:2]
    driven = float(np.hypot(*np.diff(log[i0:i1 + 1, 1:3], axis=0).T).sum())
    j1 = visits[first.index(i1)]
    gg, (f,) = destination_fields(scen, [dest[j1]])
    geo_len = float(gg.lookup(f, log[i0:i0 + 1, 1:3])[0])
    # (the field overestimates by up to 8%; arrivals count within 0.35 m of each end)
    assert geo_len / 1.08 - 0.7 < driven < 1.35 * geo_len + 0.5
    # it pauses at a destination: some samples at rest near one
    assert np.any(near.any(axis=1) & (np.abs(log[:, 3]) < 1e-3))


def test_goals_is_seeded_and_changes_its_mind(scen, goals_runs):
    (_, a), (_, b), (_, c) = goals_runs
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    fickle = GoalsMotion(destinations=GOALS.destinations, speed=0.4, pause_s=1.0,
                         change_of_mind_p=0.5, seed=3)
    beh = make_behaviour(scen, fickle, seed=1)
    world = World(scen, seed=1)
    for _ in range(100):
        world.command('target', *beh.command(world.time_s, world.state('target'),
                                             world.state('observer')))
        world.step(0.1)
    assert len(beh.history) >= 3        # at 0.5 per second, several new destinations in 10 s
    assert all(a[1] != b[1] for a, b in zip(beh.history, beh.history[1:]))
