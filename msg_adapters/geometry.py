"""Poses, twists, odometry and time stamps."""

from __future__ import annotations

import math
from typing import Optional, Sequence

from builtin_interfaces.msg import Time as RosTime
from geometry_msgs.msg import Pose as RosPose
from geometry_msgs.msg import Quaternion as RosQuaternion
from geometry_msgs.msg import Twist as RosTwist
from nav_msgs.msg import Odometry as RosOdometry

from tracker_planner.pose import Pose2D, Twist2D


def time_to_ros(t_s: float) -> RosTime:
    """Seconds (>= 0) to builtin_interfaces/Time."""
    ns = int(round(t_s * 1e9))
    return RosTime(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_from_ros(stamp: RosTime) -> float:
    """builtin_interfaces/Time to seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_to_quaternion(yaw_rad: float) -> RosQuaternion:
    """Return the quaternion of a rotation about +z by yaw."""
    return RosQuaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))


def yaw_from_quaternion(q: RosQuaternion) -> float:
    """Return the yaw of a quaternion (its rotation about +z), in [-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose2d_to_ros(pose: Pose2D) -> RosPose:
    """Pose2D to geometry_msgs/Pose (z = 0)."""
    msg = RosPose()
    msg.position.x = float(pose.x_m)
    msg.position.y = float(pose.y_m)
    msg.orientation = yaw_to_quaternion(pose.yaw_rad)
    return msg


def pose2d_from_ros(msg: RosPose) -> Pose2D:
    """geometry_msgs/Pose to Pose2D (drops z, roll and pitch)."""
    return Pose2D(msg.position.x, msg.position.y, yaw_from_quaternion(msg.orientation))


def twist2d_to_ros(twist: Twist2D) -> RosTwist:
    """Twist2D to geometry_msgs/Twist (linear.x, angular.z)."""
    msg = RosTwist()
    msg.linear.x = float(twist.v_mps)
    msg.angular.z = float(twist.omega_radps)
    return msg


def twist2d_from_ros(msg: RosTwist) -> Twist2D:
    """geometry_msgs/Twist to Twist2D (linear.x, angular.z)."""
    return Twist2D(msg.linear.x, msg.angular.z)


def covariance3_to_ros6(cov3: Optional[Sequence[Sequence[float]]]) -> list[float]:
    """
    Convert a 3x3 (x, y, yaw) covariance into the row-major 6x6 ROS layout.

    z, roll and pitch get a large variance (1e6) since they are not estimated.
    """
    out = [0.0] * 36
    for i in (2, 3, 4):
        out[i * 6 + i] = 1e6
    if cov3 is None:
        return out
    idx = (0, 1, 5)
    for a in range(3):
        for b in range(3):
            out[idx[a] * 6 + idx[b]] = float(cov3[a][b])
    return out


def covariance3_from_ros6(cov6: Sequence[float]) -> list[list[float]]:
    """Return the (x, y, yaw) block of a row-major 6x6 ROS covariance."""
    idx = (0, 1, 5)
    return [[float(cov6[idx[a] * 6 + idx[b]]) for b in range(3)] for a in range(3)]


def odometry_to_ros(t_s: float, frame_id: str, child_frame_id: str, pose: Pose2D,
                    twist: Twist2D, pose_cov3=None, twist_cov3=None) -> RosOdometry:
    """Build nav_msgs/Odometry from a planar pose and body twist."""
    msg = RosOdometry()
    msg.header.stamp = time_to_ros(t_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose = pose2d_to_ros(pose)
    msg.pose.covariance = covariance3_to_ros6(pose_cov3)
    msg.twist.twist = twist2d_to_ros(twist)
    msg.twist.covariance = covariance3_to_ros6(twist_cov3)
    return msg


def odometry_from_ros(msg: RosOdometry) -> tuple[float, Pose2D, Twist2D]:
    """nav_msgs/Odometry to (stamp seconds, pose, body twist)."""
    return (time_from_ros(msg.header.stamp), pose2d_from_ros(msg.pose.pose),
            twist2d_from_ros(msg.twist.twist))
