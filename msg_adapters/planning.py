"""Planner and controller messages: target belief, observer pose, decisions, diagnostics."""

from __future__ import annotations

import math
from typing import Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus
from diagnostic_msgs.msg import KeyValue as RosKeyValue
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.geometry import (covariance3_from_ros6, covariance3_to_ros6, time_from_ros,
                                   time_to_ros, yaw_from_quaternion, yaw_to_quaternion)
from nav_msgs.msg import Odometry as RosOdometry
from nav_msgs.msg import Path as RosPath
import numpy as np
from std_msgs.msg import Float64 as RosFloat64
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision

#: Coordinates beyond this magnitude (m) are treated as corrupt.
MAX_ABS_M = 1e5


def _check(values: Sequence[float], what: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'non-finite {what}')
    if max(abs(v) for v in values) > MAX_ABS_M:
        raise ValueError(f'{what} out of range (|value| > {MAX_ABS_M:g})')


def belief_to_ros(belief: TargetBelief, frame_id: str = 'map',
                  child_frame_id: str = 'target/base_link') -> RosOdometry:
    """
    Convert a TargetBelief to nav_msgs/Odometry in the tracker's layout.

    Pose yaw = heading of the velocity; twist in the child frame aligned with it
    (linear.x = speed), velocity covariance rotated into that frame.
    """
    vx, vy = belief.velocity
    speed = math.hypot(vx, vy)
    yaw = math.atan2(vy, vx) if speed > 1e-12 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, s], [-s, c]])
    vcov = rot @ belief.velocity_cov @ rot.T
    pc = belief.position_cov
    msg = RosOdometry()
    msg.header.stamp = time_to_ros(max(belief.stamp_s, 0.0))
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(belief.position[0])
    msg.pose.pose.position.y = float(belief.position[1])
    msg.pose.pose.orientation = yaw_to_quaternion(yaw)
    msg.pose.covariance = covariance3_to_ros6([[pc[0, 0], pc[0, 1], 0.0],
                                               [pc[1, 0], pc[1, 1], 0.0], [0.0, 0.0, 1.0]])
    msg.twist.twist.linear.x = float(speed)
    msg.twist.covariance = covariance3_to_ros6([[vcov[0, 0], vcov[0, 1], 0.0],
                                                [vcov[1, 0], vcov[1, 1], 0.0],
                                                [0.0, 0.0, 1e6]])
    return msg


def belief_from_ros(msg: RosOdometry, visible: bool = True) -> TargetBelief:
    """
    nav_msgs/Odometry (map frame) to a TargetBelief; raises ValueError on bad values.

    The twist is read in the child frame whose yaw is the pose's (the tracker's
    layout) and rotated into map, with its covariance.
    """
    p = msg.pose.pose.position
    yaw = yaw_from_quaternion(msg.pose.pose.orientation)
    t = msg.twist.twist
    pc = np.asarray(covariance3_from_ros6(msg.pose.covariance))[:2, :2]
    tc = np.asarray(covariance3_from_ros6(msg.twist.covariance))[:2, :2]
    _check([p.x, p.y, yaw, t.linear.x, t.linear.y], 'pose or twist')
    if not (np.all(np.isfinite(pc)) and np.all(np.isfinite(tc))):
        raise ValueError('non-finite covariance')
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    v = rot @ np.array([t.linear.x, t.linear.y])
    return TargetBelief((p.x, p.y), (float(v[0]), float(v[1])), pc, rot @ tc @ rot.T,
                        time_from_ros(msg.header.stamp), visible)


def observer_to_ros(state: ObserverState, frame_id: str = 'map',
                    cov3: Optional[Sequence[Sequence[float]]] = None
                    ) -> RosPoseWithCovarianceStamped:
    """Convert an ObserverState to PoseWithCovarianceStamped (speed is not carried)."""
    msg = RosPoseWithCovarianceStamped()
    msg.header.stamp = time_to_ros(max(state.stamp_s, 0.0))
    msg.header.frame_id = frame_id
    msg.pose.pose.position.x = float(state.position[0])
    msg.pose.pose.position.y = float(state.position[1])
    msg.pose.pose.orientation = yaw_to_quaternion(state.yaw_rad)
    msg.pose.covariance = covariance3_to_ros6(cov3)
    return msg


def observer_from_ros(msg: RosPoseWithCovarianceStamped,
                      speed_mps: float = 0.0) -> ObserverState:
    """geometry_msgs/PoseWithCovarianceStamped to ObserverState; ValueError on bad values."""
    p = msg.pose.pose.position
    yaw = yaw_from_quaternion(msg.pose.pose.orientation)
    _check([p.x, p.y, yaw], 'pose')
    return ObserverState((p.x, p.y), yaw, speed_mps, time_from_ros(msg.header.stamp))


