"""localizer_node, tracker_node and calibration_node under a private executor."""

import math

from conftest import frame, spin_for, spin_until
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.geometry import odometry_to_ros, time_to_ros
from msg_adapters.perception import image_to_ros, scan_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from std_msgs.msg import Bool as RosBool
from tracker_planner.nodes import calibration_node, localizer_node, tracker_node
from tracker_planner.nodes import common
from tracker_planner.nodes.common import COMMAND_QOS, LIVELY_COMMAND_QOS, SENSOR_QOS
from tracker_planner.pose import Pose2D, Twist2D
import yaml

OBSERVER = (6.0, 4.6, 0.4)        # true pose; the scenario start is (1.5, 1.2, 0)
TARGET = (8.0, 6.5)


class Feeder(Node):
    """Publishes synthetic sensor data and records the perception outputs."""

    def __init__(self, **kw):
        super().__init__('perception_feeder', **kw)
        self.odom = self.create_publisher(RosOdometry, '/observer/odom', SENSOR_QOS)
        self.image = self.create_publisher(RosImage, '/observer/camera/image_raw', SENSOR_QOS)
        self.scan = self.create_publisher(RosLaserScan, '/observer/camera/scan', SENSOR_QOS)
        self.pose_pub = self.create_publisher(RosPoseWithCovarianceStamped, '/observer/pose',
                                              LIVELY_COMMAND_QOS)
        self.poses, self.estimates, self.detected = [], [], []
        self.create_subscription(RosPoseWithCovarianceStamped, '/observer/pose',
                                 self.poses.append, COMMAND_QOS)
        self.create_subscription(RosOdometry, '/target/estimate', self.estimates.append,
                                 COMMAND_QOS)
        self.create_subscription(RosBool, '/target/detected', self.detected.append,
                                 COMMAND_QOS)

    def now_s(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def send(self, t_s, odom_pose, true_pose, target=TARGET, offset_rad=0.0, seed=0):
        self.odom.publish(odometry_to_ros(t_s, 'observer/odom', 'observer/base_link',
                                          Pose2D(*odom_pose), Twist2D()))
        image, ranges = frame(true_pose, target=target, offset_rad=offset_rad, seed=seed)
        self.image.publish(image_to_ros(image, t_s, 'observer/camera'))
        self.scan.publish(scan_to_ros(ranges, t_s, 'observer/camera', 0.3, 6.0))


@pytest.fixture
def nodes(ros_context):
    made = []

    def make(cls, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = cls(context=ros_context, parameter_overrides=overrides)
        made.append(node)
        return node
    executor = SingleThreadedExecutor(context=ros_context)
    yield make, executor
    executor.shutdown()
    for n in made:
        n.destroy_node()


def test_localizer_and_tracker_follow_synthetic_frames(nodes):
    make, ex = nodes
    # Started 0.3 m and 3 deg away from the truth (not at the scenario start).
    loc = make(localizer_node.LocalizerNode, initial_x_m=5.8, initial_y_m=4.8,
               initial_yaw_rad=0.35, initial_sigma_xy_m=0.3)
    assert loc.localizer.belief.mean == (5.8, 4.8, 0.35)
    trk = make(tracker_node.TrackerNode)
    feed = make(Feeder)
    for n in (loc, trk, feed):
        ex.add_node(n)
    assert spin_until(ex, lambda: feed.image.get_subscription_count() >= 2
                      and feed.odom.get_subscription_count() >= 1, timeout_s=20.0)
    assert spin_until(ex, lambda: len(feed.poses) >= 3, timeout_s=20.0)
    assert feed.poses[-1].header.frame_id == 'map'

    def fed_enough():
        feed.send(feed.now_s(), (0.0, 0.0, 0.0), OBSERVER, seed=len(feed.estimates))
        spin_for(ex, 0.1)
        return len(feed.estimates) >= 15 and any(d.data for d in feed.detected)
    assert spin_until(ex, fed_enough, 40.0)
    p = feed.poses[-1].pose.pose.position
    assert math.hypot(p.x - OBSERVER[0], p.y - OBSERVER[1]) < 0.05
    est = feed.estimates[-1]
    assert est.header.frame_id == 'map'
    q = est.pose.pose.position
    assert math.hypot(q.x - TARGET[0], q.y - TARGET[1]) < 0.1
    assert est.pose.covariance[0] > 0 and est.twist.covariance[0] > 0
    assert feed.detected[-1].data is True


def test_bad_data_is_dropped_with_a_warning(nodes, monkeypatch):
    warnings = []
    for mod in (localizer_node, tracker_node, common):
        monkeypatch.setattr(mod, 'warn_throttled',
                            lambda node, msg, key=None: warnings.append((node.get_name(), msg)))
    make, ex = nodes
    loc = make(localizer_node.LocalizerNode)
    trk = make(tracker_node.TrackerNode)
    feed = make(Feeder)
    for n in (loc, trk, feed):
        ex.add_node(n)
    assert spin_until(ex, lambda: feed.image.get_subscription_count() >= 2
                      and feed.pose_pub.get_subscription_count() >= 1, timeout_s=20.0)

    def publish_bad():
        # Sent again on every poll: sensor topics are best effort.
        t = feed.now_s()
        good = image_to_ros(np.zeros((32, 720, 3), np.uint8), t, 'observer/camera')
        feed.image.publish(RosImage(header=good.header, height=0, width=0, encoding='rgb8',
                                    step=0, data=b''))
        m = image_to_ros(np.zeros((32, 720, 3), np.uint8), t, 'observer/camera')
        m.encoding = 'bgr8'
        feed.image.publish(m)
        feed.image.publish(image_to_ros(np.zeros((10, 100, 3), np.uint8), t, 'observer/camera'))
        feed.image.publish(image_to_ros(np.zeros((32, 720, 3), np.uint8), t, 'wrong_frame'))
        feed.odom.publish(odometry_to_ros(t, 'observer/odom', 'observer/base_link',
                                          Pose2D(float('nan'), 0.0, 0.0), Twist2D()))
        nan_pose = RosPoseWithCovarianceStamped()
        nan_pose.header.frame_id = 'map'
        nan_pose.header.stamp = time_to_ros(t)
        nan_pose.pose.pose.position.x = float('nan')
        feed.pose_pub.publish(nan_pose)
        wrong = RosPoseWithCovarianceStamped()
        wrong.header.frame_id = 'odom'
        feed.pose_pub.publish(wrong)
        feed.scan.publish(scan_to_ros(np.ones(100), t, 'observer/camera', 0.3, 6.0))
        future = odometry_to_ros(t + 3600.0, 'observer/odom', 'observer/base_link',
                                 Pose2D(0.0, 0.0, 0.0), Twist2D())
        feed.odom.publish(future)

    def all_warned():
        publish_bad()
        spin_for(ex, 0.05)
        text = ' | '.join(m for _, m in warnings)
        return all(s in text for s in ('empty image', 'bgr8', 'size 100 x 10', 'wrong_frame',
                                       'non-finite', '/observer/pose: dropped: non-finite',
                                       "frame_id 'odom'", '100 beams',
                                       'ahead of the clock'))
    assert spin_until(ex, all_warned, timeout_s=20.0), warnings
    # Still running: good data after the bad is processed.
    n_before = len(feed.estimates)

    def recovered():
        feed.send(feed.now_s(), (0.0, 0.0, 0.0), (1.5, 1.2, 0.0), target=(3.5, 1.2))
        spin_for(ex, 0.1)
        return len(feed.estimates) > n_before + 3
    assert spin_until(ex, recovered, 30.0)
    # The +1 h odometry was not taken: good odometry is still accepted.
    assert abs(loc.localizer.belief.t_s - feed.now_s()) < 5.0
    assert all(math.isfinite(v) for v in loc.localizer.belief.mean)


def test_calibration_spin_sets_parameters_and_writes_yaml(nodes, tmp_path):
    make, ex = nodes
    out = tmp_path / 'calib' / 'camera.yaml'
    loc = make(localizer_node.LocalizerNode)
    trk = make(tracker_node.TrackerNode)
    cal = make(calibration_node.CalibrationNode, output_path=str(out), spin_turns=1.0,
               spin_rate_radps=0.8)
    feed = make(Feeder)
    cmds = []
    from geometry_msgs.msg import Twist as RosTwist
    feed.create_subscription(RosTwist, '/observer/calibration/cmd_vel', cmds.append,
                             COMMAND_QOS)
    for n in (loc, trk, cal, feed):
        ex.add_node(n)
    assert spin_until(ex, lambda: feed.image.get_subscription_count() >= 3, timeout_s=20.0)
    offset = math.radians(3.0)
    t0, k = feed.now_s() - 12.0, 0      # a past spin, so no stamp is ahead of the clock

    def spun():
        nonlocal k
        yaw = 0.8 * 0.4 * k
        t = t0 + 0.4 * k
        feed.send(t, (1.5, 1.2, yaw), (1.5, 1.2, yaw), target=(3.5, 1.2),
                  offset_rad=offset, seed=k)
        k += 1
        spin_for(ex, 0.03)
        return cal.phase in ('applying', 'done')
    assert spin_until(ex, spun, 60.0), (cal.phase, len(cal.samples), len(cal.odom), k)
    assert spin_until(ex, lambda: cal.phase == 'done', 30.0), (cal.phase, cal.applied)
    assert cal.applied == {'tracker_node', 'localizer_node'}
    # Calibrated: no more sensor subscriptions (no wake-ups for every image).
    assert not {s.topic_name for s in cal.subscriptions} & {
        '/observer/camera/image_raw', '/observer/camera/scan', '/observer/odom'}
    for node in (loc, trk):
        got = node.get_parameter('camera_yaw_offset_rad').value
        assert math.degrees(got) == pytest.approx(3.0, abs=0.2)
        assert node.get_parameter('range_scale').value == pytest.approx(1.0, abs=0.01)
    assert loc.localizer.config.camera_yaw_offset_rad == pytest.approx(offset, abs=0.004)
    assert trk.tracker.config.camera_yaw_offset_rad == pytest.approx(offset, abs=0.004)
    data = yaml.safe_load(out.read_text())
    assert data['tracker_node']['ros__parameters']['camera_yaw_offset_rad'] == \
        pytest.approx(offset, abs=0.004)
    assert any(c.angular.z > 0 for c in cmds)
    assert spin_until(ex, lambda: cmds[-1].angular.z == 0.0, timeout_s=20.0)


def test_calibration_parameters_validated(nodes):
    make, ex = nodes
    loc = make(localizer_node.LocalizerNode)
    res = loc.set_parameters([Parameter('range_scale', value=-1.0)])
    assert not res[0].successful
    res = loc.set_parameters([Parameter('camera_yaw_offset_rad', value=0.01)])
    assert res[0].successful and loc.localizer.config.camera_yaw_offset_rad == 0.01
