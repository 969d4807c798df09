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

The keep-clear check uses ``strategies.geometry.segments_free``, whose numba kernel
loads on first use (~1.4 s of CPU). A controller that must command soon after
(re)starting (issue 8) calls ``defer_kernels()`` and ``load_kernels_in_background()``:
the numpy path (the same decisions, so the same commands) runs until the kernels
are in.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import threading
from typing import Optional

import numpy as np
from tracker_planner.pose import wrap_angle
from tracker_planner.scenario import Scenario
from tracker_planner.strategies import geometry as geo


@dataclass(frozen=True)
class ControlConfig:
    """Limits and gains of the goal follower (SI units)."""

    max_speed_mps: float = 0.6
    max_accel_mps2: float = 0.8
    max_turn_rate_radps: float = 1.6
    heading_gain: float = 3.0
    goal_tolerance_m: float = 0.03
    arrive_s: float = 0.5
    stale_after_s: float = 1.5
    radius_m: float = 0.25
    clearance_m: float = 0.02
    lookahead_s: float = 0.4
    turret_gain: float = 3.0
    max_turret_rate_radps: float = 3.0
    allow_reverse: bool = True
    reverse_hysteresis_rad: float = 0.2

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


def defer_kernels() -> None:
    """
    Use the numpy keep-clear path until ``load_kernels_in_background`` has finished.

    Process-wide (it defers ``strategies.geometry``'s kernels for every caller).
    """
    geo.defer_kernels()


def load_kernels_in_background() -> threading.Thread:
    """
    Start and return a daemon thread loading the numba kernels (not scipy: no geodesics).

    Callers never wait: ``follow_goal`` keeps the numpy path until the kernels are in.
    """
    thread = threading.Thread(target=geo.load_kernels, name='control-kernels', daemon=True)
    thread.start()
    return thread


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
        obs = geo.obstacle_set(scenario.workspace)
        d0 = geo.clearance(obs, start[None])[0]
        d1 = geo.clearance(obs, ends)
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
