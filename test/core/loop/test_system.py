"""The in-process system: the nodes' schedule, determinism, settings read from config/."""

from dataclasses import replace

import numpy as np
import pytest
from tracker_planner.evaluation import run_trial, trial_scenario, TrialSpec
from tracker_planner.loop.settings import LoopSettings, node_parameters
from tracker_planner.loop.system import make_system, Timer
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import (EvasiveMotion, GoalsMotion, load_scenario, RandomMotion,
                                      WaypointMotion)


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(resolve_scenario('default'))


@pytest.fixture(scope='module')
def run(scenario):
    system = make_system(scenario, 'chase', 4)
    record = system.run(6.0)
    return system, record


def test_timer_fires_at_multiples_of_its_period_and_skips_missed_calls():
    timer = Timer(0.025)
    fired = [round(t, 2) for t in np.arange(0.0, 0.3, 0.02) if timer.due(t)]
    # A 40 Hz timer on a clock in 20 ms steps: 4 calls in 5 ticks, never two in one.
    assert fired == [0.04, 0.06, 0.08, 0.1, 0.14, 0.16, 0.18, 0.2, 0.24, 0.26, 0.28]
    late = Timer(0.1)
    assert late.due(0.35) and not late.due(0.39) and late.due(0.4)


def test_settings_are_the_trial_s_node_parameters():
    s = LoopSettings.from_config()
    # config/trial.yaml slows sim_node's odometry and clock down for trials.
    assert s.sim['odom_period_s'] == pytest.approx(0.04)
    assert s.sim['tick_period_s'] == pytest.approx(0.02)
    assert s.planner['planning_period_s'] == node_parameters('planner_node')[
        'planning_period_s']
    assert 'scenario' not in s.planner and 'seed' not in s.sim


def test_the_system_runs_on_the_nodes_schedule(run):
    system, record = run
    # Camera at 10 Hz (one decision per image at most), ground truth at 25 Hz (t = 0 too).
    assert len(record.detected) == 60
    assert len(record.t_s) == 151 and record.t_s[-1] == pytest.approx(6.0)
    assert 50 <= len(record.decision_times_s) <= 61
    # Poses at 40 Hz on a 50 Hz clock: 4 in 5 ticks.
    assert len(record.poses) == 240
    assert not {k for k in record.problems if 'no /observer/pose yet' not in k}


def test_same_seed_same_trial_and_the_seed_matters(scenario, run):
    _, record = run
    again = make_system(scenario, 'chase', 4).run(6.0)
    assert again.observer_xy == record.observer_xy and again.target_xy == record.target_xy
    other = make_system(scenario, 'chase', 5).run(6.0)
    assert other.target_xy != record.target_xy


def test_the_localizer_and_tracker_follow_the_truth(run):
    _, record = run
    t = np.array(record.t_s)
    truth = np.array(record.observer_xy)
    poses = np.array(record.poses)
    err = np.hypot(poses[:, 1] - np.interp(poses[:, 0], t, truth[:, 0]),
                   poses[:, 2] - np.interp(poses[:, 0], t, truth[:, 1]))
    assert np.sqrt(np.mean(err ** 2)) < 0.1
    target = np.array(record.target_xy)
    est = np.array(record.estimates)
    err = np.hypot(est[:, 1] - np.interp(est[:, 0], t, target[:, 0]),
                   est[:, 2] - np.interp(est[:, 0], t, target[:, 1]))
    assert np.sqrt(np.mean(err ** 2)) < 0.2


def test_a_scenario_s_own_motion_is_kept_when_the_behaviour_matches(scenario):
    route = WaypointMotion(speed=0.3, points=((3.5, 1.2), (5.5, 1.2)), loop=False)
    sc = replace(scenario, target=replace(scenario.target, motion=route))
    kept = trial_scenario(TrialSpec('chase', 'waypoints', sc, 0)).target.motion
    assert kept.points == route.points and kept.speed == 0.3 and kept.loop
    ev = replace(scenario, target=replace(scenario.target, motion=EvasiveMotion(speed=0.2)))
    assert trial_scenario(TrialSpec('chase', 'evasive', ev, 0)).target.motion.speed == 0.2
    rnd = trial_scenario(TrialSpec('chase', 'random', scenario, 9)).target.motion
    assert (rnd.seed, rnd.turn_period) == (7, 3.0)  # the file's random motion
    swapped = trial_scenario(TrialSpec('chase', 'evasive', scenario, 9)).target.motion
    assert isinstance(swapped, EvasiveMotion)


def test_goals_behaviour_and_the_target_speed_ratio(scenario):
    ratio = trial_scenario(TrialSpec('chase', 'random', scenario, 0, target_speed_ratio=1.3))
    assert ratio.target.max_speed == pytest.approx(1.3 * scenario.observer.max_speed)
    assert ratio.target.motion.speed <= ratio.target.max_speed
    mps = trial_scenario(TrialSpec('chase', 'evasive', scenario, 0, target_speed_mps=0.2))
    assert mps.target.max_speed == 0.2
    goals = trial_scenario(TrialSpec('chase', 'goals', scenario, 0, target_speed_ratio=1.3))
    motion = goals.target.motion
    assert isinstance(motion, GoalsMotion) and len(motion.destinations) == 5
    assert motion.speed == pytest.approx(1.3 * scenario.observer.max_speed)
    # the map's destinations: seeded by the map, the same for every trial seed ...
    again = trial_scenario(TrialSpec('chase', 'goals', scenario, 7)).target.motion
    assert again.destinations == motion.destinations
    # ... and known to the observer when the behaviour under test is another one
    swapped = trial_scenario(TrialSpec('chase', 'random', goals, 3))
    assert isinstance(swapped.target.motion, RandomMotion)
    assert swapped.destinations == motion.destinations


@pytest.mark.parametrize('perception', ['ideal', 'camera'])
def test_evaluate_trials_in_both_modes_are_deterministic(scenario, perception):
    spec = TrialSpec('chase', 'waypoints', scenario, 2, duration_s=4.0, perception=perception)
    a, b = run_trial(spec), run_trial(spec)
    assert a.visible_fraction == b.visible_fraction and a.perception == perception
    assert 0.0 <= a.visible_fraction <= 1.0 and a.mean_distance_m > 0


def test_the_controller_s_stop_lock_brakes_the_in_process_driver(scenario):
    """No node dies in process, but a lost input engages the same lock, braking at 4 m/s^2."""
    system = make_system(scenario, 'chase', 4)
    system.run(3.0)
    driver = system.drivers['observer'].driver
    assert [k.name for k in driver.mux.locks] == ['controller_stop']
    # drive it at speed (a far goal refreshed), then lose the planner
    for _ in range(500):
        if system.world.state('observer').speed_mps >= 0.3:
            break
        system.driving.on_goal((9.0, 5.0), system.now_s)
        system.run(0.02)   # run() advances by its argument
    v0 = system.world.state('observer').speed_mps
    assert v0 >= 0.3
    system.input_alive('planner', False)
    t_lost = system.world.time_s
    assert driver.mux.engaged('controller_stop', system.now_s)
    while system.world.state('observer').speed_mps > 0.0:
        assert system.world.time_s < t_lost + 1.0
        system.run(0.02)
    # the watchdog deceleration (not the 0.8 m/s^2 ramp), plus a driver and a tick period
    assert system.world.time_s - t_lost <= v0 / 4.0 + 0.05 + 0.04
    system.input_alive('planner', True)
    assert not driver.mux.engaged('controller_stop', system.now_s)
