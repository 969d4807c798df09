"""
The driving step of the closed loop (paper Sec. 4.2): goal + pose + odometry in, commands out.

``DrivingStep`` holds everything controller_node commands with, so that the node and
the in-process evaluator run the same rules:

- a command each ``control_period_s`` (``tick``) and at once on each new goal
  (``on_goal`` then ``tick``): an image's decision reaches the drive without waiting;
- the speed ramp continues from the last command (what the drive tracks), over the
  time since it (at most one period). Ramping from the measured speed would undo the
  ramp each time a goal event follows a tick within milliseconds: the odometry lags
  the command, so the observer crawled at ~0.1 m/s (seen in trials). The measured
  speed is the start only after a pause in commands (start-up, a restart);
- a goal older than ``stale_after_s`` (``ControlConfig``) or a pose older than
  ``pose_timeout_s`` (by receipt time) brings the robot to rest and holds it still;
- input liveliness (``on_input_alive``: the planner's goal and the localizer's pose
  publishers, and the tracker's estimate for the turret, by their DDS liveliness
  lease): a lost input's data is dropped at once, so a goal is never followed past
  its publisher's lease, and while the planner or the localizer is lost
  ``stop_lock`` is True: the controller engages its lock in the driver, which then
  brakes at its watchdog deceleration instead of this step's max_accel ramp. A lost
  input is alive again on its liveliness event, or on a message stamped
  ``HEAL_MARGIN_S`` after the loss (only a live publisher sends one: a lease missed
  under load, not a death);
- a cone sensor (fov < 2 pi) also gets a turret rate toward the target estimate,
  predicted to now, from the pose's yaw brought forward with the odometry's yaw rate
  (the pose is late by its transport and the localizer's delay: without it the aim
  loop overshoots and rings); 0 when the estimate or the pose is stale.

Times are explicit inputs (seconds of the loop's clock).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Optional

from tracker_planner.control import ControlConfig, DriveState, follow_goal, turret_rate
from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, TargetBelief


@dataclass(frozen=True)
class DrivingConfig:
    """Schedule and input ages of the driving step (seconds), with the control law's config."""

    control: ControlConfig
    control_period_s: float = 0.1
    pose_timeout_s: float = 1.0
    estimate_timeout_s: float = 1.0

    #: ControlConfig fields whose parameter 0 means the scenario's value.
    FROM_SCENARIO = ('max_speed_mps', 'max_accel_mps2', 'max_turn_rate_radps', 'arrive_s')

    @classmethod
    def from_params(cls, scenario: Scenario, params: dict) -> 'DrivingConfig':
        """
        Return the config from controller_node's parameters.

        ``params`` holds ``control_period_s``, ``pose_timeout_s``, ``estimate_timeout_s``
        and any ``ControlConfig`` fields (the robot radius is the scenario's); a
        ``FROM_SCENARIO`` field <= 0 takes the scenario's value.
        """
        names = {f.name for f in fields(ControlConfig)} - {'radius_m'}
        overrides = {k: v for k, v in params.items() if k in names
                     and (k not in cls.FROM_SCENARIO or float(v) > 0)}
        return cls(ControlConfig.for_scenario(scenario, **overrides),
                   float(params['control_period_s']), float(params['pose_timeout_s']),
                   float(params['estimate_timeout_s']))


@dataclass(frozen=True)
class DriveCommand:
    """One command tick: drive (speed, steering rate) and turret rate (None: no turret)."""

    speed_mps: float
    steer_rate_radps: float
    turret_rate_radps: Optional[float] = None


#: A lost input is alive again on a message stamped this much after the loss (s): a
#: dead publisher's last message, delivered late, is stamped before its death, and the
#: nodes' clocks may differ by a few /clock periods under load.
HEAL_MARGIN_S = 0.2

#: The inputs whose publishers' liveliness the step follows (``on_input_alive``), and
#: those whose loss engages the stop lock.
INPUTS = ('planner', 'localizer', 'tracker')
LOCK_INPUTS = ('planner', 'localizer')


