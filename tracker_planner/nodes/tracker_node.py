"""
tracker_node: the visual target tracker (issue 5).

Segments the target colour in /observer/camera/image_raw, takes its range from
/observer/camera/scan (or from its apparent width), transforms it into map with
/observer/pose (the belief nearest the image stamp) and filters it with a
constant-velocity Kalman filter with Mahalanobis gating.  Publishes
/target/estimate (nav_msgs/Odometry, map, pose and twist covariance) and
/target/detected (std_msgs/Bool) after every image.  When no image has been
processed for ``publish_period_s`` (camera gap, dropped frames), a timer publishes
the predicted estimate every ``publish_period_s`` instead, so /target/estimate
never goes silent; while images come, each estimate is an image's (10 Hz, not
20 extra predictions a second for the planner, the GUI and the recorder to wake for).

The frame pairing, the pose-by-stamp lookup and the filter are
``tracker_planner.loop.perception.TrackerStep``'s, which ``evaluate`` runs too; the
node converts messages, calls the step and publishes.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.perception import detected_to_ros, pose_belief_from_ros, track_to_ros
from nav_msgs.msg import Odometry as RosOdometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from std_msgs.msg import Bool as RosBool
from tracker_planner.loop.perception import TrackerStep
from tracker_planner.nodes.camera_input import CameraInput
from tracker_planner.nodes.common import (all_finite, COMMAND_QOS, declare,
                                          LIVELY_COMMAND_QOS, SENSOR_QOS,
                                          spin_node, warn_throttled)
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import TrackerConfig
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario

CALIBRATION_PARAMS = ('camera_yaw_offset_rad', 'range_scale')


class TrackerNode(Node):
    """Constant-velocity Kalman tracking of the target seen by the panoramic camera."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('tracker_node', **node_kwargs)
        scenario = load_scenario(resolve_scenario(declare(
            self, 'scenario', 'default', 'Scenario name or path (target radius).')))
        self.map = PerceptionMap.from_scenario(scenario)
        params = {'publish_period_s': declare(
            self, 'publish_period_s', 0.05,
            'Period of the predicted /target/estimate when no image was processed for as '
            'long (s).')}
        self.camera = CameraInput.declared(self, lambda m, k: warn_throttled(self, m, key=k))
        params['max_pose_age_s'] = declare(self, 'max_pose_age_s', 0.5,
                                           'Largest |image stamp - pose stamp| accepted (s).')
        d = TrackerConfig()
        params['target_radius_m'] = declare(self, 'target_radius_m', 0.0,
                                            'Target radius (m); 0 takes the scenario value.')
        for name, desc in (
                ('accel_sigma_mps2', 'White-acceleration std of the CV model (m/s^2).'),
                ('bearing_sigma_rad', 'Target bearing noise std (rad).'),
                ('range_sigma_m', 'Target scan range noise std, constant part (m).'),
                ('range_sigma_frac', 'Target scan range noise std, proportional part.'),
                ('gate_chi2', 'Mahalanobis gate (chi-square, 2 dof).'),
                ('reinit_after_rejects', 'Restart the track after this many rejections.'),
                ('reacquire_after_misses', 'After this many images without the target, a '
                 'rejected detection restarts the track at once.'),
                ('camera_yaw_offset_rad', 'Camera yaw relative to base_link (calibration).'),
                ('range_scale', 'Scan range scale bias (measured / true; calibration).')):
            params[name] = declare(self, name, getattr(d, name), desc)
        self.step = TrackerStep.from_params(self.map, params)
        self.period_s = self.step.publish_period_s
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Lively: the planner counts the target as lost within the lease of this death.
        self.pub_estimate = self.create_publisher(RosOdometry, '/target/estimate',
                                                  LIVELY_COMMAND_QOS)
        self.pub_detected = self.create_publisher(RosBool, '/target/detected', COMMAND_QOS)
        self.create_subscription(RosPoseWithCovarianceStamped, '/observer/pose',
                                 self._on_pose, COMMAND_QOS)
        self.create_subscription(RosImage, '/observer/camera/image_raw', self._on_image,
                                 SENSOR_QOS)
        self.create_subscription(RosLaserScan, '/observer/camera/scan', self._on_scan,
                                 SENSOR_QOS)
        self.create_timer(self.period_s, self._publish_prediction)

    @property
    def tracker(self):
        """Return the step's TargetTracker."""
        return self.step.tracker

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

    def _on_pose(self, msg: RosPoseWithCovarianceStamped) -> None:
        if msg.header.frame_id != 'map':
            warn_throttled(self, f'/observer/pose: frame_id {msg.header.frame_id!r}, '
                           'expected map; dropped')
            return
        try:
            belief = pose_belief_from_ros(msg)
        except ValueError as exc:
            warn_throttled(self, f'/observer/pose: {exc}; dropped')
            return
        if not self.camera.in_future(belief.t_s, '/observer/pose'):
            self.step.on_pose(belief)

    def _on_image(self, msg: RosImage) -> None:
        checked = self.camera.image(msg)
        if checked is not None:
            self._publish(self.step.on_image(*checked))

    def _on_scan(self, msg: RosLaserScan) -> None:
        checked = self.camera.scan(msg)
        if checked is not None:
            self._publish(self.step.on_scan(*checked))

    def _publish(self, problems: list[str]) -> None:
        """Publish each processed frame's estimate and detected flag; warn about drops."""
        for problem in problems:
            if problem:
                warn_throttled(self, problem, key=problem)
        for out in self.step.outputs:
            if out.state is not None:
                self.pub_estimate.publish(track_to_ros(out.state))
            self.pub_detected.publish(detected_to_ros(out.detected))

    def _publish_prediction(self) -> None:
        state = self.step.prediction(self.get_clock().now().nanoseconds * 1e-9)
        if state is not None:
            self.pub_estimate.publish(track_to_ros(state))


def main(args=None) -> int:
    """Run tracker_node."""
    return spin_node(TrackerNode, args)


if __name__ == '__main__':
    main()
