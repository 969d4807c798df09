"""
Simulator <-> ROS messages: /clock, camera frames, ground truth, odometry, drive commands.

Also the driver's command arbitration status (/diagnostics and its active source).

The image and scan layouts are the camera contract of ``sim_world.camera``; the rgb8
image and panoramic LaserScan conversions themselves live in ``msg_adapters.perception``
and are reused here, so both sides share one implementation.
"""

from __future__ import annotations

import math
import struct
from typing import Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus
from diagnostic_msgs.msg import KeyValue as RosKeyValue
from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.geometry import odometry_to_ros, time_from_ros, time_to_ros
from msg_adapters.perception import image_from_ros, image_to_ros, scan_from_ros, scan_to_ros
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as RosClock
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from sim_world.camera import CameraFrame
from sim_world.driver import CommandLock, CommandSource, LockStatus, SourceStatus
from sim_world.world import RobotState
from std_msgs.msg import Float64 as RosFloat64
from std_msgs.msg import String as RosString
from tracker_planner.pose import Pose2D, Twist2D

__all__ = ['CameraFrameBytes', 'ClockBytes', 'OdometryBytes', 'SerializedTemplate',
           'active_source_from_ros', 'active_source_to_ros', 'camera_frame_to_ros',
           'clock_from_ros', 'clock_to_ros', 'command_status_from_ros',
           'command_status_to_ros', 'command_locks_from_ros', 'drive_command_from_ros',
           'drive_command_to_ros', 'fill_odometry_ros', 'odometry_message',
           'ground_truth_to_ros', 'image_from_ros', 'image_to_ros', 'sim_odometry_to_ros',
           'scan_from_ros', 'scan_to_ros', 'scan_ranges_from_ros', 'turret_command_from_ros',
           'turret_command_to_ros']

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


def turret_command_from_ros(msg: RosFloat64) -> float:
    """
    Return the turret rate (rad/s, relative to the steering) from a std_msgs/Float64.

    Raises ValueError for a non-finite or huge value (|x| > MAX_COMMAND).
    """
    w = float(msg.data)
    if not math.isfinite(w):
        raise ValueError(f'non-finite turret rate {w}')
    if abs(w) > MAX_COMMAND:
        raise ValueError(f'turret rate {w:g} beyond +-{MAX_COMMAND:g}')
    return w


def turret_command_to_ros(turret_rate_radps: float) -> RosFloat64:
    """Return a turret rate (rad/s) as std_msgs/Float64."""
    return RosFloat64(data=float(turret_rate_radps))


def active_source_to_ros(name: Optional[str]) -> RosString:
    """Return the active command source as std_msgs/String ('' when none is alive)."""
    return RosString(data=name or '')


def active_source_from_ros(msg: RosString) -> Optional[str]:
    """Return the active command source of a std_msgs/String (None for '')."""
    return msg.data or None


