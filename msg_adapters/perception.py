"""Camera image, scan, pose belief and target track <-> ROS messages."""

from __future__ import annotations

import array
import math

from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.geometry import (covariance3_from_ros6, covariance3_to_ros6,
                                   pose2d_from_ros, pose2d_to_ros, time_from_ros,
                                   time_to_ros)
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from std_msgs.msg import Bool as RosBool
from tracker_planner.perception.localizer import PoseBelief
from tracker_planner.perception.target_tracker import TrackState

#: Largest |coordinate| (m) accepted from a message; beyond it the data is nonsense.
MAX_ABS_M = 1e5


def image_to_ros(image: np.ndarray, t_s: float, frame_id: str) -> RosImage:
    """H x W x 3 uint8 array to an rgb8 sensor_msgs/Image."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    msg = RosImage()
    msg.header.stamp = time_to_ros(t_s)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = 'rgb8'
    msg.is_bigendian = 0
    msg.step = 3 * msg.width
    msg.data = img.tobytes()
    return msg


def image_from_ros(msg: RosImage) -> np.ndarray:
    """
    Return an rgb8 sensor_msgs/Image as an H x W x 3 uint8 array (a copy).

    Raises ValueError for empty images, other encodings or inconsistent sizes.
    """
    if msg.encoding != 'rgb8':
        raise ValueError(f'encoding {msg.encoding!r}, expected rgb8')
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        raise ValueError(f'empty image ({w} x {h})')
    if step < 3 * w or len(msg.data) < step * h:
        raise ValueError(f'{len(msg.data)} data bytes, step {step}, do not fit {w} x {h} rgb8')
    buf = np.frombuffer(bytes(msg.data[:step * h]), dtype=np.uint8).reshape(h, step)
    return buf[:, :3 * w].reshape(h, w, 3).copy()


def scan_to_ros(ranges_m: np.ndarray, t_s: float, frame_id: str, range_min_m: float,
                range_max_m: float) -> RosLaserScan:
    """Scan ranges (beam i at -pi + pi/W + i*2pi/W) to sensor_msgs/LaserScan."""
    r = np.asarray(ranges_m, dtype=float)
    w = len(r)
    msg = RosLaserScan()
    msg.header.stamp = time_to_ros(t_s)
    msg.header.frame_id = frame_id
    msg.angle_min = -math.pi + math.pi / w
    msg.angle_increment = 2 * math.pi / w
    msg.angle_max = msg.angle_min + (w - 1) * msg.angle_increment
    msg.range_min = float(range_min_m)
    msg.range_max = float(range_max_m) if math.isfinite(range_max_m) else float('inf')
    # float32 bytes straight into the array.array the field stores (no 720-float list).
    msg.ranges = array.array('f', r.astype(np.float32).tobytes())
    return msg


def scan_from_ros(msg: RosLaserScan, width: int) -> np.ndarray:
    """
    Return the ranges of a panoramic LaserScan with ``width`` beams, shape (W,).

    NaN (invalid) becomes +inf; raises ValueError when the beam layout differs
    from the camera contract.
    """
    r = np.asarray(msg.ranges, dtype=float)
    if len(r) != width:
        raise ValueError(f'{len(r)} beams, expected {width}')
    if not (math.isclose(msg.angle_increment, 2 * math.pi / width, rel_tol=1e-4)
            and math.isclose(msg.angle_min, -math.pi + math.pi / width, abs_tol=1e-4)):
        raise ValueError(f'beam layout angle_min {msg.angle_min:g}, increment '
                         f'{msg.angle_increment:g} is not the panoramic contract')
    r = np.where(np.isnan(r) | (r < 0), np.inf, r)
    return r


def pose_belief_to_ros(belief: PoseBelief, frame_id: str = 'map') -> RosPoseWithCovarianceStamped:
    """Convert a PoseBelief to geometry_msgs/PoseWithCovarianceStamped."""
    msg = RosPoseWithCovarianceStamped()
    msg.header.stamp = time_to_ros(max(belief.t_s, 0.0))
    msg.header.frame_id = frame_id
    msg.pose.pose = pose2d_to_ros(belief.pose)
    msg.pose.covariance = covariance3_to_ros6(belief.cov)
    return msg


def pose_belief_from_ros(msg: RosPoseWithCovarianceStamped) -> PoseBelief:
    """
    Return a PoseWithCovarianceStamped as a PoseBelief.

    Raises ValueError for non-finite or huge values and negative variances.
    """
    p = pose2d_from_ros(msg.pose.pose)
    cov = covariance3_from_ros6(msg.pose.covariance)
    values = [p.x_m, p.y_m, p.yaw_rad] + [v for row in cov for v in row]
    if not all(math.isfinite(v) for v in values):
        raise ValueError('non-finite pose or covariance')
    if max(abs(p.x_m), abs(p.y_m)) > MAX_ABS_M:
        raise ValueError(f'position ({p.x_m:g}, {p.y_m:g}) out of range')
    if any(cov[i][i] < 0 for i in range(3)) or max(abs(v) for row in cov for v in row) > 1e6:
        raise ValueError('covariance with a negative or huge (> 1e6) entry')
    return PoseBelief(time_from_ros(msg.header.stamp), (p.x_m, p.y_m, p.yaw_rad),
                      tuple(tuple(row) for row in cov))


def track_to_ros(state: TrackState, frame_id: str = 'map',
                 child_frame_id: str = 'target/base_link') -> RosOdometry:
    """
    Target track to nav_msgs/Odometry.

    Pose: position (x, y), yaw = heading of the estimated velocity, with the
    position covariance and a yaw variance from the velocity covariance.  Twist
    in ``child_frame_id`` (aligned with that heading): linear.x = speed,
    linear.y = 0, with the velocity covariance rotated into that frame.
    """
    m, p = state.mean_array(), state.cov_array()
    vx, vy = m[2], m[3]
    speed = math.hypot(vx, vy)
    yaw = math.atan2(vy, vx) if speed > 1e-9 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])           # map -> heading frame
    v_cov = rot @ p[2:, 2:] @ rot.T
    yaw_var = min(float(v_cov[1, 1]) / max(speed, 1e-3) ** 2, math.pi ** 2)
    pose_cov = [[p[0, 0], p[0, 1], 0.0], [p[1, 0], p[1, 1], 0.0], [0.0, 0.0, yaw_var]]
    twist_cov = [[v_cov[0, 0], v_cov[0, 1], 0.0], [v_cov[1, 0], v_cov[1, 1], 0.0],
                 [0.0, 0.0, 1e6]]
    msg = RosOdometry()
    msg.header.stamp = time_to_ros(max(state.t_s, 0.0))
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(m[0])
    msg.pose.pose.position.y = float(m[1])
    msg.pose.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.pose.orientation.w = math.cos(yaw / 2)
    msg.pose.covariance = covariance3_to_ros6(pose_cov)
    msg.twist.twist.linear.x = float(speed)
    msg.twist.covariance = covariance3_to_ros6(twist_cov)
    return msg


def track_from_ros(msg: RosOdometry) -> tuple[float, np.ndarray, np.ndarray]:
    """
    Return (stamp s, mean (x, y, vx, vy) in map, position 2x2 covariance) of a track.

    The inverse of ``track_to_ros`` for the mean (velocity rotated back to map).
    """
    p = pose2d_from_ros(msg.pose.pose)
    t = msg.twist.twist
    c, s = math.cos(p.yaw_rad), math.sin(p.yaw_rad)
    v = (c * t.linear.x - s * t.linear.y, s * t.linear.x + c * t.linear.y)
    cov = np.asarray(covariance3_from_ros6(msg.pose.covariance))[:2, :2]
    return time_from_ros(msg.header.stamp), np.array([p.x_m, p.y_m, v[0], v[1]]), cov


def detected_to_ros(detected: bool) -> RosBool:
    """Return a std_msgs/Bool."""
    return RosBool(data=bool(detected))