def goal_to_ros(decision: Decision, t_s: float, frame_id: str = 'map') -> RosPoseStamped:
    """Return the decision's goal as geometry_msgs/PoseStamped (yaw: the action heading)."""
    msg = RosPoseStamped()
    msg.header.stamp = time_to_ros(max(t_s, 0.0))
    msg.header.frame_id = frame_id
    msg.pose.position.x = float(decision.goal[0])
    msg.pose.position.y = float(decision.goal[1])
    msg.pose.orientation = yaw_to_quaternion(decision.action.heading_rad)
    return msg


def goal_from_ros(msg: RosPoseStamped) -> tuple[float, tuple[float, float], float]:
    """Return (stamp s, (x, y), yaw) of a goal; ValueError on non-finite / huge values."""
    p = msg.pose.position
    yaw = yaw_from_quaternion(msg.pose.orientation)
    _check([p.x, p.y, yaw], 'goal')
    return time_from_ros(msg.header.stamp), (p.x, p.y), yaw


def path_to_ros(points: Sequence[Sequence[float]], t_s: float,
                frame_id: str = 'map') -> RosPath:
    """Return a polyline as nav_msgs/Path (each pose's yaw points along the next leg)."""
    msg = RosPath()
    msg.header.stamp = time_to_ros(max(t_s, 0.0))
    msg.header.frame_id = frame_id
    pts = [tuple(map(float, p)) for p in points]
    for i, (x, y) in enumerate(pts):
        nxt = pts[min(i + 1, len(pts) - 1)]
        prv = pts[max(i - 1, 0)]
        a, b = ((x, y), nxt) if i + 1 < len(pts) else (prv, (x, y))
        yaw = math.atan2(b[1] - a[1], b[0] - a[0]) if a != b else 0.0
        ps = RosPoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = x, y
        ps.pose.orientation = yaw_to_quaternion(yaw)
        msg.poses.append(ps)
    return msg


def path_from_ros(msg: RosPath) -> list[tuple[float, float]]:
    """Return the (x, y) points of a nav_msgs/Path."""
    return [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]


def score_to_ros(score: float) -> RosFloat64:
    """Return the chosen action's score as std_msgs/Float64."""
    return RosFloat64(data=float(score))


def diagnostics_to_ros(t_s: float, strategy: str, score_name: str, score: float,
                       decision_time_s: float, n_candidates: int,
                       name: str = 'planner_node: decision',
                       target_seen: Optional[bool] = None) -> RosDiagnosticArray:
    """
    Return a DiagnosticArray with one status: strategy, score, decision time.

    With ``target_seen`` also the key ``target``: 'seen', or 'lost' (a search).
    """
    status = RosDiagnosticStatus(level=RosDiagnosticStatus.OK, name=name,
                                 message=f'{strategy}: {score_name}={score:.4g}',
                                 hardware_id='tracker_planner')
    status.values = [RosKeyValue(key='strategy', value=strategy),
                     RosKeyValue(key='score_name', value=score_name),
                     RosKeyValue(key='score', value=repr(float(score))),
                     RosKeyValue(key='decision_time_ms', value=f'{decision_time_s * 1e3:.4f}'),
                     RosKeyValue(key='n_candidates', value=str(int(n_candidates)))]
    if target_seen is not None:
        status.values.append(RosKeyValue(key='target', value='seen' if target_seen
                                         else 'lost'))
    msg = RosDiagnosticArray()
    msg.header.stamp = time_to_ros(max(t_s, 0.0))
    msg.status = [status]
    return msg


#: DiagnosticStatus name of planner_node's start-up state (run_trial waits for READY).
STARTUP_STATUS = 'planner_node: start-up'
READY = 'ready'


def startup_status_to_ros(t_s: float, ready: bool, kernels: str,
                          name: str = STARTUP_STATUS) -> RosDiagnosticArray:
    """
    Return a DiagnosticArray with the start-up status: 'ready' or 'loading kernels'.

    ``kernels``: what decides now (e.g. 'numba + scipy' or 'numpy + python dijkstra').
    """
    status = RosDiagnosticStatus(level=RosDiagnosticStatus.OK, name=name,
                                 message=READY if ready else 'loading kernels',
                                 hardware_id='tracker_planner')
    status.values = [RosKeyValue(key='kernels', value=kernels)]
    msg = RosDiagnosticArray()
    msg.header.stamp = time_to_ros(max(t_s, 0.0))
    msg.status = [status]
    return msg


def diagnostics_from_ros(msg: RosDiagnosticArray) -> dict[str, str]:
    """Return the key/values of the first status of a DiagnosticArray."""
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}
