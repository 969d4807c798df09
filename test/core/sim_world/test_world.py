"""Physics and odometry of sim_world.world: no penetration, limits, determinism, drift."""

import math

import numpy as np
import pytest
from sim_world.driver import CommandSource, DriveLimiter, DriveLimits, Driver
from sim_world.world import World, WorldConfig
from tracker_planner import geometry
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, scenario_from_dict

QUIET = WorldConfig(odom_dist_noise_per_sqrt_m=0.0, odom_yaw_noise_per_sqrt_m=0.0)


@pytest.fixture(scope='module')
def default_scenario():
    return load_scenario(resolve_scenario('default'))


def open_room(max_accel=0.5, max_turn_rate=1.0, max_speed=0.6):
    """Return a 40 m x 40 m room without obstacles, robots far apart."""
    robot = {'radius': 0.25, 'max_speed': max_speed, 'max_accel': max_accel,
             'max_turn_rate': max_turn_rate}
    return scenario_from_dict({
        'name': 'open', 'workspace': [40.0, 40.0],
        'observer': dict(robot, start=[5.0, 20.0]),
        'target': dict(robot, start=[35.0, 35.0], motion={'type': 'teleop'}),
    })


def _clearance(world, robot):
    s = world.state(robot)
    p = np.array([[s.x_m, s.y_m]])
    d = geometry.clearance(world.scenario, p)[0]
    inside = geometry.inside_obstacle(world.scenario, p)[0]
    return -d if inside else d


def test_no_penetration_under_random_pushing(default_scenario):
    world = World(default_scenario, seed=3)
    rng = np.random.default_rng(11)
    radius = default_scenario.observer.radius
    worst_wall, worst_pair = np.inf, np.inf
    for k in range(600):
        if k % 10 == 0:
            for robot in ('observer', 'target'):
                world.command(robot, rng.uniform(0.3, 5.0), rng.uniform(-3, 3))
        world.step(0.1)
        for robot in ('observer', 'target'):
            worst_wall = min(worst_wall, _clearance(world, robot))
        a, b = world.state('observer'), world.state('target')
        worst_pair = min(worst_pair, math.hypot(a.x_m - b.x_m, a.y_m - b.y_m))
    assert worst_wall >= radius - 0.01
    assert worst_pair >= 2 * radius - 0.01


def test_head_on_robots_do_not_overlap(default_scenario):
    world = World(default_scenario)
    world.command('observer', 0.6, 0.0)
    world.command('target', -0.6, 0.0)
    for _ in range(60):
        world.step(0.1)
    a, b = world.state('observer'), world.state('target')
    assert b.x_m - a.x_m >= 0.5 - 0.01
    assert b.x_m - a.x_m < 0.6  # they did meet


def test_speed_accel_and_steer_limits_hold():
    scen = open_room(max_accel=0.5, max_turn_rate=1.0, max_speed=0.6)
    world = World(scen, config=QUIET)
    world.command('observer', 10.0, 10.0)
    prev = 0.0
    speeds = []
    for _ in range(300):
        world.step(0.01)
        s = world.state('observer')
        assert s.speed_mps - prev <= 0.5 * 0.01 + 1e-9
        assert abs(s.steer_rate_radps) <= 1.0 + 1e-12
        assert math.hypot(s.vx_mps, s.vy_mps) <= 0.6 + 1e-6
        prev = s.speed_mps
        speeds.append(s.speed_mps)
    assert speeds[-1] == pytest.approx(0.6)
    assert speeds[50] == pytest.approx(0.5 * 0.51, abs=1e-6)  # still accelerating
    # Braking uses the separate (harder) limit, stops at zero, then reverses at max_accel.
    decel = world.max_decel('observer')
    assert decel == pytest.approx(WorldConfig().default_max_decel_mps2) and decel > 0.5
    world.command('observer', -10.0, 0.0)
    trace = [world.state('observer').speed_mps]
    for _ in range(60):
        world.step(0.01)
        trace.append(world.state('observer').speed_mps)
    for before, after in zip(trace, trace[1:]):
        if before > 0:
            assert before - after <= decel * 0.01 + 1e-9 and after >= 0.0
        else:
            assert before - after <= 0.5 * 0.01 + 1e-9
    stop = next(k for k, v in enumerate(trace) if v == 0.0)
    assert stop == math.ceil(0.6 / (decel * 0.01) - 1e-9)  # braked at the braking limit
    assert trace[-1] < -0.1                                 # then reversed


def test_turn_rate_gives_expected_heading():
    world = World(open_room(max_turn_rate=1.0), config=QUIET)
    world.command('observer', 0.3, 0.5)
    world.step(2.0)
    assert world.state('observer').yaw_rad == pytest.approx(1.0, abs=1e-9)


def test_same_seed_same_trajectory_and_seed_matters(default_scenario):
    def run(seed):
        world = World(default_scenario, seed=seed)
        rng = np.random.default_rng(5)
        out = []
        for k in range(200):
            if k % 7 == 0:
                world.command('observer', rng.uniform(-1, 1), rng.uniform(-2, 2))
                world.command('target', rng.uniform(-1, 1), rng.uniform(-2, 2))
            world.step(0.05)
            s = world.state('observer')
            o, _ = world.odometry('target')
            out.append((s.x_m, s.y_m, s.yaw_rad, o.x_m, o.y_m, o.yaw_rad))
        return np.array(out)
    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[:, :3], c[:, :3])  # physics does not depend on seed
    assert not np.array_equal(a[:, 3:], c[:, 3:])       # odometry noise does


