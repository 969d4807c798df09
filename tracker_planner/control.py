"""
The control module of the paper's system (Sec. 4.2): follow planner goals with a synchro drive.

``follow_goal`` turns a goal point into the Nomad 200 command (speed along the
steering direction, steering rate) with speed, acceleration and turn-rate limits:

- a goal more than 90 deg (plus hysteresis) behind the steering direction is
  reached driving backwards (the synchro drive allows reverse at the same bound);
- the steering turns toward the goal at ``heading_gain * error``, clipped to
  ``max_turn_rate_radps``; the speed is ``min(max_speed, sqrt(2 a d), d / arrive_s)``
  scaled by ``cos(error)`` (no sideways drift while turning), and changes by at
  most ``max_accel_mps2 * dt_s`` per call;
- keep-clear: the straight move the command would make in ``lookahead_s`` is
  checked against obstacles grown by ``radius_m + clearance_m``; the speed is cut
  to the largest free fraction (zero when even a short step is blocked);
- a goal older than ``stale_after_s`` (or none) brings the robot to rest at the
  acceleration limit and holds it still.

``turret_rate`` points a cone camera at the target estimate (not needed for an
omnidirectional sensor, where it returns 0).

The keep-clear check uses ``geometry.segments_free``, whose numba kernel loads on
first use (~1.4 s of CPU). A controller that must command soon after (re)starting
calls ``geometry.kernels.defer()`` and ``geometry.kernels.load_in_background(
('geometry',))``: the numpy twin (the same decisions, so the same commands) runs
until the kernel is in.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.pose import wrap_angle
from tracker_planner.scenario import Scenario
from tracker_planner.settings import setting


@dataclass(frozen=True)
class ControlConfig:
    """Limits and gains of the goal follower (SI units)."""

    max_speed_mps: float = setting(0.6, 'Speed limit (m/s).')
    max_accel_mps2: float = setting(0.8, 'Acceleration limit (m/s^2).')
    max_turn_rate_radps: float = setting(1.6, 'Steering rate limit (rad/s).')
    heading_gain: float = setting(3.0, 'Steering rate per rad of heading error (1/s).')
    goal_tolerance_m: float = setting(0.03, 'A goal this close (m) is reached: stop.')
    arrive_s: float = setting(0.5, 'Slow down to reach the goal in about this time (s).')
    stale_after_s: float = setting(1.5, 'Hold still when the last goal is older than this (s).')
    radius_m: float = setting(0.25, 'Robot radius (m) for the keep-clear check.')
    clearance_m: float = setting(0.02, 'Clearance to obstacles beyond the robot radius (m).')
    lookahead_s: float = setting(
        0.4, 'The keep-clear check tests the straight move of this long (s).')
    turret_gain: float = setting(
        3.0, 'Turret rate per rad of camera bearing error (1/s); cone sensors only.')
    max_turret_rate_radps: float = setting(3.0, 'Turret rate limit (rad/s); cone sensors only.')
    allow_reverse: bool = setting(True, 'Reach goals behind by driving backwards.')
    reverse_hysteresis_rad: float = setting(
        0.2, 'Heading error beyond a right angle (rad) before the drive direction flips.')

    @classmethod
    def for_scenario(cls, scenario: Scenario, **overrides) -> 'ControlConfig':
        """Return a config with the scenario observer's limits (inf limits keep defaults)."""
        o = scenario.observer
        kw = {'max_speed_mps': o.max_speed, 'radius_m': o.radius,
              'arrive_s': scenario.stage_period}
        if math.isfinite(o.max_accel):
            kw['max_accel_mps2'] = o.max_accel
        if math.isfinite(o.max_turn_rate):
            kw['max_turn_rate_radps'] = o.max_turn_rate
        kw.update(overrides)
        return cls(**kw)


@dataclass(frozen=True)
class DriveState:
    """What the controller knows of the robot: position, steering direction, speed."""

    x_m: float
    y_m: float
    steer_rad: float
    speed_mps: float = 0.0


def _ramp(current: float, desired: float, max_step: float) -> float:
    return current + min(max(desired - current, -max_step), max_step)


