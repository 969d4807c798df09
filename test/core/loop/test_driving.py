"""The driving step: ramp continuation, stale goal and pose, turret for cone sensors."""

from dataclasses import replace
import math

import pytest
from tracker_planner.control import ControlConfig
from tracker_planner.loop.driving import DrivingConfig, DrivingStep, HEAL_MARGIN_S
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario
from tracker_planner.state import ObserverState, TargetBelief


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(resolve_scenario('default'))


def _step(scenario, **kw):
    cfg = DrivingConfig(ControlConfig.for_scenario(scenario), control_period_s=0.1,
                        pose_timeout_s=1.0, estimate_timeout_s=1.0)
    return DrivingStep(replace(cfg, **kw), scenario)


def test_the_ramp_continues_from_the_last_command_through_goal_events(scenario):
    step = _step(scenario)
    step.on_odometry(0.05, 0.0)  # the measured speed lags far behind
    speeds = []
    t = 10.0
    for _ in range(20):
        t += 0.1
        step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, t), t)
        speeds.append(step.tick(t).speed_mps)
        t += 0.005
        step.on_goal((5.5, 1.2), t)  # a goal event 5 ms after each tick
        speeds.append(step.tick(t).speed_mps)
    assert max(speeds) == pytest.approx(scenario.observer.max_speed)
    assert all(b - a <= 0.8 * 0.1 + 1e-9 for a, b in zip(speeds, speeds[1:]))


def test_after_a_pause_the_ramp_starts_from_the_measured_speed(scenario):
    step = _step(scenario)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 0.0), 0.0)
    step.on_goal((5.5, 1.2), 0.0)
    step.tick(0.0)
    step.on_odometry(0.3, 0.0)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 5.0), 5.0)
    step.on_goal((5.5, 1.2), 5.0)
    assert step.tick(5.0).speed_mps == pytest.approx(0.3 + 0.8 * 0.1)


@pytest.mark.parametrize('goal_age_s,pose_age_s', [(2.0, 0.0), (0.0, 1.5)])
def test_a_stale_goal_or_pose_brings_the_robot_to_rest(scenario, goal_age_s, pose_age_s):
    step = _step(scenario)
    step.on_odometry(0.6, 0.0)
    step.last_cmd, step.last_cmd_s = (0.6, 0.0), 9.9
    step.on_goal((8.0, 1.2), 10.0 - goal_age_s)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.6, 10.0 - pose_age_s), 10.0 - pose_age_s)
    speeds = [step.tick(10.0 + 0.1 * k) for k in range(12)]
    assert speeds[0].speed_mps == pytest.approx(0.6 - 0.08)
    assert speeds[-1].speed_mps == 0.0 and all(c.steer_rate_radps == 0.0 for c in speeds)


def test_omni_sensor_has_no_turret_and_a_cone_turns_toward_the_estimate(scenario):
    assert _step(scenario).tick(0.0).turret_rate_radps is None
    cone = replace(scenario, sensor=replace(scenario.sensor, fov=math.pi / 2))
    step = DrivingStep(DrivingConfig(ControlConfig.for_scenario(cone)), cone)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 0.0), 0.0)
    assert step.tick(0.0).turret_rate_radps == 0.0          # no estimate yet
    step.on_estimate(TargetBelief((1.5, 3.2), stamp_s=0.0))  # straight to the left
    rate = step.tick(0.05).turret_rate_radps
    assert rate == pytest.approx(step.config.control.max_turret_rate_radps)
    assert step.tick(2.0).turret_rate_radps == 0.0          # estimate and pose stale


def test_config_from_controller_parameters(scenario):
    params = {'control_period_s': 0.05, 'max_speed_mps': 0.0, 'max_accel_mps2': 0.5,
              'max_turn_rate_radps': 0.0, 'stale_after_s': 1.0, 'clearance_m': 0.05,
              'heading_gain': 2.0, 'allow_reverse': False, 'pose_timeout_s': 0.7,
              'turret_gain': 1.0, 'max_turret_rate_radps': 2.0, 'estimate_timeout_s': 0.9}
    cfg = DrivingConfig.from_params(scenario, params)
    assert (cfg.control_period_s, cfg.pose_timeout_s, cfg.estimate_timeout_s) == \
        (0.05, 0.7, 0.9)
    c = cfg.control
    assert c.max_speed_mps == scenario.observer.max_speed and c.max_accel_mps2 == 0.5
    assert (c.stale_after_s, c.clearance_m, c.heading_gain, c.allow_reverse) == \
        (1.0, 0.05, 2.0, False)


