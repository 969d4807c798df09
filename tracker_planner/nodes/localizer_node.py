"""
localizer_node: landmark detector + EKF localizer of the observer.

Subscribes /observer/odom (motion model), /observer/camera/image_raw and
/observer/camera/scan (landmark posts by colour code, range from the scan) and
publishes /observer/pose (PoseWithCovarianceStamped, frame map) from a timer
every ``publish_period_s``, predicted to the current time with the last
odometry twist.  ``camera_yaw_offset_rad`` and ``range_scale`` may be changed at
run time (SetParameters), e.g. by calibration_node.

The odometry bookkeeping and the filter are ``tracker_planner.loop.perception.
LocalizerStep``'s, which ``evaluate`` runs too; the node converts messages, calls the
step and publishes.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.perception import pose_belief_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from rclpy.node import Node
from tracker_planner.cli import command
from tracker_planner.loop.perception import LocalizerStep
from tracker_planner.nodes.common import (accept_calibration, declare, declare_config,
                                          declare_member, declare_scenario, frame_ok,
                                          LIVELY_COMMAND_QOS, now_s, SENSOR_QOS, spin_node,
                                          subscribe_camera, warn_throttled)
from tracker_planner.perception.localizer import LocalizerConfig
from tracker_planner.perception.pipeline import PerceptionMap


class LocalizerNode(Node):
    """EKF localization from wheel odometry and colour-coded landmark posts."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('localizer_node', **node_kwargs)
        # A team member localizes from its own start (``member``; run_trial runs one
        # localizer per member under /<name>, its /observer/... topics remapped there).
        self.member, view = declare_member(self, declare_scenario(self, 'landmarks, start pose'))
        self.map = PerceptionMap.from_scenario(view)
        self.period_s = declare(self, 'publish_period_s', 0.025,
                                'Period of /observer/pose (s); >= 20 Hz needs <= 0.05.')
        params = {f'initial_{k}': declare(self, f'initial_{k}', math.nan,
                                          f'Initial {k} in map; NaN takes the scenario start.')
                  for k in ('x_m', 'y_m', 'yaw_rad')}
        params['initial_sigma_xy_m'] = declare(self, 'initial_sigma_xy_m', 0.1,
                                               'Initial position std (m).')
        params['initial_sigma_yaw_rad'] = declare(self, 'initial_sigma_yaw_rad', 0.05,
                                                  'Initial yaw std (rad).')
        self.odom_frame = declare(self, 'odom_frame', 'observer/odom',
                                  'frame_id of /observer/odom.')
        params['max_image_age_s'] = declare(self, 'max_image_age_s', 0.8,
                                            'Images older than this (vs odometry) are dropped.')
        params.update(declare_config(self, LocalizerConfig))
        self.step = LocalizerStep.from_params(self.map, params)
        accept_calibration(self, lambda changes: self.step.set_calibration(**changes))
        # Lively: the controller notices this localizer's death within the lease.
        self.pub = self.create_publisher(RosPoseWithCovarianceStamped, '/observer/pose',
                                         LIVELY_COMMAND_QOS)
        self.create_subscription(RosOdometry, '/observer/odom', self._on_odom, SENSOR_QOS)
        # After the other inputs: the executor takes a stamp's odometry and pose first.
        self.camera = subscribe_camera(self, self._process)
        self.create_timer(self.period_s, self._publish)

    @property
    def localizer(self):
        """Return the step's LandmarkLocalizer."""
        return self.step.localizer

    def _warn(self, problem: str) -> None:
        if problem:
            warn_throttled(self, problem, key=problem)

    def _on_odom(self, msg: RosOdometry) -> None:
        if not frame_ok(self, '/observer/odom', msg.header.frame_id, self.odom_frame):
            return
        t, pose, twist = odometry_from_ros(msg)
        if self.camera.in_future(t, '/observer/odom'):
            return
        self._warn(self.step.on_odometry(t, pose, twist.v_mps, twist.omega_radps))

    def _process(self, t_s: float, image: np.ndarray, ranges) -> None:
        self._warn(self.step.on_frame(t_s, image, ranges))

    def _publish(self) -> None:
        belief = self.step.pose(now_s(self))
        if belief is None:
            warn_throttled(self, '/observer/pose: estimate not finite; not published')
            return
        self.pub.publish(pose_belief_to_ros(belief))


@command
def main(args=None) -> int:
    """Run localizer_node."""
    return spin_node(LocalizerNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``localizer_node: error``.
    from tracker_planner.nodes.localizer_node import main as _main
    sys.exit(_main())
