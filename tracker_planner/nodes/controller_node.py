"""
controller_node: the control module (paper Sec. 4.2) that drives the observer to planner goals.

Every ``control_period_s``, and at once when a new /planner/goal arrives (so an
image's decision reaches the drive without waiting for the timer), it runs
``tracker_planner.control.follow_goal`` on the latest /planner/goal,
/observer/pose (map) and the speed from /observer/odom and publishes
/observer/cmd_vel (linear.x = speed along the steering direction,
angular.z = steering rate).  Speed, acceleration and turn-rate limits default to
the scenario's observer; moves are checked against the scenario's obstacles
(keep-clear); a goal older than ``stale_after_s`` or a pose older than
``pose_timeout_s`` brings the robot to rest and holds it still.

When the scenario's sensor is a cone (``sensor.fov`` < 2*pi) it also points the
camera turret at the target: each command tick it publishes
/observer/turret/cmd_vel (std_msgs/Float64, turret rate in rad/s relative to the
steering, COMMAND QoS; the observer's driver_node relays it to the simulator) from
``tracker_planner.control.turret_rate`` on the latest /target/estimate (map,
predicted to now) and the /observer/pose yaw (base_link = turret yaw); 0 when the
estimate is older than ``estimate_timeout_s`` or the pose is stale.  With an
omnidirectional sensor the topic is not even advertised.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.planning import belief_from_ros, goal_from_ros, observer_from_ros
from msg_adapters.sim import drive_command_to_ros, turret_command_to_ros
from nav_msgs.msg import Odometry as RosOdometry
from rclpy.node import Node
from std_msgs.msg import Float64 as RosFloat64
from tracker_planner.control import ControlConfig, DriveState, follow_goal, turret_rate
from tracker_planner.geometry import kernels
from tracker_planner.nodes.common import (all_finite, COMMAND_QOS, declare, declare_config,
                                          declare_scenario, decode, now_s, SENSOR_QOS, spin_node,
                                          warn_throttled)

#: Turret command topic (cone sensors only).
TURRET_TOPIC = '/observer/turret/cmd_vel'


class ControllerNode(Node):
    """Follow /planner/goal with the synchro-drive control law."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('controller_node', **node_kwargs)
        self.period_s = float(declare(self, 'control_period_s', 0.1,
                                      'Period of /observer/cmd_vel (s).'))
        # These default to 0, which takes the scenario's value; the radius is the robot's.
        from_scenario = {
            'max_speed_mps': 'Speed limit (m/s); 0 = the scenario observer.',
            'max_accel_mps2': 'Acceleration limit (m/s^2); 0 = the scenario observer.',
            'max_turn_rate_radps': 'Steering rate limit (rad/s); 0 = the scenario observer.',
            'arrive_s': 'Slow down to reach the goal in about this time (s); 0 = the scenario '
                        'stage period.'}
        values = declare_config(self, ControlConfig, skip=('radius_m',),
                                defaults=dict.fromkeys(from_scenario, 0.0),
                                descriptions=from_scenario)
        overrides = {k: v for k, v in values.items() if k not in from_scenario or v > 0}
        self.pose_timeout_s = float(declare(self, 'pose_timeout_s', 1.0,
                                            'Hold still when the pose is older than this (s).'))
        self.estimate_timeout_s = float(declare(
            self, 'estimate_timeout_s', 1.0,
            'Hold the turret when the target estimate is older than this (s).'))
        self.frame_id = str(declare(self, 'frame_id', 'map', 'Frame of goals and poses.'))
        self.scenario = declare_scenario(self, 'observer limits, obstacles, sensor')
        self.cfg = ControlConfig.for_scenario(self.scenario, **overrides)
        self._warm_up()
        self.pub = self.create_publisher(RosTwist, '/observer/cmd_vel', COMMAND_QOS)
        self.create_subscription(RosPoseStamped, '/planner/goal', self.on_goal, COMMAND_QOS)
        self.create_subscription(RosPoseWithCovarianceStamped, '/observer/pose', self.on_pose,
                                 COMMAND_QOS)
        self.create_subscription(RosOdometry, '/observer/odom', self.on_odom, SENSOR_QOS)
        # A cone camera (fov < 2 pi) is turned toward the target; an omnidirectional one
        # needs no turret command, so the topic is not advertised at all.
        self.fov_rad = float(self.scenario.sensor.fov)
        self.turret = self.fov_rad < 2 * math.pi - 1e-9
        self.pub_turret = None
        self.belief = None
        if self.turret:
            self.pub_turret = self.create_publisher(RosFloat64, TURRET_TOPIC, COMMAND_QOS)
            self.create_subscription(RosOdometry, '/target/estimate', self.on_estimate,
                                     COMMAND_QOS)
        self.goal = None
        self.goal_rx_s = -math.inf
        self.pose = None
        self.yaw_rate_radps = 0.0
        self.pose_rx_s = -math.inf
        self.speed_mps = 0.0
        self.last_cmd = (0.0, 0.0)
        self.last_cmd_s = None
        self.timer = self.create_timer(self.period_s, self.on_timer)

    def _warm_up(self) -> None:
        # The keep-clear check decides with numpy (~1 ms) until numba's kernels (~1.4 s
        # of CPU to load) are in, loaded in the background: a restarted controller
        # commands at once. The obstacle arrays are built now, not on the
        # first goal.
        kernels.defer()
        kernels.load_in_background(('geometry',))
        sc = self.scenario
        x, y = sc.observer.start or (sc.workspace.width / 2, sc.workspace.height / 2)
        state = DriveState(x, y, 0.0, self.cfg.max_speed_mps)
        follow_goal(self.cfg, state, (x + 1.0, y), 0.0, self.period_s, sc)

    def on_goal(self, msg: RosPoseStamped) -> None:
        """Keep the latest valid goal and when it arrived."""
        goal = decode(self, '/planner/goal', msg, goal_from_ros, self.frame_id)
        if goal is None:
            return
        _, self.goal, _ = goal
        self.goal_rx_s = now_s(self)
        # Event-driven: publish the command for the new goal now, not at the next tick.
        self.on_timer()

    def on_pose(self, msg: RosPoseWithCovarianceStamped) -> None:
        """Keep the latest valid observer pose."""
        pose = decode(self, '/observer/pose', msg, observer_from_ros, self.frame_id)
        if pose is None:
            return
        self.pose = pose
        self.pose_rx_s = now_s(self)

    def on_estimate(self, msg: RosOdometry) -> None:
        """Keep the latest valid target estimate (cone sensors: the turret's aim)."""
        belief = decode(self, '/target/estimate', msg, belief_from_ros, self.frame_id)
        if belief is not None:
            self.belief = belief

    def on_odom(self, msg: RosOdometry) -> None:
        """Keep the measured drive speed and base_link (turret) yaw rate."""
        _, _, twist = odometry_from_ros(msg)
        if not all_finite(twist.v_mps, twist.omega_radps) or abs(twist.v_mps) > 100.0 \
                or abs(twist.omega_radps) > 100.0:
            warn_throttled(self, '/observer/odom: dropped: bad speed or yaw rate')
            return
        self.speed_mps = float(twist.v_mps)
        self.yaw_rate_radps = float(twist.omega_radps)

    def on_timer(self) -> None:
        """Compute and publish the drive command."""
        now = now_s(self)
        # Limits apply over the time since the last command (goal events come between ticks).
        recent = self.last_cmd_s is not None and 0.0 <= now - self.last_cmd_s <= 2 * self.period_s
        dt = min(max(now - self.last_cmd_s, 0.0), self.period_s) if recent else self.period_s
        self.last_cmd_s = now
        # The speed ramp continues from the last command (what the drive tracks), over the
        # time since it. Ramping from the measured speed would undo the ramp each time a goal
        # event follows a tick within milliseconds: the odometry lags the command, so the
        # observer crawled at ~0.1 m/s (seen in trials). The measured speed is the start
        # only after a pause in commands (start-up, a restart).
        speed = self.last_cmd[0] if recent else self.speed_mps
        if self.pose is None or now - self.pose_rx_s > self.pose_timeout_s:
            state = DriveState(0.0, 0.0, 0.0, speed)
            cmd = follow_goal(self.cfg, state, None, math.inf, dt)
        else:
            p = self.pose
            state = DriveState(p.position[0], p.position[1], p.yaw_rad, speed)
            cmd = follow_goal(self.cfg, state, self.goal, now - self.goal_rx_s, dt,
                              self.scenario)
        self.last_cmd = cmd
        self.pub.publish(drive_command_to_ros(*cmd))
        if self.turret:
            self.pub_turret.publish(turret_command_to_ros(self._turret_rate(now, cmd[1])))

    def _turret_rate(self, now: float, steer_rate_radps: float) -> float:
        """Return the turret rate toward the (predicted) estimate; 0 when inputs are stale."""
        b, p = self.belief, self.pose
        if b is None or p is None or now - self.pose_rx_s > self.pose_timeout_s \
                or now - b.stamp_s > self.estimate_timeout_s:
            return 0.0
        target = b.predicted(now, self.estimate_timeout_s).position
        # The pose is late by its transport and the localizer's delay: bring the turret yaw
        # forward to now with the odometry's yaw rate, or the aim loop overshoots and rings.
        age_s = min(max(now - p.stamp_s, 0.0), self.pose_timeout_s)
        yaw_now = p.yaw_rad + self.yaw_rate_radps * age_s
        return turret_rate(self.cfg, yaw_now, p.position, target, self.fov_rad,
                           steer_rate_radps)


def main(args=None) -> int:
    """Run controller_node."""
    return spin_node(ControllerNode, args)


if __name__ == '__main__':
    main()