def command_status_to_ros(t_s: float, name: str, active: Optional[str],
                          sources: Sequence[SourceStatus],
                          braking: bool = False,
                          locks: Sequence[LockStatus] = ()) -> RosDiagnosticArray:
    """
    Return a DiagnosticArray with one status: the active source and every source's state.

    Level OK while a source is followed or the robot is at rest with none, WARN while
    the watchdog brakes (no source alive and unblocked, robot moving; the message
    names the engaged lock if one blocks). Keys: ``active`` (''
    for none), ``sources`` (names, highest priority first) and per source
    ``<name>.topic``, ``.priority``, ``.timeout_s``, ``.age_s`` ('inf': none yet)
    and ``.alive``; ``locks`` (names, highest priority first) and per lock
    ``<name>.topic``, ``.priority``, ``.timeout_s``, ``.age_s`` and ``.engaged``.
    """
    engaged = next((k.lock.name for k in locks if k.engaged), None)
    if active:
        level, message = RosDiagnosticStatus.OK, f'active: {active}'
    elif braking and engaged:
        level, message = RosDiagnosticStatus.WARN, f'lock {engaged} engaged: watchdog stop'
    elif braking:
        level, message = RosDiagnosticStatus.WARN, 'no command source alive: watchdog stop'
    elif engaged:
        level, message = RosDiagnosticStatus.OK, f'idle: lock {engaged} engaged'
    else:
        level, message = RosDiagnosticStatus.OK, 'idle: no command source alive'
    status = RosDiagnosticStatus(level=level, name=name, message=message,
                                 hardware_id='tracker_planner')
    values = [RosKeyValue(key='active', value=active or ''),
              RosKeyValue(key='sources', value=','.join(s.source.name for s in sources))]
    for s in sources:
        src = s.source
        values += [RosKeyValue(key=f'{src.name}.topic', value=src.topic),
                   RosKeyValue(key=f'{src.name}.priority', value=str(int(src.priority))),
                   RosKeyValue(key=f'{src.name}.timeout_s', value=repr(float(src.timeout_s))),
                   RosKeyValue(key=f'{src.name}.age_s', value=repr(float(s.age_s))),
                   RosKeyValue(key=f'{src.name}.alive', value=str(bool(s.alive)).lower())]
    if locks:
        values.append(RosKeyValue(key='locks', value=','.join(k.lock.name for k in locks)))
    for k in locks:
        lock = k.lock
        values += [RosKeyValue(key=f'{lock.name}.topic', value=lock.topic),
                   RosKeyValue(key=f'{lock.name}.priority', value=str(int(lock.priority))),
                   RosKeyValue(key=f'{lock.name}.timeout_s', value=repr(float(lock.timeout_s))),
                   RosKeyValue(key=f'{lock.name}.age_s', value=repr(float(k.age_s))),
                   RosKeyValue(key=f'{lock.name}.engaged', value=str(bool(k.engaged)).lower())]
    status.values = values
    msg = RosDiagnosticArray()
    msg.header.stamp = time_to_ros(max(t_s, 0.0))
    msg.status = [status]
    return msg


def command_locks_from_ros(status: RosDiagnosticStatus) -> tuple[LockStatus, ...]:
    """
    Return the lock statuses of a command_status_to_ros status (() without locks).

    Raises ValueError when a key is missing or a value does not parse.
    """
    kv = {v.key: v.value for v in status.values}
    try:
        names = [n for n in kv.get('locks', '').split(',') if n]
        return tuple(LockStatus(
            CommandLock(n, kv[f'{n}.topic'], int(kv[f'{n}.priority']),
                        float(kv[f'{n}.timeout_s'])),
            float(kv[f'{n}.age_s']), kv[f'{n}.engaged'] == 'true') for n in names)
    except KeyError as exc:
        raise ValueError(f'{status.name}: no key {exc}') from None


def command_status_from_ros(
        status: RosDiagnosticStatus) -> tuple[Optional[str], tuple[SourceStatus, ...]]:
    """
    Return (active source or None, source statuses) of a command_status_to_ros status.

    Raises ValueError when a key is missing or a value does not parse.
    """
    kv = {v.key: v.value for v in status.values}
    try:
        names = [n for n in kv['sources'].split(',') if n]
        out = tuple(SourceStatus(
            CommandSource(n, kv[f'{n}.topic'], int(kv[f'{n}.priority']),
                          float(kv[f'{n}.timeout_s'])),
            float(kv[f'{n}.age_s']), kv[f'{n}.alive'] == 'true') for n in names)
    except KeyError as exc:
        raise ValueError(f'{status.name}: no key {exc}') from None
    return kv.get('active') or None, out


# --- Pre-serialized messages (sim_node's publishing path) -----------------------------
#
# rclpy's publish(msg) converts the Python message field by field into C (about 25 us
# for an Odometry, 70 us for a 720-beam LaserScan), and building or filling the
# message costs as much again. Publisher.publish also accepts the serialized bytes,
# so sim_node keeps one serialized message per topic and overwrites only the
# fixed-size fields that change. The byte offsets come from the real serializer (a
# message holding distinct sentinel values is serialized once and each sentinel is
# looked up), not from hand-written CDR rules, and the result is byte for byte what
# serialize_message gives for the equivalent message (test/adapters/test_sim_adapters.py).

_INT_SENTINEL = 918_273_645      # < 1e9, so also a valid nanosec value
_FLOAT_SENTINEL = -7654.3212890625


def _find_once(data: bytes, pattern: bytes, what: str) -> int:
    """Return the only offset of pattern in data; ValueError when absent or repeated."""
    i = data.find(pattern)
    if i < 0 or data.find(pattern, i + 1) >= 0:
        raise ValueError(f'sentinel of {what} found {data.count(pattern)} times, expected once')
    return i


