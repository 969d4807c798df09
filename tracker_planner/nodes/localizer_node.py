"""
localizer_node: landmark detector + EKF localizer of the observer (issue 5).

Subscribes /observer/odom (motion model), /observer/camera/image_raw and
/observer/camera/scan (landmark posts by colour code, range from the scan) and
publishes /observer/pose (PoseWithCovarianceStamped, frame map) from a timer
every ``publish_period_s``, predicted to the current time with the last
odometry twist.  ``camera_yaw_offset_rad`` and ``range_scale`` may be changed at
run time (SetParameters), e.g. by calibration_node.

The odometry bookkeeping, the frame pairing and the filter are
``tracker_planner.loop.perception.LocalizerStep``'s, which ``evaluate`` runs too; the
node converts messages, calls the step and publishes.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.perception import pose_belief_to_ros
from nav_msgs.msg import Odometry as RosOdometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from tracker_planner.loop.perception import LocalizerStep
from tracker_planner.nodes.camera_input import CameraInput
from tracker_planner.nodes.common import (all_finite, declare, LIVELY_COMMAND_QOS, SENSOR_QOS,
                                          spin_node, warn_throttled)
from tracker_planner.perception.localizer import LocalizerConfig
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario

CALIBRATION_PARAMS = ('camera_yaw_offset_rad', 'range_scale')


class LocalizerNode(Node):
    """EKF localization from wheel odometry and colour-coded landmark posts."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('localizer_node', **node_kwargs)
        scenario = load_scenario(resolve_scenario(declare(
            self, 'scenario', 'default', 'Scenario name or path (landmarks, start pose).')))
        self.map = PerceptionMap.from_scenario(scenario)
        self.period_s = declare(self, 'publish_period_s', 0.025,
                                'Period of /observer/pose (s); >= 20 Hz needs <= 0.05.')
        params = {f'initial_{k}': declare(self, f'initial_{k}', math.nan,
                                          f'Initial {k} in map; NaN takes the scenario start.')
                  for k in ('x_m', 'y_m', 'yaw_rad')}
        params['initial_sigma_xy_m'] = declare(self, 'initial_sigma_xy_m', 0.1,
                                               'Initial position std (m).')
        params['initial_sigma_yaw_rad'] = declare(self, 'initial_sigma_yaw_rad', 0.05,
                                                  'Initial yaw std (rad).')
        self.camera = CameraInput.declared(self, lambda m, k: warn_throttled(self, m, key=k))
        self.odom_frame = declare(self, 'odom_frame', 'observer/odom',
                                  'frame_id of /observer/odom.')
        params['max_image_age_s'] = declare(self, 'max_image_age_s', 0.8,
                                            'Images older than this (vs odometry) are dropped.')
        d = LocalizerConfig()
        for name, desc in (
                ('bearing_sigma_rad', 'Landmark bearing noise std (rad).'),
                ('range_sigma_m', 'Landmark range noise std, constant part (m).'),
                ('range_sigma_frac', 'Landmark range noise std, proportional part.'),
                ('use_range', 'Use scan ranges to landmarks (else bearings only).'),
                ('odom_trans_sigma_per_m', 'Odometry position noise per metre travelled.'),
                ('odom_rot_sigma_per_rad', 'Odometry yaw noise per radian turned.'),
                ('odom_rot_sigma_per_m', 'Odometry yaw noise per metre travelled (rad/m).'),
                ('gate_chi2', 'Mahalanobis gate (chi-square) for landmark measurements.'),
                ('recover_after_frames', 'Inflate the covariance after this many images whose '
                 'landmarks mostly fail the gate.'),
                ('camera_yaw_offset_rad', 'Camera yaw relative to base_link (calibration).'),
                ('range_scale', 'Scan range scale bias (measured / true; calibration).')):
            params[name] = declare(self, name, getattr(d, name), desc)
        self.step = LocalizerStep.from_params(self.map, params)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Lively: the controller notices this localizer's death within the lease.
        self.pub = self.create_publisher(RosPoseWithCovarianceStamped, '/observer/pose',
                                         LIVELY_COMMAND_QOS)
        self.create_subscription(RosOdometry, '/observer/odom', self._on_odom, SENSOR_QOS)
        self.create_subscription(RosImage, '/observer/camera/image_raw', self._on_image,
                                 SENSOR_QOS)
        self.create_subscription(RosLaserScan, '/observer/camera/scan', self._on_scan,
                                 SENSOR_QOS)
        self.create_timer(self.period_s, self._publish)

    @property
    def localizer(self):
        """Return the step's LandmarkLocalizer."""
        return self.step.localizer

    def _on_set_parameters(self, params) -> SetParametersResult:
        values = {}
        for p in params:
            if p.name in CALIBRATION_PARAMS:
                if not all_finite(p.value) or (p.name == 'range_scale' and p.value <= 0):
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name} must be finite (and > 0)')
                values[p.name] = float(p.value)
        self.step.set_calibration(**values)
        return SetParametersResult(successful=True)

    def _on_odom(self, msg: RosOdometry) -> None:
        if msg.header.frame_id != self.odom_frame:
            warn_throttled(self, f'/observer/odom: frame_id {msg.header.frame_id!r}, '
                           f'expected {self.odom_frame!r}; dropped')
            return
        t, pose, twist = odometry_from_ros(msg)
        if self.camera.in_future(t, '/observer/odom'):
            return
        self._warn([self.step.on_odometry(t, pose, twist.v_mps, twist.omega_radps)])

    def _on_image(self, msg: RosImage) -> None:
        checked = self.camera.image(msg)
        if checked is not None:
            self._warn(self.step.on_image(*checked))

    def _on_scan(self, msg: RosLaserScan) -> None:
        checked = self.camera.scan(msg)
        if checked is not None:
            self._warn(self.step.on_scan(*checked))

    def _warn(self, problems: list[str]) -> None:
        for problem in problems:
            if problem:
                warn_throttled(self, problem, key=problem)

    def _publish(self) -> None:
        belief = self.step.pose(self.get_clock().now().nanoseconds * 1e-9)
        if belief is None:
            warn_throttled(self, '/observer/pose: estimate not finite; not published')
            return
        self.pub.publish(pose_belief_to_ros(belief))


def main(args=None) -> int:
    """Run localizer_node."""
    return spin_node(LocalizerNode, args)


if __name__ == '__main__':
    main()
