"""Round trips of the shared geometry adapters (time, yaw, pose, twist, odometry)."""

import math

from msg_adapters.geometry import (covariance3_from_ros6, covariance3_to_ros6,
                                   odometry_from_ros, odometry_to_ros, pose2d_from_ros,
                                   pose2d_to_ros, time_from_ros, time_to_ros,
                                   twist2d_from_ros, twist2d_to_ros, yaw_from_quaternion,
                                   yaw_to_quaternion)
import pytest
from tracker_planner.pose import Pose2D, Twist2D, wrap_angle


@pytest.mark.parametrize('t', [0.0, 1e-9, 0.5, 12.345678901, 1e6 + 0.25])
def test_time_round_trip(t):
    stamp = time_to_ros(t)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert time_from_ros(stamp) == pytest.approx(t, abs=1e-9)


@pytest.mark.parametrize('yaw', [-3.1, -1.0, 0.0, 0.3, 1.57, 3.1])
def test_yaw_round_trip(yaw):
    assert yaw_from_quaternion(yaw_to_quaternion(yaw)) == pytest.approx(yaw, abs=1e-12)


def test_pose_and_twist_round_trip():
    pose = Pose2D(1.5, -2.25, 0.7)
    back = pose2d_from_ros(pose2d_to_ros(pose))
    assert (back.x_m, back.y_m, back.yaw_rad) == pytest.approx((1.5, -2.25, 0.7))
    twist = Twist2D(0.4, -0.2)
    assert twist2d_from_ros(twist2d_to_ros(twist)) == twist


def test_covariance_layout():
    cov = [[0.1, 0.01, 0.002], [0.01, 0.2, 0.003], [0.002, 0.003, 0.05]]
    flat = covariance3_to_ros6(cov)
    assert len(flat) == 36
    assert flat[0] == 0.1 and flat[7] == 0.2 and flat[35] == 0.05 and flat[5] == 0.002
    assert flat[14] == 1e6
    assert covariance3_from_ros6(flat) == cov


def test_odometry_round_trip():
    msg = odometry_to_ros(3.25, 'observer/odom', 'observer/base_link', Pose2D(1.0, 2.0, -0.5),
                          Twist2D(0.3, 0.1), pose_cov3=[[1, 0, 0], [0, 2, 0], [0, 0, 3]])
    assert msg.header.frame_id == 'observer/odom'
    assert msg.child_frame_id == 'observer/base_link'
    t, pose, twist = odometry_from_ros(msg)
    assert t == pytest.approx(3.25)
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((1.0, 2.0, -0.5))
    assert twist == Twist2D(0.3, 0.1)


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