class DrivingStep:
    """Follow the planner's goals with the synchro-drive control law."""

    def __init__(self, config: DrivingConfig, scenario: Scenario) -> None:
        self.config = config
        self.scenario = scenario
        self.fov_rad = float(scenario.sensor.fov)
        #: A cone camera is turned toward the target; an omnidirectional one is not.
        self.turret = self.fov_rad < 2 * math.pi - 1e-9
        self.goal: Optional[tuple[float, float]] = None
        self.goal_rx_s = -math.inf
        self.pose: Optional[ObserverState] = None
        self.pose_rx_s = -math.inf
        self.belief: Optional[TargetBelief] = None
        self.speed_mps = 0.0
        self.yaw_rate_radps = 0.0
        self.last_cmd = (0.0, 0.0)
        self.last_cmd_s: Optional[float] = None
        #: Per input: False once its publisher lost liveliness, until one is alive again
        #: (an input never heard of counts as alive: nothing of it is followed anyway).
        self.alive = dict.fromkeys(INPUTS, True)
        #: When each input was last lost: its loss's time on the loop's clock, or the
        #: latest stamp taken from it if later (the nodes' clocks may differ).
        self.lost_s = dict.fromkeys(INPUTS, -math.inf)
        #: The latest stamp taken from each input.
        self.latest_stamp_s = dict.fromkeys(INPUTS, -math.inf)

    def on_input_alive(self, name: str, alive: bool, now_s: float) -> bool:
        """
        Note whether input ``name``'s publisher is alive; return True when that changed.

        A lost input's data is dropped at once (planner: the goal, localizer: the pose,
        tracker: the estimate), so the next ``tick`` brings the robot to rest and
        ``stop_lock`` is engaged while a planner or localizer is lost. New data is
        followed again only once the input is alive again (``on_*`` take a message
        stamped after the loss as that).
        """
        if name not in INPUTS:
            raise ValueError(f'driving step: unknown input {name!r} (one of {INPUTS})')
        alive = bool(alive)
        changed = alive != self.alive[name]
        self.alive[name] = alive
        if not alive:
            # A dead publisher's late message is stamped at most a little after the
            # latest one taken, whatever this loop's clock says.
            self.lost_s[name] = max(now_s, self.latest_stamp_s[name])
            if name == 'planner':
                self.goal, self.goal_rx_s = None, -math.inf
            elif name == 'localizer':
                self.pose, self.pose_rx_s = None, -math.inf
            else:
                self.belief = None
        return changed

    @property
    def stop_lock(self) -> bool:
        """Return True while the planner or the localizer has lost liveliness."""
        return not all(self.alive[name] for name in LOCK_INPUTS)

    def lost_inputs(self) -> tuple[str, ...]:
        """Return the names of the inputs lost now."""
        return tuple(name for name in INPUTS if not self.alive[name])

    def _taken(self, name: str, stamp_s: float) -> bool:
        """Return True when a message of input ``name`` stamped stamp_s is to be used."""
        if self.alive[name]:
            self.latest_stamp_s[name] = max(self.latest_stamp_s[name], stamp_s)
            return True
        if stamp_s > self.lost_s[name] + HEAL_MARGIN_S:
            self.alive[name] = True  # sent after the loss: its publisher lives
            self.latest_stamp_s[name] = max(self.latest_stamp_s[name], stamp_s)
            return True
        return False  # a message of the dead publisher, delivered late

    def on_goal(self, goal: tuple[float, float], now_s: float,
                stamp_s: float = -math.inf) -> None:
        """Keep the latest goal and when it arrived (call ``tick`` next: event-driven)."""
        if not self._taken('planner', stamp_s):
            return
        self.goal = (float(goal[0]), float(goal[1]))
        self.goal_rx_s = now_s

    def on_pose(self, pose: ObserverState, now_s: float) -> None:
        """Keep the latest observer pose and when it arrived."""
        if not self._taken('localizer', pose.stamp_s):
            return
        self.pose = pose
        self.pose_rx_s = now_s

    def on_estimate(self, belief: TargetBelief) -> None:
        """Keep the latest target estimate (the turret's aim)."""
        if not self._taken('tracker', belief.stamp_s):
            return
        self.belief = belief

    def on_odometry(self, speed_mps: float, yaw_rate_radps: float) -> None:
        """Keep the measured drive speed and base_link (turret) yaw rate."""
        self.speed_mps = float(speed_mps)
        self.yaw_rate_radps = float(yaw_rate_radps)

    def pose_fresh(self, now_s: float) -> bool:
        """Return True when a pose arrived within ``pose_timeout_s``."""
        return self.pose is not None and now_s - self.pose_rx_s <= self.config.pose_timeout_s

    def tick(self, now_s: float) -> DriveCommand:
        """Return the command for now_s and remember it (the next ramp starts there)."""
        period = self.config.control_period_s
        recent = self.last_cmd_s is not None and 0.0 <= now_s - self.last_cmd_s <= 2 * period
        dt = min(max(now_s - self.last_cmd_s, 0.0), period) if recent else period
        self.last_cmd_s = now_s
        speed = self.last_cmd[0] if recent else self.speed_mps
        cfg = self.config.control
        if not self.pose_fresh(now_s):
            cmd = follow_goal(cfg, DriveState(0.0, 0.0, 0.0, speed), None, math.inf, dt)
        else:
            p = self.pose
            state = DriveState(p.position[0], p.position[1], p.yaw_rad, speed)
            cmd = follow_goal(cfg, state, self.goal, now_s - self.goal_rx_s, dt, self.scenario)
        self.last_cmd = cmd
        turret = self.turret_rate(now_s, cmd[1]) if self.turret else None
        return DriveCommand(cmd[0], cmd[1], turret)

    def turret_rate(self, now_s: float, steer_rate_radps: float) -> float:
        """Return the turret rate toward the (predicted) estimate; 0 when inputs are stale."""
        b, p = self.belief, self.pose
        timeout = self.config.estimate_timeout_s
        if b is None or not self.pose_fresh(now_s) or now_s - b.stamp_s > timeout:
            return 0.0
        target = b.predicted(now_s, timeout).position
        age_s = min(max(now_s - p.stamp_s, 0.0), self.config.pose_timeout_s)
        yaw_now = p.yaw_rad + self.yaw_rate_radps * age_s
        return turret_rate(self.config.control, yaw_now, p.position, target, self.fov_rad,
                           steer_rate_radps)
