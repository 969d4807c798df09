"""
driver_node: the low-level drive driver of one robot (run it in /observer or /target).

Subscribes ``cmd_vel`` and publishes the limited ``drive/cmd_vel`` (relative names,
so the namespace picks the robot) every ``control_period_s``: speed, acceleration
and steering-rate limits (``sim_world.driver.DriveLimiter``), and a watchdog that
brakes to a stop at ``watchdog_decel_mps2`` when no command arrived within
``cmd_timeout_s`` (0.2 s = two periods of the 10 Hz controller, 4 m/s^2: a stop
from 0.6 m/s about 0.35-0.42 s after the last command, within the 0.5 s a silent
controller may take to bring the robot to rest). Timers and the watchdog
use the node clock, so with ``use_sim_time`` it follows /clock.

It relays the turret command the same way: ``turret/cmd_vel`` (std_msgs/Float64,
rad/s relative to the steering; the controller sends it for cone sensors only)
to ``drive/turret/cmd_vel``, clipped to ``max_turret_rate_radps`` and 0 once no
turret command arrived within ``cmd_timeout_s``.  Nothing is published on it
before the first turret command (an omnidirectional robot never sees the topic).
"""

from __future__ import annotations

import math

from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.sim import (drive_command_from_ros, drive_command_to_ros,
                              turret_command_from_ros, turret_command_to_ros)
from rclpy.node import Node
from sim_world.driver import DriveLimiter, DriveLimits
from std_msgs.msg import Float64 as RosFloat64
from tracker_planner.nodes.common import (COMMAND_QOS, declare, declare_config, declare_scenario,
                                          decode, now_s, spin_node, warn_throttled)


class DriverNode(Node):
    """Limit cmd_vel into drive/cmd_vel with a stop watchdog."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('driver_node', **node_kwargs)
        robot = declare(self, 'robot', '',
                        'Robot whose scenario limits apply (observer|target); '
                        'empty = the namespace.')
        robot = robot or self.get_namespace().strip('/').split('/')[-1] or 'observer'
        scen = declare_scenario(self, 'the default limits')
        # The limits default to 0, which takes the scenario robot's.
        from_scenario = {
            'max_speed_mps': 'Speed limit (m/s); <= 0 = the scenario robot max_speed.',
            'max_accel_mps2': 'Acceleration limit (m/s^2); <= 0 = scenario max_accel.',
            'max_steer_rate_radps': 'Steering-rate limit (rad/s); <= 0 = scenario max_turn_rate.'}
        limits = declare_config(
            self, DriveLimits, names={'timeout_s': 'cmd_timeout_s'},
            defaults=dict.fromkeys(from_scenario, 0.0), descriptions={
                **from_scenario, 'timeout_s': 'Watchdog: brake to a stop when no cmd_vel within '
                'this (s; 0.2 = two periods of the 10 Hz controller).'})
        max_speed, max_accel, max_rate, timeout, decel = (
            float(limits[k]) for k in ('max_speed_mps', 'max_accel_mps2', 'max_steer_rate_radps',
                                       'timeout_s', 'watchdog_decel_mps2'))
        period = float(declare(self, 'control_period_s', 0.05,
                               'Period of drive/cmd_vel (s, node clock).'))
        self.max_turret_rate = float(declare(
            self, 'max_turret_rate_radps', 3.0, 'Turret rate limit of drive/turret/cmd_vel '
            '(rad/s).'))
        spec = scen.target if robot == 'target' else scen.observer
        max_speed = max_speed if max_speed > 0 else spec.max_speed
        max_accel = max_accel if max_accel > 0 else spec.max_accel
        max_rate = max_rate if max_rate > 0 else spec.max_turn_rate
        if not (math.isfinite(timeout) and timeout > 0 and decel > 0):
            message = (f'driver_node: cmd_timeout_s ({timeout}) and watchdog_decel_mps2 '
                       f'({decel}) must be > 0')
            self.get_logger().error(message)
            raise ValueError(message)
        self.limiter = DriveLimiter(DriveLimits(max_speed, max_accel, max_rate, timeout, decel))
        self.pub = self.create_publisher(RosTwist, 'drive/cmd_vel', COMMAND_QOS)
        self.create_subscription(RosTwist, 'cmd_vel', self.on_cmd, COMMAND_QOS)
        self.pub_turret = self.create_publisher(RosFloat64, 'drive/turret/cmd_vel', COMMAND_QOS)
        self.create_subscription(RosFloat64, 'turret/cmd_vel', self.on_turret, COMMAND_QOS)
        self.turret_cmd = None  # (rate, received at) of the last turret command
        self.timer = self.create_timer(period, self.on_timer)
        self._watchdog_on = False
        self.get_logger().info(
            f'driver_node for {robot}: max_speed {max_speed:g} m/s, max_accel {max_accel:g}, '
            f'max_steer_rate {max_rate:g} rad/s, timeout {timeout:g} s, '
            f'watchdog_decel {decel:g} m/s^2')

    def on_cmd(self, msg: RosTwist) -> None:
        """Store a validated cmd_vel request."""
        command = decode(self, self.resolve_topic_name('cmd_vel'), msg, drive_command_from_ros)
        if command is not None:
            self.limiter.request(now_s(self), *command)

    def on_turret(self, msg: RosFloat64) -> None:
        """Store a validated turret rate request."""
        rate = decode(self, self.resolve_topic_name('turret/cmd_vel'), msg,
                      turret_command_from_ros)
        if rate is not None:
            self.turret_cmd = (rate, now_s(self))

    def on_timer(self) -> None:
        """Publish the limited command."""
        now = now_s(self)
        timed_out = self.limiter.timed_out(now)
        if timed_out and not self._watchdog_on and self.limiter.speed_mps != 0.0:
            warn_throttled(self, f'{self.resolve_topic_name("cmd_vel")}: no command for '
                           f'{self.limiter.limits.timeout_s:g} s: watchdog stop')
        self._watchdog_on = timed_out
        speed, rate = self.limiter.update(now)
        if math.isfinite(speed) and math.isfinite(rate):
            self.pub.publish(drive_command_to_ros(speed, rate))
        if self.turret_cmd is not None:
            turret, at = self.turret_cmd
            if now - at > self.limiter.limits.timeout_s:
                turret = 0.0  # watchdog: a silent controller stops the turret too
            lim = self.max_turret_rate
            self.pub_turret.publish(turret_command_to_ros(min(max(turret, -lim), lim)))


def main(args=None) -> int:
    """Run driver_node."""
    return spin_node(DriverNode, args)


if __name__ == '__main__':
    main()
