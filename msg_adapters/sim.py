"""
Simulator <-> ROS messages: /clock, camera frames, ground truth, odometry, drive commands.

The image and scan layouts are the camera contract of HELPERS.md; the rgb8 image
and panoramic LaserScan conversions themselves live in ``msg_adapters.perception``
(issue 5) and are reused here, so both sides share one implementation.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.geometry import odometry_to_ros, time_from_ros, time_to_ros
from msg_adapters.perception import image_from_ros, image_to_ros, scan_from_ros, scan_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from rosgraph_msgs.msg import Clock as RosClock
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from sim_world.camera import CameraFrame
from sim_world.world import RobotState
from tracker_planner.pose import Pose2D, Twist2D

__all__ = ['camera_frame_to_ros', 'clock_from_ros', 'clock_to_ros', 'drive_command_from_ros',
           'drive_command_to_ros', 'fill_odometry_ros', 'odometry_message',
           'ground_truth_to_ros', 'image_from_ros', 'image_to_ros', 'sim_odometry_to_ros',
           'scan_from_ros', 'scan_to_ros', 'scan_ranges_from_ros']

#: Largest |speed| (m/s) or |steer rate| (rad/s) accepted in a drive command.
MAX_COMMAND = 100.0


def clock_to_ros(t_s: float) -> RosClock:
    """Sim time (s, >= 0) to rosgraph_msgs/Clock."""
    return RosClock(clock=time_to_ros(t_s))


def clock_from_ros(msg: RosClock) -> float:
    """rosgraph_msgs/Clock to seconds."""
    return time_from_ros(msg.clock)


def camera_frame_to_ros(frame: CameraFrame, t_s: float, frame_id: str, range_min_m: float,
                        range_max_m: float) -> tuple[RosImage, RosLaserScan]:
    """
    Return (rgb8 Image, LaserScan) of one camera frame, both stamped t_s in frame_id.

    The scan's beam i is image column W-1-i (``CameraFrame.scan_ranges``).
    """
    image = image_to_ros(frame.image, t_s, frame_id)
    scan = scan_to_ros(frame.scan_ranges(), t_s, frame_id, range_min_m, range_max_m)
    return image, scan


def scan_ranges_from_ros(msg: RosLaserScan, width: int) -> np.ndarray:
    """Return a panoramic scan's ranges per *image column* (the inverse of the layout)."""
    return scan_from_ros(msg, width)[::-1].copy()


def ground_truth_to_ros(state: RobotState, t_s: float, robot: str) -> RosOdometry:
    """
    Return a robot's true state as nav_msgs/Odometry in ``map``, child ``<robot>/base_link``.

    The twist is (drive speed, steering rate) in the body frame; covariances are zero.
    """
    msg = odometry_to_ros(t_s, 'map', f'{robot}/base_link',
                          Pose2D(state.x_m, state.y_m, state.yaw_rad),
                          Twist2D(state.speed_mps, state.steer_rate_radps))
    msg.pose.covariance = [0.0] * 36
    msg.twist.covariance = [0.0] * 36
    return msg


def sim_odometry_to_ros(pose: Pose2D, twist: Twist2D, t_s: float, robot: str,
                        pose_cov3: Optional[Sequence[Sequence[float]]] = None,
                        twist_cov3: Optional[Sequence[Sequence[float]]] = None) -> RosOdometry:
    """Return wheel odometry as nav_msgs/Odometry ``<robot>/odom`` -> ``<robot>/base_link``."""
    return odometry_to_ros(t_s, f'{robot}/odom', f'{robot}/base_link', pose, twist,
                           pose_cov3, twist_cov3)


def odometry_message(frame_id: str, child_frame_id: str) -> RosOdometry:
    """Return an empty nav_msgs/Odometry with its frames set, for :func:`fill_odometry_ros`."""
    msg = odometry_to_ros(0.0, frame_id, child_frame_id, Pose2D(0.0, 0.0, 0.0), Twist2D())
    return msg


def fill_odometry_ros(msg: RosOdometry, t_s: float, pose: Pose2D, twist: Twist2D,
                      pose_cov3: Optional[Sequence[Sequence[float]]] = None) -> RosOdometry:
    """
    Overwrite stamp, pose, twist (and the pose covariance's x, y, yaw block) in place.

    The same result as :func:`msg_adapters.geometry.odometry_to_ros` for the same
    frames, about 20 times cheaper: sim_node reuses one message per topic.
    """
    ns = int(round(t_s * 1e9))
    msg.header.stamp.sec = ns // 1_000_000_000
    msg.header.stamp.nanosec = ns % 1_000_000_000
    p = msg.pose.pose
    p.position.x = float(pose.x_m)
    p.position.y = float(pose.y_m)
    p.orientation.z = math.sin(pose.yaw_rad / 2)
    p.orientation.w = math.cos(pose.yaw_rad / 2)
    msg.twist.twist.linear.x = float(twist.v_mps)
    msg.twist.twist.angular.z = float(twist.omega_radps)
    if pose_cov3 is not None:
        cov = msg.pose.covariance
        idx = (0, 1, 5)
        for a in range(3):
            for b in range(3):
                cov[idx[a] * 6 + idx[b]] = float(pose_cov3[a][b])
    return msg


def drive_command_from_ros(msg: RosTwist) -> tuple[float, float]:
    """
    Return (speed_mps, steer_rate_radps) from a geometry_msgs/Twist (linear.x, angular.z).

    Raises ValueError for non-finite or huge values (|x| > MAX_COMMAND).
    """
    v, w = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f'non-finite command ({v}, {w})')
    if abs(v) > MAX_COMMAND or abs(w) > MAX_COMMAND:
        raise ValueError(f'command ({v:g}, {w:g}) beyond +-{MAX_COMMAND:g}')
    return v, w


def drive_command_to_ros(speed_mps: float, steer_rate_radps: float) -> RosTwist:
    """Return (speed_mps, steer_rate_radps) as geometry_msgs/Twist (linear.x, angular.z)."""
    msg = RosTwist()
    msg.linear.x = float(speed_mps)
    msg.angular.z = float(steer_rate_radps)
    return msg
