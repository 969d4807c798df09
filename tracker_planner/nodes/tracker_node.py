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

A team scenario (``observers:``): it reads every member's camera
(``/<name>/camera/image_raw`` and ``scan``, frame ``<name>/camera``) with that member's
``/<name>/pose`` and fuses the frames of one stamp into one estimate
(``TrackerStep.on_views``); /target/detected is true when any camera sees the target.

The pose-by-stamp lookup and the filter are ``tracker_planner.loop.perception.
TrackerStep``'s, which ``evaluate`` runs too; the node converts messages, calls the
step and publishes.
"""

from __future__ import annotations

from dataclasses import replace
import sys

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.perception import detected_to_ros, pose_belief_from_ros, track_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Bool as RosBool
from tracker_planner.cli import command
from tracker_planner.loop.perception import TrackerStep
from tracker_planner.nodes.common import (accept_calibration, CameraSettings, COMMAND_QOS,
                                          declare, declare_config, declare_scenario, decode,
                                          LIVELY_COMMAND_QOS, now_s, spin_node, subscribe_camera,
                                          warn_throttled)
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import TrackerConfig


class TrackerNode(Node):
    """Constant-velocity Kalman tracking of the target seen by the panoramic camera."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('tracker_node', **node_kwargs)
        self.scenario = declare_scenario(self, 'target radius, the observer team')
        self.map = PerceptionMap.from_scenario(self.scenario)
        params = {
            'publish_period_s': declare(self, 'publish_period_s', 0.05,
                                        'Period of the predicted /target/estimate when no '
                                        'image was processed for as long (s).'),
            'max_pose_age_s': declare(self, 'max_pose_age_s', 0.5,
                                      'Largest |image stamp - pose stamp| accepted (s).')}
        params.update(declare_config(
            self, TrackerConfig, defaults={'target_radius_m': 0.0},
            descriptions={'target_radius_m': 'Target radius (m); 0 takes the scenario value.'}))
        self.step = TrackerStep.from_params(self.map, params)
        self.period_s = self.step.publish_period_s
        accept_calibration(self, lambda changes: self.step.set_calibration(**changes))
        # Lively: the planner counts the target as lost within the lease of this death.
        self.pub_estimate = self.create_publisher(RosOdometry, '/target/estimate',
                                                  LIVELY_COMMAND_QOS)
        self.pub_detected = self.create_publisher(RosBool, '/target/detected', COMMAND_QOS)
        #: The observers whose cameras are fused (a single observer: ``observer``).
        self.members = self.scenario.team_names
        for i, name in enumerate(self.members):
            self.create_subscription(RosPoseWithCovarianceStamped, f'/{name}/pose',
                                     lambda m, i=i: self._on_pose(m, i), COMMAND_QOS)
        # After the other inputs: the executor takes a stamp's odometry and pose first.
        if len(self.members) == 1:
            (name,) = self.members
            settings = CameraSettings(**declare_config(self, CameraSettings))
            if name != 'observer':  # a team of one: its own namespace and frame
                settings = replace(settings, camera_frame=f'{name}/camera')
            self.camera = subscribe_camera(self, self._process, name, settings)
        else:
            # A team: every member's camera (its own frame), the frames of one stamp fused.
            settings = CameraSettings(**declare_config(self, CameraSettings,
                                                       skip=('camera_frame',)),
                                      camera_frame='')
            self.cameras = [subscribe_camera(
                self, lambda t, im, r, i=i: self._process_view(i, t, im, r), name,
                replace(settings, camera_frame=f'{name}/camera'))
                for i, name in enumerate(self.members)]
            self.camera = self.cameras[0]
        self.create_timer(self.period_s, self._publish_prediction)

    @property
    def tracker(self):
        """Return the step's TargetTracker."""
        return self.step.tracker

    def _on_pose(self, msg: RosPoseWithCovarianceStamped, member: int = 0) -> None:
        topic = f'/{self.members[member]}/pose'
        belief = decode(self, topic, msg, pose_belief_from_ros, 'map')
        if belief is not None and not self.camera.in_future(belief.t_s, topic):
            self.step.on_pose(belief, member)

    def _process(self, t_s: float, image: np.ndarray, ranges) -> None:
        self._publish(*self.step.on_frame(t_s, image, ranges))

    def _process_view(self, member: int, t_s: float, image: np.ndarray, ranges) -> None:
        for out, problem in self.step.on_view(member, len(self.members), t_s, image, ranges):
            self._publish(out, problem)

    def _publish(self, out, problem: str) -> None:
        if out is None:
            warn_throttled(self, problem, key=problem)
            return
        if out.state is not None:
            self.pub_estimate.publish(track_to_ros(out.state))
        self.pub_detected.publish(detected_to_ros(out.detected))

    def _publish_prediction(self) -> None:
        state = self.step.prediction(now_s(self))
        if state is not None:
            self.pub_estimate.publish(track_to_ros(state))


@command
def main(args=None) -> int:
    """Run tracker_node."""
    return spin_node(TrackerNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``tracker_node: error``.
    from tracker_planner.nodes.tracker_node import main as _main
    sys.exit(_main())