def test_noise_free_odometry_equals_ground_truth():
    world = World(open_room(), config=QUIET)
    world.command('observer', 0.5, 0.3)
    for _ in range(50):
        world.step(0.1)
    s = world.state('observer')
    pose, twist = world.odometry('observer')
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((s.x_m, s.y_m, s.yaw_rad),
                                                               abs=1e-9)
    assert twist.v_mps == pytest.approx(0.5)
    assert twist.omega_radps == pytest.approx(0.3)


def test_odometry_drift_statistics_match_settings():
    sigma_d, sigma_yaw, scale, drift = 0.05, 0.02, 0.03, 0.01
    cfg = WorldConfig(odom_dist_noise_per_sqrt_m=sigma_d, odom_yaw_noise_per_sqrt_m=sigma_yaw,
                      odom_dist_scale_error=scale, odom_yaw_drift_radps=drift)
    scen = open_room(max_accel=100.0)
    along, yaw = [], []
    duration = 4.0
    for seed in range(200):
        world = World(scen, config=cfg, seed=seed)
        world.command('observer', 0.5, 0.0)
        world.step(duration)
        s = world.state('observer')
        pose, _ = world.odometry('observer')
        along.append(pose.x_m - s.x_m)
        yaw.append(pose.yaw_rad - s.yaw_rad)
    dist = 0.5 * duration - 0.5 * 0.5 / 100.0 / 2  # a tiny accel phase
    along, yaw = np.array(along), np.array(yaw)
    assert np.mean(yaw) == pytest.approx(drift * duration, abs=3 * sigma_yaw * 2 ** 0.5 / 14)
    assert np.std(yaw) == pytest.approx(sigma_yaw * dist ** 0.5, rel=0.15)
    assert np.mean(along) == pytest.approx(scale * dist, abs=4 * sigma_d * 2 ** 0.5 / 14)
    # The along-track error also picks up the yaw error's cross-track coupling only in y.
    assert np.std(along) == pytest.approx(sigma_d * dist ** 0.5, rel=0.15)


def test_step_non_positive_is_a_no_op_and_bad_commands_are_safe(default_scenario):
    world = World(default_scenario)
    world.command('observer', float('nan'), float('inf'))
    world.step(0.0)
    world.step(-1.0)
    assert world.time_s == 0.0
    world.step(0.5)
    s = world.state('observer')
    assert s.speed_mps == 0.0 and s.steer_rate_radps == 0.0
    assert world.time_s == pytest.approx(0.5)


def test_turret_turns_independently_of_the_steering():
    world = World(open_room(max_turn_rate=1.0), config=QUIET)
    world.command('observer', 0.5, 0.0, turret_rate_radps=0.5)
    world.step(2.0)
    s = world.state('observer')
    assert s.steer_rad == pytest.approx(0.0)
    assert s.yaw_rad == pytest.approx(1.0)               # base_link / turret yaw
    assert s.y_m == pytest.approx(20.0)                   # still translating along +x
    pose, twist = world.odometry('observer')
    assert pose.yaw_rad == pytest.approx(1.0)
    assert twist.omega_radps == pytest.approx(0.5)


def test_braking_limit_is_never_below_the_acceleration_limit():
    world = World(open_room(max_accel=100.0), config=QUIET)
    assert world.max_decel('observer') == 100.0
    world = World(open_room(max_accel=0.5), config=WorldConfig(default_max_decel_mps2=2.0))
    assert world.max_decel('target') == 2.0


def test_driver_ramps_commanded_slowdowns_at_max_accel():
    lim = DriveLimiter(DriveLimits(0.6, max_accel_mps2=0.8, max_steer_rate_radps=1.0))
    t, out = 0.0, []
    for _ in range(30):
        out.append(lim.update(t, (0.6, 0.0))[0])
        t += 0.05
    assert out[-1] == pytest.approx(0.6)
    for _ in range(10):
        out.append(lim.update(t, (0.0, 0.0))[0])  # a live controller asking for a stop
        t += 0.05
    steps = [a - b for a, b in zip(out[29:], out[30:])]
    assert max(steps) == pytest.approx(0.8 * 0.05) and out[-1] > 0.0


def _watchdog_stop_after_last_command(limits, timeout_s=0.2):
    """
    Drive a World at top speed through a Driver (one source), then go silent.

    Sim time in 10 ms ticks: the controller commands 0.6 m/s at 10 Hz until 3 s,
    the driver updates at 20 Hz (its default period). Return (seconds from the
    last command until the robot's drive speed is 0, speed at the last command).
    """
    world = World(open_room(max_accel=0.8, max_speed=0.6), config=QUIET)
    driver = Driver(limits, [CommandSource('controller', 'cmd_vel', 0, timeout_s)])
    last_cmd_s, speed_at_last = None, None
    for k in range(600):
        t = k * 0.01
        if k < 300 and k % 10 == 0:
            driver.offer('controller', t, 0.6, 0.0)
            last_cmd_s, speed_at_last = t, world.state('observer').speed_mps
        if k % 5 == 0:
            world.command('observer', *driver.update(t)[:2])
        if k > 300 and world.state('observer').speed_mps == 0.0:
            return t - last_cmd_s, speed_at_last
        world.step(0.01)
    return math.inf, speed_at_last


def test_watchdog_stops_a_robot_at_top_speed_within_half_a_second():
    delay, speed = _watchdog_stop_after_last_command(DriveLimits(0.6, 0.8, 1.0))
    print(f'\nwatchdog stop (core, default limits): {delay:.3f} s after the last command '
          f'at {speed:.3f} m/s')
    assert speed == pytest.approx(0.6)
    assert delay <= 0.5
    # the same controller loss with the old design (0.5 s, braking at max_accel) is too slow
    delay_old, _ = _watchdog_stop_after_last_command(
        DriveLimits(0.6, 0.8, 1.0, watchdog_decel_mps2=0.8), timeout_s=0.5)
    assert delay_old > 1.0