def _driving(step, t):
    step.on_odometry(0.6, 0.0)
    step.last_cmd, step.last_cmd_s = (0.6, 0.0), t - 0.1
    step.on_goal((8.0, 1.2), t)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.6, t), t)
    assert step.tick(t).speed_mps == pytest.approx(0.6)


@pytest.mark.parametrize('name', ['planner', 'localizer'])
def test_a_lost_planner_or_localizer_drops_its_data_and_engages_the_stop_lock(scenario, name):
    step = _step(scenario)
    _driving(step, 10.0)
    assert not step.stop_lock and step.lost_inputs() == ()
    assert step.on_input_alive(name, False, 10.05)
    assert not step.on_input_alive(name, False, 10.06)   # no change
    assert step.stop_lock and step.lost_inputs() == (name,)
    # the goal (or pose) is gone: never followed past the lease, the robot comes to rest
    # (the driver's lock brakes harder; this ramp is what a lock-less driver gets)
    cmds = [step.tick(10.1 + 0.1 * k) for k in range(10)]
    assert cmds[0].speed_mps < 0.6 and cmds[-1].speed_mps == 0.0
    assert all(c.steer_rate_radps == 0.0 for c in cmds)
    # data of the dead publisher delivered late (stamped before the loss) is not taken
    step.on_goal((8.0, 1.2), 11.2, stamp_s=10.0)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 10.0), 11.2)
    assert step.tick(11.2).speed_mps == 0.0 and step.stop_lock
    # alive again (a restart): the lock is released, new data is followed
    assert step.on_input_alive(name, True, 12.0)
    assert not step.stop_lock
    step.on_goal((8.0, 1.2), 12.0)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 12.0), 12.0)
    assert step.tick(12.0).speed_mps > 0.0


def test_a_lost_tracker_holds_the_turret_without_the_stop_lock(scenario):
    cone = replace(scenario, sensor=replace(scenario.sensor, fov=math.pi / 2))
    step = DrivingStep(DrivingConfig(ControlConfig.for_scenario(cone)), cone)
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 0.0), 0.0)
    step.on_estimate(TargetBelief((1.5, 3.2), stamp_s=0.0))
    assert step.tick(0.05).turret_rate_radps != 0.0
    step.on_input_alive('tracker', False, 0.06)
    assert not step.stop_lock and step.lost_inputs() == ('tracker',)
    assert step.tick(0.1).turret_rate_radps == 0.0   # its estimate is dropped at once
    with pytest.raises(ValueError, match='camera'):
        step.on_input_alive('camera', False, 0.1)


@pytest.mark.parametrize('name', ['planner', 'localizer'])
def test_a_message_stamped_after_the_loss_makes_the_input_alive_again(scenario, name):
    """A lease missed under load (the publisher lives): its next message heals it."""
    step = _step(scenario)
    _driving(step, 10.0)
    step.on_input_alive(name, False, 10.05)
    for stamp in (10.1, 10.3):   # within the margin: maybe the dead one's; then healed
        if name == 'planner':
            step.on_goal((8.0, 1.2), stamp, stamp_s=stamp)
            step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, stamp), stamp)
        else:
            step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, stamp), stamp)
            step.on_goal((8.0, 1.2), stamp)
        assert step.stop_lock == (stamp < 10.05 + HEAL_MARGIN_S)
    assert step.lost_inputs() == ()
    assert step.tick(10.3).speed_mps > 0.0


def test_a_loss_counts_from_the_latest_stamp_taken_when_the_clocks_differ(scenario):
    """The planner's clock ahead of this loop's: its late goals do not heal the loss."""
    step = _step(scenario)
    _driving(step, 10.0)
    step.on_goal((8.0, 1.2), 10.0, stamp_s=10.4)   # stamped on a clock 0.4 s ahead
    step.on_input_alive('planner', False, 10.05)
    step.on_goal((8.0, 1.2), 10.1, stamp_s=10.5)   # the dead planner's, delivered late
    assert step.stop_lock and step.tick(10.1).speed_mps < 0.6
    step.on_goal((8.0, 1.2), 10.5, stamp_s=10.4 + HEAL_MARGIN_S + 0.1)   # a live one's
    assert not step.stop_lock