def follow_goal(cfg: ControlConfig, state: DriveState, goal: Optional[tuple[float, float]],
                goal_age_s: float, dt_s: float,
                scenario: Optional[Scenario] = None) -> tuple[float, float]:
    """
    Return (speed_mps, steer_rate_radps) toward ``goal`` (see module docstring).

    Guarantees: |speed| <= max_speed, |speed - state.speed| <= max_accel * dt,
    |steer_rate| <= max_turn_rate; speed ramps to 0 for a missing or stale goal;
    with ``scenario`` given, the commanded move over ``lookahead_s`` is collision-free
    for the grown robot whenever the current position is (else the speed ramps down).
    """
    step = cfg.max_accel_mps2 * max(dt_s, 0.0)
    if goal is None or not goal_age_s <= cfg.stale_after_s or not all(
            math.isfinite(v) for v in goal):
        return _ramp(state.speed_mps, 0.0, step), 0.0
    dx, dy = goal[0] - state.x_m, goal[1] - state.y_m
    dist = math.hypot(dx, dy)
    if dist <= cfg.goal_tolerance_m:
        return _ramp(state.speed_mps, 0.0, step), 0.0
    err = wrap_angle(math.atan2(dy, dx) - state.steer_rad)
    sign = 1.0
    if cfg.allow_reverse and abs(err) > math.pi / 2 + cfg.reverse_hysteresis_rad * (
            1.0 if state.speed_mps >= 0 else -1.0):
        # Synchro drive: a goal behind is reached backwards, turning by err - pi.
        err, sign = wrap_angle(err - math.pi), -1.0
    rate = min(max(cfg.heading_gain * err, -cfg.max_turn_rate_radps), cfg.max_turn_rate_radps)
    # Distance left after braking from the current speed must cover the goal distance.
    desired = min(cfg.max_speed_mps, math.sqrt(2.0 * cfg.max_accel_mps2 * dist),
                  dist / max(cfg.arrive_s, 1e-3))
    desired *= sign * max(0.0, math.cos(err))
    speed = _ramp(state.speed_mps, desired, step)
    if scenario is not None and speed != 0:
        free = _free_speed(cfg, state, speed, scenario)
        if speed > 0:
            speed = max(min(speed, free), _ramp(state.speed_mps, 0.0, step))
        else:
            speed = min(max(speed, -free), _ramp(state.speed_mps, 0.0, step))
    return speed, rate


def _free_speed(cfg: ControlConfig, state: DriveState, speed: float,
                scenario: Scenario) -> float:
    fractions = np.array([1.0, 0.75, 0.5, 0.25, 0.1])
    reach = speed * cfg.lookahead_s * fractions  # signed: negative when reversing
    start = np.array([state.x_m, state.y_m])
    ends = start + reach[:, None] * np.array([math.cos(state.steer_rad),
                                              math.sin(state.steer_rad)])
    # One query: the moves, then the point itself (is it inside the clearance band?).
    free = geo.segments_free(scenario, cfg.radius_m + cfg.clearance_m,
                             np.broadcast_to(start, (len(ends) + 1, 2)),
                             np.concatenate([ends, start[None]]))
    ok = free[:-1]
    if not free[-1]:
        # Already inside the clearance band: allow moves that increase clearance only.
        d0 = geo.clearance(scenario, start[None])[0]
        d1 = geo.clearance(scenario, ends)
        ok = d1 >= d0
    return float(abs(speed) * fractions[np.argmax(ok)]) if ok.any() else 0.0


def turret_rate(cfg: ControlConfig, turret_yaw_rad: float, position: tuple[float, float],
                target: Optional[tuple[float, float]], fov_rad: float,
                steer_rate_radps: float = 0.0) -> float:
    """
    Return the turret rate (rad/s, relative to the steering) pointing a cone camera at ``target``.

    Zero for an omnidirectional sensor (``fov_rad >= 2*pi``) or without a target;
    otherwise the camera yaw rate ``turret_gain * bearing error`` minus the steering
    rate ``steer_rate_radps`` (the turret turns with the steering, Sec. 4.2's synchro
    drive), clipped to ``max_turret_rate_radps``.
    """
    if target is None or fov_rad >= 2 * math.pi - 1e-9:
        return 0.0
    err = wrap_angle(math.atan2(target[1] - position[1], target[0] - position[0])
                     - turret_yaw_rad)
    rate = cfg.turret_gain * err - steer_rate_radps
    return min(max(rate, -cfg.max_turret_rate_radps), cfg.max_turret_rate_radps)
