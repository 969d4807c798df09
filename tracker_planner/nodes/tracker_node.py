"""
tracker_node: the visual target tracker.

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
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.perception import detected_to_ros, pose_belief_from_ros, track_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Bool as RosBool
from tracker_planner.nodes.common import (accept_calibration, COMMAND_QOS, declare,
                                          declare_config, declare_scenario, decode, now_s,
                                          spin_node, subscribe_camera, warn_throttled)
from tracker_planner.perception.detection import detect
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import TargetTracker, TrackerConfig


class TrackerNode(Node):
    """Constant-velocity Kalman tracking of the target seen by the panoramic camera."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('tracker_node', **node_kwargs)
        self.map = PerceptionMap.from_scenario(declare_scenario(self, 'target radius'))
        self.period_s = declare(self, 'publish_period_s', 0.05,
                                'Period of the predicted /target/estimate when no image was '
                                'processed for as long (s).')
        self.max_pose_age_s = declare(self, 'max_pose_age_s', 0.5,
                                      'Largest |image stamp - pose stamp| accepted (s).')
        cfg = TrackerConfig(**declare_config(
            self, TrackerConfig, defaults={'target_radius_m': 0.0},
            descriptions={'target_radius_m': 'Target radius (m); 0 takes the scenario value.'}))
        if cfg.target_radius_m <= 0:
            cfg = replace(cfg, target_radius_m=self.map.target_radius_m)
        self.tracker = TargetTracker(cfg)
        self.radii = self.map.radii_by_label()
        self.poses: deque = deque(maxlen=200)
        accept_calibration(self, self._calibrate)
        self.pub_estimate = self.create_publisher(RosOdometry, '/target/estimate', COMMAND_QOS)
        self.pub_detected = self.create_publisher(RosBool, '/target/detected', COMMAND_QOS)
        self.create_subscription(RosPoseWithCovarianceStamped, '/observer/pose',
                                 self._on_pose, COMMAND_QOS)
        # After the other inputs: the executor takes a stamp's odometry and pose first.
        self.camera = subscribe_camera(self, self._process)
        self.create_timer(self.period_s, self._publish_prediction)

    def _calibrate(self, changes: dict) -> None:
        self.tracker.config = replace(self.tracker.config, **changes)

    def _on_pose(self, msg: RosPoseWithCovarianceStamped) -> None:
        belief = decode(self, '/observer/pose', msg, pose_belief_from_ros, 'map')
        if belief is not None and not self.camera.in_future(belief.t_s, '/observer/pose'):
            self.poses.append(belief)

    def _process(self, t_s: float, image: np.ndarray, ranges) -> None:
        if not self.poses:
            warn_throttled(self, '/observer/camera/image_raw: no /observer/pose yet; '
                           'image dropped')
            return
        pose = min(self.poses, key=lambda b: abs(b.t_s - t_s))
        if abs(pose.t_s - t_s) > self.max_pose_age_s:
            warn_throttled(self, f'/observer/camera/image_raw: no /observer/pose within '
                           f'{self.max_pose_age_s} s of the image; dropped')
            return
        if self.tracker.state is not None and t_s < self.tracker.state.t_s:
            warn_throttled(self, '/observer/camera/image_raw: stamp older than the track; '
                           'dropped')
            return
        detections = detect(image, ranges, radii_m=self.radii)
        state = self.tracker.step(t_s, detections, np.asarray(pose.mean), pose.cov_array())
        if state is not None:
            self.pub_estimate.publish(track_to_ros(state))
        self.pub_detected.publish(detected_to_ros(state is not None and state.detected))

    def _publish_prediction(self) -> None:
        now = now_s(self)
        last = self.tracker.state
        if last is None or now - last.t_s < self.period_s - 1e-9:
            return  # images keep the estimate fresh: no prediction in between
        state = self.tracker.predict_to(now)
        if state is None or state.t_s <= self.tracker.state.t_s:
            return
        self.pub_estimate.publish(track_to_ros(replace(state, detected=False)))


def main(args=None) -> int:
    """Run tracker_node."""
    return spin_node(TrackerNode, args)


if __name__ == '__main__':
    main()
