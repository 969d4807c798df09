"""
localizer_node: landmark detector + EKF localizer of the observer.

Subscribes /observer/odom (motion model), /observer/camera/image_raw and
/observer/camera/scan (landmark posts by colour code, range from the scan) and
publishes /observer/pose (PoseWithCovarianceStamped, frame map) from a timer
every ``publish_period_s``, predicted to the current time with the last
odometry twist.  ``camera_yaw_offset_rad`` and ``range_scale`` may be changed at
run time (SetParameters), e.g. by calibration_node.
"""

from __future__ import annotations

from dataclasses import replace
import math

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.perception import pose_belief_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from rclpy.node import Node
from tracker_planner.nodes.common import (accept_calibration, all_finite, COMMAND_QOS, declare,
                                          declare_config, declare_scenario, frame_ok, now_s,
                                          SENSOR_QOS, spin_node, subscribe_camera, warn_throttled)
from tracker_planner.perception.detection import detect
from tracker_planner.perception.localizer import LandmarkLocalizer, LocalizerConfig, PoseBelief
from tracker_planner.perception.pipeline import PerceptionMap


class LocalizerNode(Node):
    """EKF localization from wheel odometry and colour-coded landmark posts."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('localizer_node', **node_kwargs)
        self.map = PerceptionMap.from_scenario(declare_scenario(self, 'landmarks, start pose'))
        self.period_s = declare(self, 'publish_period_s', 0.025,
                                'Period of /observer/pose (s); >= 20 Hz needs <= 0.05.')
        start = [declare(self, f'initial_{k}', math.nan,
                         f'Initial {k} in map; NaN takes the scenario start.')
                 for k in ('x_m', 'y_m', 'yaw_rad')]
        sx = declare(self, 'initial_sigma_xy_m', 0.1, 'Initial position std (m).')
        syaw = declare(self, 'initial_sigma_yaw_rad', 0.05, 'Initial yaw std (rad).')
        self.odom_frame = declare(self, 'odom_frame', 'observer/odom',
                                  'frame_id of /observer/odom.')
        self.max_image_age_s = declare(self, 'max_image_age_s', 0.8,
                                       'Images older than this (vs odometry) are dropped.')
        cfg = LocalizerConfig(**declare_config(self, LocalizerConfig))
        x0, y0, yaw0 = (s if math.isfinite(s) else d
                        for s, d in zip(start, self.map.start_xyyaw))
        initial = PoseBelief(0.0, (x0, y0, yaw0), ((sx ** 2, 0.0, 0.0), (0.0, sx ** 2, 0.0),
                                                   (0.0, 0.0, syaw ** 2)))
        self.localizer = LandmarkLocalizer(self.map.landmarks_xy, self.map.landmark_radii_m,
                                           initial, cfg)
        self.radii = self.map.radii_by_label()
        self.twist = (0.0, 0.0)
        self.have_odom = False
        accept_calibration(self, self._calibrate)
        self.pub = self.create_publisher(RosPoseWithCovarianceStamped, '/observer/pose',
                                         COMMAND_QOS)
        self.create_subscription(RosOdometry, '/observer/odom', self._on_odom, SENSOR_QOS)
        # After the other inputs: the executor takes a stamp's odometry and pose first.
        self.camera = subscribe_camera(self, self._process)
        self.create_timer(self.period_s, self._publish)

    def _calibrate(self, changes: dict) -> None:
        self.localizer.config = replace(self.localizer.config, **changes)

    def _on_odom(self, msg: RosOdometry) -> None:
        if not frame_ok(self, '/observer/odom', msg.header.frame_id, self.odom_frame):
            return
        t, pose, twist = odometry_from_ros(msg)
        if self.camera.in_future(t, '/observer/odom'):
            return
        if not all_finite(pose.x_m, pose.y_m, pose.yaw_rad, twist.v_mps, twist.omega_radps) \
                or max(abs(pose.x_m), abs(pose.y_m)) > 1e5 \
                or max(abs(twist.v_mps), abs(twist.omega_radps)) > 100.0:
            warn_throttled(self, '/observer/odom: non-finite or huge pose/twist; dropped')
            return
        if self.have_odom and t < self.localizer.belief.t_s:
            warn_throttled(self, '/observer/odom: stamp goes backwards; dropped')
            return
        if not self.localizer.on_odometry(t, pose):
            warn_throttled(self, '/observer/odom: jump longer than max_odom_step_m (odometry '
                           'reset?); taken as the new reference')
        self.twist = (twist.v_mps, twist.omega_radps)
        self.have_odom = True

    def _process(self, t_s: float, image: np.ndarray, ranges) -> None:
        if self.have_odom and t_s < self.localizer.belief.t_s - self.max_image_age_s:
            warn_throttled(self, '/observer/camera/image_raw: stale stamp; dropped')
            return
        detections = detect(image, ranges, radii_m=self.radii)
        self.localizer.on_detections(t_s, detections)

    def _publish(self) -> None:
        now = now_s(self)
        belief = self.localizer.extrapolated(now, *self.twist) if self.have_odom \
            else replace(self.localizer.belief, t_s=now)
        if not all_finite(*belief.mean) or not math.isfinite(float(np.trace(belief.cov_array()))):
            warn_throttled(self, '/observer/pose: estimate not finite; not published')
            return
        self.pub.publish(pose_belief_to_ros(belief))


def main(args=None) -> int:
    """Run localizer_node."""
    return spin_node(LocalizerNode, args)


if __name__ == '__main__':
    main()
