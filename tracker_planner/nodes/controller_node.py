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
from tracker_planner.nodes.common import (all_finite, COMMAND_QOS, declare, SENSOR_QOS,
                                          spin_node, warn_throttled)
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario

#: Turret command topic (cone sensors only).
TURRET_TOPIC = '/observer/turret/cmd_vel'


class ControllerNode(Node):
    """Follow /planner/goal with the synchro-drive control law."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('controller_node', **node_kwargs)
        scenario = str(declare(self, 'scenario', 'default',
                               'Scenario file path or name under config/scenarios/.'))
        self.period_s = float(declare(self, 'control_period_s', 0.1,
                                      'Period of /observer/cmd_vel (s).'))
        overrides = {}
        for name, desc in (('max_speed_mps', 'Speed limit (m/s); 0 = scenario observer.'),
                           ('max_accel_mps2', 'Acceleration limit (m/s^2); 0 = scenario.'),
                           ('max_turn_rate_radps', 'Steering rate limit (rad/s); 0 = scenario.')):
            value = float(declare(self, name, 0.0, desc))
            if value > 0:
                overrides[name] = value
        overrides['stale_after_s'] = float(declare(
            self, 'stale_after_s', 1.5, 'Hold still when the last goal is older than this (s).'))
        overrides['clearance_m'] = float(declare(
            self, 'clearance_m', 0.02, 'Clearance to obstacles beyond the robot radius (m).'))
        overrides['heading_gain'] = float(declare(
            self, 'heading_gain', 3.0, 'Steering rate per rad of heading error (1/s).'))
        overrides['allow_reverse'] = bool(declare(
            self, 'allow_reverse', True, 'Reach goals behind by driving backwards.'))
        self.pose_timeout_s = float(declare(self, 'pose_timeout_s', 1.0,
                                            'Hold still when the pose is older than this (s).'))
        overrides['turret_gain'] = float(declare(
            self, 'turret_gain', 3.0, 'Turret rate per rad of camera bearing error (1/s); '
            'cone sensors only.'))
        overrides['max_turret_rate_radps'] = float(declare(
            self, 'max_turret_rate_radps', 3.0, 'Turret rate limit (rad/s); cone sensors only.'))
        self.estimate_timeout_s = float(declare(
            self, 'estimate_timeout_s', 1.0,
            'Hold the turret when the target estimate is older than this (s).'))
        self.frame_id = str(declare(self, 'frame_id', 'map', 'Frame of goals and poses.'))
        self.scenario = load_scenario(resolve_scenario(scenario))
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
        # commands at once (issue 8). The obstacle arrays are built now, not on the
        # first goal.
        kernels.defer()
        kernels.load_in_background(('geometry',))
        sc = self.scenario
        x, y = sc.observer.start or (sc.workspace.width / 2, sc.workspace.height / 2)
        state = DriveState(x, y, 0.0, self.cfg.max_speed_mps)
        follow_goal(self.cfg, state, (x + 1.0, y), 0.0, self.period_s, sc)

    def now_s(self) -> float:
        """Return the node clock (sim time under use_sim_time) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def on_goal(self, msg: RosPoseStamped) -> None:
        """Keep the latest valid goal and when it arrived."""
        if msg.header.frame_id != self.frame_id:
            warn_throttled(self, f'/planner/goal: dropped: frame_id {msg.header.frame_id!r} '
                           f'!= {self.frame_id}')
            return
        try:
            _, self.goal, _ = goal_from_ros(msg)
        except ValueError as exc:
            warn_throttled(self, f'/planner/goal: dropped: {exc}')
            return
        self.goal_rx_s = self.now_s()
        # Event-driven: publish the command for the new goal now, not at the next tick.
        self.on_timer()

    def on_pose(self, msg: RosPoseWithCovarianceStamped) -> None:
        """Keep the latest valid observer pose."""
        if msg.header.frame_id != self.frame_id:
            warn_throttled(self, f'/observer/pose: dropped: frame_id {msg.header.frame_id!r} '
                           f'!= {self.frame_id}')
            return
        try:
            self.pose = observer_from_ros(msg)
        except ValueError as exc:
            warn_throttled(self, f'/observer/pose: dropped: {exc}')
            return
        self.pose_rx_s = self.now_s()

    def on_estimate(self, msg: RosOdometry) -> None:
        """Keep the latest valid target estimate (cone sensors: the turret's aim)."""
        if msg.header.frame_id != self.frame_id:
            warn_throttled(self, f'/target/estimate: dropped: frame_id '
                           f'{msg.header.frame_id!r} != {self.frame_id}')
            return
        try:
            self.belief = belief_from_ros(msg)
        except ValueError as exc:
            warn_throttled(self, f'/target/estimate: dropped: {exc}')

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
        now = self.now_s()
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