class SerializedTemplate:
    """
    A serialized message whose fixed-size fields and blocks are rewritten in place.

    Build it from a message in which every field to rewrite holds a distinct
    sentinel: ``fields`` lists (name, struct format of one value such as 'd', 'i',
    'I', sentinel) and ``blocks`` (name, the sentinel bytes of a fixed-length array
    payload). Every sentinel must occur exactly once in the serialization
    (ValueError otherwise), and the encoding must be little-endian CDR. ``set_field``
    and ``set_block`` then write new values; ``data()`` returns the bytes to
    publish. Strings and sequence lengths stay as in the template.
    """

    def __init__(self, msg, fields: Sequence[tuple[str, str, float]] = (),
                 blocks: Sequence[tuple[str, bytes]] = ()) -> None:
        raw = serialize_message(msg)
        if raw[:2] not in (b'\x00\x01', b'\x00\x03'):
            raise ValueError(f'encapsulation {raw[:2]!r} is not little-endian CDR')
        self._buf = bytearray(raw)
        self._fields = {}
        for name, fmt, sentinel in fields:
            packer = struct.Struct('<' + fmt)
            self._fields[name] = (packer.pack_into,
                                  _find_once(raw, packer.pack(sentinel), name))
        self._blocks = {name: (_find_once(raw, pattern, name), len(pattern))
                        for name, pattern in blocks}

    def set_field(self, name: str, value) -> None:
        """Overwrite one field (struct.error when the value does not fit its format)."""
        pack_into, offset = self._fields[name]
        pack_into(self._buf, offset, value)

    def set_block(self, name: str, payload) -> None:
        """Overwrite a block with exactly its length of bytes (ValueError otherwise)."""
        offset, size = self._blocks[name]
        view = memoryview(payload).cast('B')
        if view.nbytes != size:
            raise ValueError(f'{name}: {view.nbytes} bytes, expected {size}')
        self._buf[offset:offset + size] = view

    def set_stamp(self, t_s: float) -> None:
        """Overwrite the fields 'sec' and 'nanosec' with sim time t_s (s, >= 0)."""
        ns = int(round(t_s * 1e9))
        self.set_field('sec', ns // 1_000_000_000)
        self.set_field('nanosec', ns % 1_000_000_000)

    def data(self) -> bytes:
        """Return the current serialized message (a copy, safe to publish)."""
        return bytes(self._buf)


def _stamp_sentinels(stamp) -> list[tuple[str, str, int]]:
    stamp.sec, stamp.nanosec = _INT_SENTINEL, _INT_SENTINEL + 1
    return [('sec', 'i', _INT_SENTINEL), ('nanosec', 'I', _INT_SENTINEL + 1)]


class ClockBytes:
    """Serialized rosgraph_msgs/Clock: ``clock(t_s)`` equals serialize(clock_to_ros(t_s))."""

    def __init__(self) -> None:
        msg = RosClock()
        self._tpl = SerializedTemplate(msg, _stamp_sentinels(msg.clock))

    def __call__(self, t_s: float) -> bytes:
        """Return the serialized Clock of sim time t_s."""
        self._tpl.set_stamp(t_s)
        return self._tpl.data()


#: (index into the 6x6 covariance, row, column of the 3x3 x/y/yaw block)
_COV_SLOTS = tuple((ia * 6 + ib, a, b) for a, ia in enumerate((0, 1, 5))
                   for b, ib in enumerate((0, 1, 5)))


class OdometryBytes:
    """
    Serialized nav_msgs/Odometry of one topic (fixed frame names).

    ``odom(t_s, pose, twist, pose_cov3)`` gives the same bytes as serializing
    ``fill_odometry_ros(odometry_message(frame_id, child_frame_id), t_s, pose,
    twist, pose_cov3)`` (with both covariances zeroed first when ``zero_covariance``,
    as for ground truth), about 5 times cheaper than filling and publishing it.
    """

    _POSE = ('x', 'y', 'qz', 'qw', 'v', 'w')

    def __init__(self, frame_id: str, child_frame_id: str,
                 zero_covariance: bool = False) -> None:
        msg = odometry_message(frame_id, child_frame_id)
        if zero_covariance:
            msg.pose.covariance[:] = 0.0
            msg.twist.covariance[:] = 0.0
        fields = _stamp_sentinels(msg.header.stamp)
        s = [_FLOAT_SENTINEL + 0.125 * k for k in range(len(self._POSE) + len(_COV_SLOTS))]
        p = msg.pose.pose
        p.position.x, p.position.y, p.orientation.z, p.orientation.w = s[:4]
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = s[4:6]
        fields += [(name, 'd', v) for name, v in zip(self._POSE, s)]
        self._with_cov = not zero_covariance
        if self._with_cov:
            for k, (i, _, _) in enumerate(_COV_SLOTS):
                msg.pose.covariance[i] = s[6 + k]
                fields.append((f'cov{i}', 'd', s[6 + k]))
        self._tpl = SerializedTemplate(msg, fields)
        # Start as odometry_message does: zero pose and twist, zero x/y/yaw covariance
        # block (the 1e6 z/roll/pitch variances were never overwritten).
        self(0.0, Pose2D(0.0, 0.0, 0.0), Twist2D(), ((0.0,) * 3,) * 3 if self._with_cov else None)

    def __call__(self, t_s: float, pose: Pose2D, twist: Twist2D,
                 pose_cov3: Optional[Sequence[Sequence[float]]] = None) -> bytes:
        """Return the serialized message with these values (as ``fill_odometry_ros``)."""
        tpl = self._tpl
        tpl.set_stamp(t_s)
        tpl.set_field('x', float(pose.x_m))
        tpl.set_field('y', float(pose.y_m))
        tpl.set_field('qz', math.sin(pose.yaw_rad / 2))
        tpl.set_field('qw', math.cos(pose.yaw_rad / 2))
        tpl.set_field('v', float(twist.v_mps))
        tpl.set_field('w', float(twist.omega_radps))
        if pose_cov3 is not None:
            if not self._with_cov:
                raise ValueError('this Odometry template has a fixed zero covariance')
            for i, a, b in _COV_SLOTS:
                tpl.set_field(f'cov{i}', float(pose_cov3[a][b]))
        return tpl.data()


class CameraFrameBytes:
    """
    Serialized (rgb8 Image, LaserScan) of camera frames of one fixed size and frame.

    ``camera(frame, t_s)`` gives the same bytes as serializing
    ``camera_frame_to_ros(frame, t_s, frame_id, range_min_m, range_max_m)``.
    Raises ValueError when the frame's image is not height x width x 3 or its
    ranges not (width,).
    """

    def __init__(self, width: int, height: int, frame_id: str, range_min_m: float,
                 range_max_m: float) -> None:
        self.shape = (int(height), int(width), 3)
        n = int(np.prod(self.shape))
        # Sentinel pixels: a long non-periodic-looking byte pattern (found once).
        pattern = (np.arange(n, dtype=np.int64) * 7919 % 251 + 1).astype(np.uint8)
        image = image_to_ros(pattern.reshape(self.shape), 0.0, frame_id)
        self._image = SerializedTemplate(image, _stamp_sentinels(image.header.stamp),
                                         [('data', pattern.tobytes())])
        beams = _FLOAT_SENTINEL + 0.25 * np.arange(width, dtype=np.float32)
        scan = scan_to_ros(beams, 0.0, frame_id, range_min_m, range_max_m)
        self._scan = SerializedTemplate(scan, _stamp_sentinels(scan.header.stamp),
                                        [('ranges', beams.astype('<f4').tobytes())])

    def __call__(self, frame: CameraFrame, t_s: float) -> tuple[bytes, bytes]:
        """Return (image bytes, scan bytes) of one frame, both stamped t_s."""
        image = np.ascontiguousarray(frame.image, dtype=np.uint8)
        if image.shape != self.shape:
            raise ValueError(f'image shape {image.shape}, expected {self.shape}')
        self._image.set_stamp(t_s)
        self._image.set_block('data', image)
        # Beam i is image column W-1-i; float32 as LaserScan.ranges stores it.
        ranges = np.asarray(frame.ranges_m, dtype=float)[::-1].astype('<f4')
        self._scan.set_stamp(t_s)
        self._scan.set_block('ranges', ranges)
        return self._image.data(), self._scan.data()
