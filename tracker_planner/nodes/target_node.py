"""
target_node: drives the target by the scenario's ``target.motion``.

For ``waypoints`` / ``random`` / ``evasive`` it runs the sim_world behaviour every
``control_period_s`` on the latest /target/ground_truth and /observer/ground_truth
(time = the ground-truth stamp, i.e. sim time since the simulation started, which
is the offline planner's schedule time) and publishes /target/cmd_vel, the
controller source of the target's driver_node. For ``teleop`` it publishes
nothing: the target's driver_node takes /target/teleop/cmd_vel itself, as its
teleop source (which also lets a person take the target over from any motion).
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.sim import drive_command_to_ros
from nav_msgs.msg import Odometry as RosOdometry
from rclpy.node import Node
from sim_world.behaviours import make_behaviour
from sim_world.world import RobotState
from tracker_planner.cli import command
from tracker_planner.nodes.common import (all_finite, COMMAND_QOS, declare, declare_scenario,
                                          frame_ok, now_s, SENSOR_QOS, spin_node, warn_throttled)
from tracker_planner.scenario import EvasiveMotion, TeleopMotion

#: Largest |coordinate| (m) accepted from a ground-truth message.
MAX_ABS_M = 1e5


#: Parameters whose value in config/target_node.yaml differs from the declared default, and why.
CONFIG_DIFFERENCES = {
    'use_sim_time': 'rclpy declares it false (wall time); the file runs the target '
                    "behaviour on the simulator's /clock, as run_trial and the launch file do.",
}


class TargetNode(Node):
    """Publish /target/cmd_vel from the scenario's target motion."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('target_node', **node_kwargs)
        seed = int(declare(self, 'seed', 0, 'Seed of the random behaviour (with motion.seed).'))
        period = float(declare(self, 'control_period_s', 0.1,
                               'Period of /target/cmd_vel for computed motions (s).'))
        self.stale_s = float(declare(self, 'stale_after_s', 1.0,
                                     'Stop when no ground truth arrived for this long '
                                     '(s, node clock).'))
        self.scenario = declare_scenario(self, 'the target motion')
        self.pub = self.create_publisher(RosTwist, '/target/cmd_vel', COMMAND_QOS)
        self.motion = self.scenario.target.motion
        self.truth: dict[str, tuple[float, RobotState]] = {}
        self.received_s: dict[str, float] = {}
        if isinstance(self.motion, TeleopMotion):
            self.behaviour = None  # the driver's teleop source: /target/teleop/cmd_vel
        else:
            self.behaviour = make_behaviour(self.scenario, seed=seed)
            # Every observer of a team (the loop's behaviour reacts to the nearest one).
            for robot in ('target', *self.scenario.team_names):
                self.create_subscription(RosOdometry, f'/{robot}/ground_truth',
                                         lambda m, r=robot: self.on_truth(r, m), SENSOR_QOS)
            self.timer = self.create_timer(period, self.on_timer)
        self.get_logger().info(f'target_node: motion {self.motion.type}')

    def on_truth(self, robot: str, msg: RosOdometry) -> None:
        """Keep the latest valid ground truth of a robot."""
        topic = f'/{robot}/ground_truth'
        if not frame_ok(self, topic, msg.header.frame_id, 'map'):
            return
        t, pose, twist = odometry_from_ros(msg)
        if not all_finite(t, pose.x_m, pose.y_m, pose.yaw_rad, twist.v_mps, twist.omega_radps) \
                or max(abs(pose.x_m), abs(pose.y_m)) > MAX_ABS_M:
            warn_throttled(self, f'{topic}: dropped: non-finite or huge values')
            return
        self.truth[robot] = (t, RobotState(x_m=pose.x_m, y_m=pose.y_m, yaw_rad=pose.yaw_rad,
                                           speed_mps=twist.v_mps,
                                           steer_rate_radps=twist.omega_radps,
                                           steer_rad=pose.yaw_rad))
        self.received_s[robot] = now_s(self)

    def on_timer(self) -> None:
        """Run the behaviour on the latest ground truth and publish its command."""
        needs_observer = isinstance(self.motion, EvasiveMotion)
        team = [self.truth[n][1] for n in self.scenario.team_names if n in self.truth]
        if 'target' not in self.truth or (needs_observer and not team):
            return
        t, target = self.truth['target']
        age = now_s(self) - self.received_s['target']
        if age > self.stale_s:
            warn_throttled(self, f'/target/ground_truth: none for {age:.2f} s; stopping')
            self.pub.publish(drive_command_to_ros(0.0, 0.0))
            return
        observer = min(team, key=lambda o: math.dist(o.position, target.position),
                       default=None)
        speed, rate = self.behaviour.command(t, target, observer)
        self.pub.publish(drive_command_to_ros(speed, rate))


@command
def main(args=None) -> int:
    """Run target_node."""
    return spin_node(TargetNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``target_node: error``.
    from tracker_planner.nodes.target_node import main as _main
    sys.exit(_main())
