"""
controller_node: the control module (paper Sec. 4.2) that drives the observer to planner goals.

Every ``control_period_s``, and at once when a new /planner/goal arrives (so an
image's decision reaches the drive without waiting for the timer), it runs
``tracker_planner.control.follow_goal`` on the latest /planner/goal,
/observer/pose (map) and the speed from /observer/odom and publishes
/observer/cmd_vel (linear.x = speed along the steering direction,
angular.z = steering rate).  Speed, acceleration and turn-rate limits default to
the scenario's observer; moves are checked against the scenario's obstacles
(keep-clear; with ``map: scan`` against what /observer/camera/scan has shown, from
the latest pose: unknown space is not free); a goal older than ``stale_after_s`` or a
pose older than ``pose_timeout_s`` brings the robot to rest and holds it still.

When the scenario's sensor is a cone (``sensor.fov`` < 2*pi) it also points the
camera turret at the target: each command tick it publishes
/observer/turret/cmd_vel (std_msgs/Float64, turret rate in rad/s relative to the
steering, COMMAND QoS; the observer's driver_node relays it to the simulator) from
``tracker_planner.control.turret_rate`` on the latest /target/estimate (map,
predicted to now) and the /observer/pose yaw (base_link = turret yaw); 0 when the
estimate is older than ``estimate_timeout_s`` or the pose is stale.  With an
omnidirectional sensor the topic is not even advertised.

/planner/goal and /observer/pose (and /target/estimate) are subscribed with
LIVELY_COMMAND_QOS: a liveliness lease of ``LIVELINESS_LEASE_S`` (0.2 s). When the
planner's or the localizer's process dies, the liveliness-changed event comes within
the lease; the step drops that input's data (a goal is never followed past its
lease) and the node engages its lock in the observer's driver at once
(``stop_lock_topic``, std_msgs/Bool, latched; published on each change and every
``stop_lock_period_s``): the driver then brakes at its watchdog deceleration
(4 m/s^2; the 0.8 m/s^2 ramp would take 0.75 s from 0.6 m/s). The lock is released
when the input is alive again (a restarted node).

These rules (schedule, ramp continuation, stale inputs, liveliness, turret) are
``tracker_planner.loop.driving.DrivingStep``'s, which ``evaluate`` runs too; the node
converts messages, calls the step and publishes.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.planning import belief_from_ros, goal_from_ros, observer_from_ros
from msg_adapters.sim import drive_command_to_ros, turret_command_to_ros
from nav_msgs.msg import Odometry as RosOdometry
from rclpy.node import Node
from std_msgs.msg import Bool as RosBool
from std_msgs.msg import Float64 as RosFloat64
from tracker_planner.cli import command
from tracker_planner.control import ControlConfig, DriveState, follow_goal
from tracker_planner.geometry import kernels
from tracker_planner.loop.driving import DrivingConfig, DrivingStep
from tracker_planner.mapfree.scan_model import ScanModel
from tracker_planner.nodes.common import (all_finite, COMMAND_QOS, declare, declare_config,
                                          declare_map_mode, declare_member,
                                          declare_scenario, decode,
                                          LATCHED_QOS, liveliness_callbacks,
                                          LIVELY_COMMAND_QOS, now_s, SENSOR_QOS, spin_node,
                                          subscribe_scan, warn_throttled)

#: Turret command topic (cone sensors only).
TURRET_TOPIC = '/observer/turret/cmd_vel'


class ControllerNode(Node):
    """Follow /planner/goal with the synchro-drive control law."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('controller_node', **node_kwargs)
        params = {'control_period_s': declare(self, 'control_period_s', 0.1,
                                              'Period of /observer/cmd_vel (s).')}
        # These default to 0, which takes the scenario's value; the radius is the robot's.
        from_scenario = {
            'max_speed_mps': 'Speed limit (m/s); 0 = the scenario observer.',
            'max_accel_mps2': 'Acceleration limit (m/s^2); 0 = the scenario observer.',
            'max_turn_rate_radps': 'Steering rate limit (rad/s); 0 = the scenario observer.',
            'arrive_s': 'Slow down to reach the goal in about this time (s); 0 = the scenario '
                        'stage period.'}
        params.update(declare_config(self, ControlConfig, skip=('radius_m',),
                                     defaults=dict.fromkeys(from_scenario, 0.0),
                                     descriptions=from_scenario))
        params['pose_timeout_s'] = declare(self, 'pose_timeout_s', 1.0,
                                           'Hold still when the pose is older than this (s).')
        params['estimate_timeout_s'] = declare(
            self, 'estimate_timeout_s', 1.0,
            'Hold the turret when the target estimate is older than this (s).')
        self.frame_id = str(declare(self, 'frame_id', 'map', 'Frame of goals and poses.'))
        lock_topic = str(declare(
            self, 'stop_lock_topic', '/observer/controller/stop',
            'Lock of the observer driver (std_msgs/Bool) engaged while the planner or the '
            'localizer has lost liveliness: the driver brakes at its watchdog deceleration.'))
        self.lock_period_s = float(declare(
            self, 'stop_lock_period_s', 1.0,
            'Period (s, node clock) of the stop lock state between its changes.'))
        # A team member drives with its own limits and sensor (``member``; run_trial runs
        # one controller per member under /<name>, its topics remapped there).
        self.member, self.scenario = declare_member(
            self, declare_scenario(self, 'observer limits, obstacles, sensor'))
        # map: scan: the keep-clear check sees only what the scan has shown.
        self.model = ScanModel(self.scenario) if declare_map_mode(self) == 'scan' else None
        self.step = DrivingStep(DrivingConfig.from_params(self.scenario, params),
                                self.scenario if self.model is None else self.model.scenario)
        self.period_s = self.step.config.control_period_s
        self._warm_up()
        self.pub = self.create_publisher(RosTwist, '/observer/cmd_vel', COMMAND_QOS)
        self.pub_lock = self.create_publisher(RosBool, lock_topic, LATCHED_QOS)
        self.lock_sent: tuple = (None, -float('inf'))  # (state, when) last published
        self.publish_lock()
        self.create_subscription(
            RosPoseStamped, '/planner/goal', self.on_goal, LIVELY_COMMAND_QOS,
            event_callbacks=liveliness_callbacks(lambda a: self.on_alive('planner', a)))
        self.create_subscription(
            RosPoseWithCovarianceStamped, '/observer/pose', self.on_pose, LIVELY_COMMAND_QOS,
            event_callbacks=liveliness_callbacks(lambda a: self.on_alive('localizer', a)))
        self.create_subscription(RosOdometry, '/observer/odom', self.on_odom, SENSOR_QOS)
        # A cone camera (fov < 2 pi) is turned toward the target; an omnidirectional one
        # needs no turret command, so the topic is not advertised at all.
        self.pub_turret = None
        if self.step.turret:
            self.pub_turret = self.create_publisher(RosFloat64, TURRET_TOPIC, COMMAND_QOS)
            self.create_subscription(
                RosOdometry, '/target/estimate', self.on_estimate, LIVELY_COMMAND_QOS,
                event_callbacks=liveliness_callbacks(lambda a: self.on_alive('tracker', a)))
        if self.model is not None:
            subscribe_scan(self, self.on_scan, self.model.geometry.n_beams)
            self.get_logger().info('controller_node: keep-clear on the scan (map scan)')
        self.timer = self.create_timer(self.period_s, self.on_timer)

    def on_scan(self, t_s: float, ranges) -> None:
        """Add a scan, taken at the latest pose, to the keep-clear map (map: scan)."""
        pose = self.step.pose
        if pose is None:
            return
        self.model.integrate(pose.xy, pose.yaw_rad, ranges)
        if self.model.refresh(t_s):
            self.step.scenario = self.model.scenario

    def _warm_up(self) -> None:
        # The keep-clear check decides with numpy (~1 ms) until numba's kernels (~1.4 s
        # of CPU to load) are in, loaded in the background: a restarted controller
        # commands at once. The obstacle arrays are built now, not on the
        # first goal.
        kernels.defer()
        kernels.load_in_background(('geometry',))
        sc = self.step.scenario
        x, y = sc.observer.start or (sc.workspace.width / 2, sc.workspace.height / 2)
        cfg = self.step.config.control
        follow_goal(cfg, DriveState(x, y, 0.0, cfg.max_speed_mps), (x + 1.0, y), 0.0,
                    self.period_s, sc)

    def on_alive(self, name: str, alive: bool) -> None:
        """Take an input's liveliness change: drop its data, engage or release the lock."""
        if not self.step.on_input_alive(name, alive, now_s(self)):
            return
        if alive:
            self.get_logger().info(f'{name} alive again')
        else:
            lease_s = LIVELY_COMMAND_QOS.liveliness_lease_duration.nanoseconds * 1e-9
            lock = ': stop lock engaged' if self.step.stop_lock else ''
            self.get_logger().warning(f'{name} lost (liveliness lease {lease_s:g} s){lock}')
        self.publish_lock()
        self.on_timer()

    def publish_lock(self, at_s=None) -> None:
        """Publish the stop lock's state when it changed or a lock period passed."""
        now = now_s(self) if at_s is None else at_s
        state, at = self.lock_sent
        engaged = self.step.stop_lock
        if engaged != state or not 0.0 <= now - at < self.lock_period_s:
            self.pub_lock.publish(RosBool(data=engaged))
            self.lock_sent = (engaged, now)

    def on_goal(self, msg: RosPoseStamped) -> None:
        """Keep the latest valid goal and when it arrived; command for it at once."""
        goal = decode(self, '/planner/goal', msg, goal_from_ros, self.frame_id)
        if goal is None:
            return
        self.step.on_goal(goal[1], now_s(self), goal[0])
        # Event-driven: publish the command for the new goal now, not at the next tick.
        self.on_timer()

    def on_pose(self, msg: RosPoseWithCovarianceStamped) -> None:
        """Keep the latest valid observer pose and when it arrived."""
        pose = decode(self, '/observer/pose', msg, observer_from_ros, self.frame_id)
        if pose is not None:
            self.step.on_pose(pose, now_s(self))
            self.publish_lock()  # a pose sent after a loss releases the lock at once

    def on_estimate(self, msg: RosOdometry) -> None:
        """Keep the latest valid target estimate (cone sensors: the turret's aim)."""
        belief = decode(self, '/target/estimate', msg, belief_from_ros, self.frame_id)
        if belief is not None:
            self.step.on_estimate(belief)

    def on_odom(self, msg: RosOdometry) -> None:
        """Keep the measured drive speed and base_link (turret) yaw rate."""
        _, _, twist = odometry_from_ros(msg)
        if not all_finite(twist.v_mps, twist.omega_radps) or abs(twist.v_mps) > 100.0 \
                or abs(twist.omega_radps) > 100.0:
            warn_throttled(self, '/observer/odom: dropped: bad speed or yaw rate')
            return
        self.step.on_odometry(twist.v_mps, twist.omega_radps)

    def on_timer(self) -> None:
        """Compute and publish the drive command (and the turret's, for a cone sensor)."""
        now = now_s(self)
        cmd = self.step.tick(now)
        self.pub.publish(drive_command_to_ros(cmd.speed_mps, cmd.steer_rate_radps))
        self.publish_lock(now)
        if cmd.turret_rate_radps is not None:
            self.pub_turret.publish(turret_command_to_ros(cmd.turret_rate_radps))


@command
def main(args=None) -> int:
    """Run controller_node."""
    return spin_node(ControllerNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``controller_node: error``.
    from tracker_planner.nodes.controller_node import main as _main
    sys.exit(_main())
