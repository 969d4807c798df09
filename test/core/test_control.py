"""The control law: limits, stale goals, reverse, keep-clear (numpy = numba), turret pointing."""

import math

import numpy as np
import pytest
from tracker_planner import geometry as geo
from tracker_planner.control import ControlConfig, DriveState, follow_goal, turret_rate
from tracker_planner.geometry import kernels
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, scenario_from_dict

CFG = ControlConfig(max_speed_mps=0.6, max_accel_mps2=0.8, max_turn_rate_radps=1.6,
                    radius_m=0.25)


def test_limits_hold_for_random_inputs():
    rng = np.random.default_rng(1)
    for _ in range(300):
        s = DriveState(*rng.uniform(-5, 5, 2), rng.uniform(-4, 4), rng.uniform(-0.6, 0.6))
        v, w = follow_goal(CFG, s, tuple(rng.uniform(-5, 5, 2)), 0.1, 0.1)
        assert abs(v) <= CFG.max_speed_mps + 1e-12
        assert abs(v - s.speed_mps) <= CFG.max_accel_mps2 * 0.1 + 1e-12
        assert abs(w) <= CFG.max_turn_rate_radps + 1e-12


@pytest.mark.parametrize('goal,age', [(None, 0.0), ((3.0, 0.0), 10.0), ((math.nan, 0.0), 0.0)])
def test_stale_or_missing_goal_brings_the_robot_to_rest(goal, age):
    s = DriveState(0.0, 0.0, 0.0, 0.5)
    speeds = []
    for _ in range(20):
        v, w = follow_goal(CFG, s, goal, age, 0.1)
        assert w == 0.0
        speeds.append(v)
        s = DriveState(0.0, 0.0, 0.0, v)
    assert speeds[0] == pytest.approx(0.5 - 0.08)
    assert speeds[-1] == 0.0


def test_goal_behind_is_reached_backwards_and_goal_ahead_forwards():
    s = DriveState(0.0, 0.0, 0.0, 0.0)
    assert follow_goal(CFG, s, (-2.0, 0.05), 0.0, 0.1)[0] < 0
    assert follow_goal(CFG, s, (2.0, 0.05), 0.0, 0.1)[0] > 0
    forward_only = ControlConfig(allow_reverse=False)
    v, w = follow_goal(forward_only, s, (-2.0, 0.05), 0.0, 0.1)
    assert v == 0.0 and abs(w) == forward_only.max_turn_rate_radps


def test_reaches_a_goal_in_the_open():
    x, y, th, v = 0.0, 0.0, math.pi / 2, 0.0
    for _ in range(200):
        v, w = follow_goal(CFG, DriveState(x, y, th, v), (2.0, 1.0), 0.0, 0.05)
        th += w * 0.05
        x += v * math.cos(th) * 0.05
        y += v * math.sin(th) * 0.05
    assert math.hypot(x - 2.0, y - 1.0) < 0.05


def test_keeps_clear_of_an_obstacle_between_it_and_the_goal():
    sc = scenario_from_dict({
        'name': 'c', 'workspace': [10.0, 10.0],
        'obstacles': [[[4.0, 0.0], [4.5, 0.0], [4.5, 10.0], [4.0, 10.0]]],
        'observer': {'start': [2.0, 5.0], 'radius': 0.25, 'max_speed': 0.6},
        'target': {'start': [8.0, 5.0], 'max_speed': 0.6, 'motion': {'type': 'random'}}})
    x, y, th, v = 2.0, 5.0, 0.0, 0.0
    obs = geo.obstacles(sc)
    for _ in range(300):
        v, w = follow_goal(CFG, DriveState(x, y, th, v), (8.0, 5.0), 0.0, 0.05, sc)
        th += w * 0.05
        x += v * math.cos(th) * 0.05
        y += v * math.sin(th) * 0.05
        clearance = geo.point_segment_distance(np.array([x, y]), obs.a, obs.b).min()
        assert clearance >= 0.25 - 1e-3
    assert x < 4.0 and abs(v) < 0.05          # stopped in front of the wall


def test_turret_points_a_cone_camera_and_ignores_an_omni_one():
    assert turret_rate(CFG, 0.0, (0.0, 0.0), (0.0, 1.0), 2 * math.pi) == 0.0
    assert turret_rate(CFG, 0.0, (0.0, 0.0), (0.0, 1.0), 1.0) > 0
    assert turret_rate(CFG, 0.0, (0.0, 0.0), (0.0, -1.0), 1.0) < 0
    assert turret_rate(CFG, 0.0, (0.0, 0.0), None, 1.0) == 0.0


def test_turret_rate_cancels_the_steering_rate():
    # On target already: the turret turns against the steering so the camera holds still.
    assert turret_rate(CFG, 0.0, (0.0, 0.0), (1.0, 0.0), 1.0, steer_rate_radps=0.5) == \
        pytest.approx(-0.5)
    assert turret_rate(CFG, 0.0, (0.0, 0.0), (1.0, 0.0), 2 * math.pi, steer_rate_radps=0.5) == 0
    big = turret_rate(CFG, 0.0, (0.0, 0.0), (0.0, 1.0), 1.0, steer_rate_radps=-50.0)
    assert big == pytest.approx(CFG.max_turret_rate_radps)


# ------------------------------------------------- numpy keep-clear == numba keep-clear

@pytest.mark.parametrize('name', ['default', 'fig2', 'fig3a'])
def test_commands_equal_with_the_numpy_and_the_numba_keep_clear(name, monkeypatch):
    """A controller commands with numpy until numba loads: the same commands."""
    if kernels.require('geometry') is None:
        pytest.skip(f'numba kernels off: {kernels.missing_reason("geometry")}')
    sc = load_scenario(resolve_scenario(name))
    cfg = ControlConfig.for_scenario(sc)
    rng = np.random.default_rng(7)
    w, h = sc.workspace.width, sc.workspace.height
    cases = []
    obs = geo.obstacles(sc)
    for i in range(400):
        if i % 2 and len(obs.a):  # next to an obstacle edge (blocked and in-band cases)
            j = rng.integers(len(obs.a))
            p = obs.a[j] + rng.uniform() * (obs.b[j] - obs.a[j]) + rng.normal(0, 0.3, 2)
        else:
            p = rng.uniform([0, 0], [w, h])
        state = DriveState(float(p[0]), float(p[1]), rng.uniform(-math.pi, math.pi),
                           rng.uniform(-cfg.max_speed_mps, cfg.max_speed_mps))
        cases.append((state, tuple(p + rng.normal(0, 1.5, 2))))

    def run():
        return [follow_goal(cfg, s, g, 0.1, 0.1, sc) for s, g in cases]
    with_numba = run()
    with kernels.twins_only('geometry'):
        assert kernels.get('geometry') is None
        with_numpy = run()
    assert with_numpy == with_numba  # bit for bit
    open_room = [follow_goal(cfg, s, g, 0.1, 0.1) for s, g in cases]
    assert sum(a != b for a, b in zip(open_room, with_numpy)) >= 10  # keep-clear acted
