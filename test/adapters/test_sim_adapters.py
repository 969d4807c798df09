"""Round trips of the simulator adapters (clock, camera frame, ground truth, commands)."""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Twist
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.sim import (active_source_from_ros, active_source_to_ros,
                              camera_frame_to_ros, clock_from_ros, clock_to_ros,
                              command_locks_from_ros, command_status_from_ros,
                              command_status_to_ros, drive_command_from_ros, drive_command_to_ros,
                              ground_truth_to_ros, image_from_ros, scan_ranges_from_ros,
                              sim_odometry_to_ros, turret_command_from_ros,
                              turret_command_to_ros)
from nav_msgs.msg import Odometry as RosOdometry
import numpy as np
import pytest
from sim_world.camera import CameraFrame
from sim_world.driver import CommandLock, CommandMux, CommandSource
from sim_world.world import RobotState
from tracker_planner.pose import Pose2D, Twist2D


@pytest.mark.parametrize('t', [0.0, 0.01, 12.5, 3600.123456789])
def test_clock_round_trip(t):
    assert clock_from_ros(clock_to_ros(t)) == pytest.approx(t, abs=1e-9)


def test_camera_frame_round_trip():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(32, 720, 3), dtype=np.uint8)
    ranges = rng.uniform(0.3, 6.0, 720)
    ranges[::7] = np.inf
    frame = CameraFrame(image=image, ranges_m=ranges, hit=np.zeros(720, int), dropped=False)
    img_msg, scan_msg = camera_frame_to_ros(frame, 2.5, 'observer/camera', 0.3, 6.0)
    assert img_msg.header.frame_id == scan_msg.header.frame_id == 'observer/camera'
    np.testing.assert_array_equal(image_from_ros(img_msg), image)
    # beam i is column W-1-i
    assert scan_msg.ranges[0] == pytest.approx(ranges[-1], rel=1e-6)
    back = scan_ranges_from_ros(scan_msg, 720)
    np.testing.assert_allclose(back, ranges, rtol=1e-6)
    assert scan_msg.range_min == pytest.approx(0.3) and scan_msg.range_max == pytest.approx(6.0)


def test_ground_truth_and_odometry_round_trip():
    state = RobotState(x_m=1.5, y_m=2.0, yaw_rad=-2.0, speed_mps=0.4, steer_rate_radps=0.3)
    msg = ground_truth_to_ros(state, 4.0, 'target')
    assert (msg.header.frame_id, msg.child_frame_id) == ('map', 'target/base_link')
    t, pose, twist = odometry_from_ros(msg)
    assert (t, pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((4.0, 1.5, 2.0, -2.0))
    assert (twist.v_mps, twist.omega_radps) == pytest.approx((0.4, 0.3))
    odom = sim_odometry_to_ros(Pose2D(1.0, 2.0, 0.5), Twist2D(0.1, 0.2), 1.0, 'observer',
                               [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 2e-4]])
    assert (odom.header.frame_id, odom.child_frame_id) == ('observer/odom',
                                                           'observer/base_link')
    assert odom.pose.covariance[35] == pytest.approx(2e-4)


def test_drive_command_round_trip_and_rejects_bad_values():
    assert drive_command_from_ros(drive_command_to_ros(0.4, -1.2)) == pytest.approx((0.4, -1.2))
    for v, w in ((math.nan, 0.0), (0.0, math.inf), (1e3, 0.0)):
        msg = Twist()
        msg.linear.x, msg.angular.z = v, w
        with pytest.raises(ValueError):
            drive_command_from_ros(msg)


def test_turret_command_round_trip_and_rejects_bad_values():
    assert turret_command_from_ros(turret_command_to_ros(-1.25)) == -1.25
    for w in (math.nan, -math.inf, 1e3):
        with pytest.raises(ValueError):
            turret_command_from_ros(turret_command_to_ros(w))


def test_fill_odometry_matches_a_fresh_message():
    from msg_adapters.geometry import odometry_to_ros
    from msg_adapters.sim import fill_odometry_ros, odometry_message
    cov = [[1e-4, 2e-5, 0.0], [2e-5, 3e-4, 0.0], [0.0, 0.0, 5e-4]]
    msg = odometry_message('target/odom', 'target/base_link')
    fill_odometry_ros(msg, 1.0, Pose2D(9.0, 9.0, 3.0), Twist2D(1.0, 1.0))  # overwritten below
    fill_odometry_ros(msg, 12.25, Pose2D(1.0, -2.0, -0.7), Twist2D(0.3, -0.1), cov)
    ref = odometry_to_ros(12.25, 'target/odom', 'target/base_link', Pose2D(1.0, -2.0, -0.7),
                          Twist2D(0.3, -0.1), cov)
    assert msg == ref


def _decoded(data: bytes, kind):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, kind)


def _same_message(data: bytes, msg) -> bool:
    """Return True when data decodes to what serializing msg decodes to."""
    from rclpy.serialization import serialize_message
    return _decoded(data, type(msg)) == _decoded(serialize_message(msg), type(msg))


def test_serialized_odometry_and_clock_equal_the_built_messages():
    from msg_adapters.sim import ClockBytes, fill_odometry_ros, odometry_message, OdometryBytes
    odom = OdometryBytes('target/odom', 'target/base_link')
    assert _same_message(odom(0.0, Pose2D(0.0, 0.0, 0.0), Twist2D(), [[0.0] * 3] * 3),
                         odometry_message('target/odom', 'target/base_link'))
    ref = odometry_message('target/odom', 'target/base_link')
    for k, t in enumerate((12.25, 0.0, 3600.123456789)):
        cov = [[1e-4 * (k + 1), 2e-5, 0.0], [2e-5, 3e-4, 1e-7], [0.0, 1e-7, 5e-4 + k]]
        pose, twist = Pose2D(1.0 + k, -2.0, -0.7 * k), Twist2D(0.3, -0.1 * k)
        assert _same_message(odom(t, pose, twist, cov),
                             fill_odometry_ros(ref, t, pose, twist, cov))
    truth = OdometryBytes('map', 'target/base_link', zero_covariance=True)
    msg = _decoded(truth(4.5, Pose2D(1.5, 2.0, -2.0), Twist2D(0.4, 0.3)), RosOdometry)
    assert (msg.header.frame_id, msg.child_frame_id) == ('map', 'target/base_link')
    assert not any(msg.pose.covariance) and not any(msg.twist.covariance)
    t, pose, twist = odometry_from_ros(msg)
    assert (t, pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((4.5, 1.5, 2.0, -2.0))
    assert (twist.v_mps, twist.omega_radps) == pytest.approx((0.4, 0.3))
    with pytest.raises(ValueError):
        truth(1.0, pose, twist, [[1.0] * 3] * 3)
    clock = ClockBytes()
    for t in (0.0, 0.01, 3600.123456789):
        assert _same_message(clock(t), clock_to_ros(t))


def test_serialized_camera_frame_equals_the_built_messages():
    from msg_adapters.sim import CameraFrameBytes
    from sensor_msgs.msg import Image, LaserScan
    rng = np.random.default_rng(1)
    camera = CameraFrameBytes(40, 6, 'observer/camera', 0.3, 6.0)
    for t in (2.5, 7.0):
        image = rng.integers(0, 256, size=(6, 40, 3), dtype=np.uint8)
        ranges = rng.uniform(0.3, 6.0, 40)
        ranges[::7] = np.inf
        frame = CameraFrame(image=image, ranges_m=ranges, hit=np.zeros(40, int), dropped=False)
        img_bytes, scan_bytes = camera(frame, t)
        img_msg, scan_msg = camera_frame_to_ros(frame, t, 'observer/camera', 0.3, 6.0)
        assert _same_message(img_bytes, img_msg) and _same_message(scan_bytes, scan_msg)
        np.testing.assert_array_equal(image_from_ros(_decoded(img_bytes, Image)), image)
        np.testing.assert_allclose(scan_ranges_from_ros(_decoded(scan_bytes, LaserScan), 40),
                                   ranges, rtol=1e-6)
    small = CameraFrame(image=image[:, :20], ranges_m=ranges[:20], hit=np.zeros(20, int),
                        dropped=False)
    with pytest.raises(ValueError):
        camera(small, 1.0)


def test_serialized_template_rejects_a_repeated_sentinel():
    from msg_adapters.sim import SerializedTemplate
    msg = clock_to_ros(0.0)
    msg.clock.sec = msg.clock.nanosec = 7
    with pytest.raises(ValueError):
        SerializedTemplate(msg, [('sec', 'i', 7)])


@pytest.mark.parametrize('name', ['teleop', None])
def test_active_source_round_trip(name):
    assert active_source_from_ros(active_source_to_ros(name)) == name


def test_command_status_round_trip_and_levels():
    mux = CommandMux([CommandSource('teleop', '/observer/teleop/cmd_vel', 30, 0.5),
                      CommandSource('controller', '/observer/cmd_vel', 10, 0.2)])
    mux.offer('controller', 1.0, 0.4, 0.1)
    status = mux.status(1.125)
    msg = command_status_to_ros(1.125, '/observer/driver_node: command source',
                                'controller', status)
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 125_000_000
    (st,) = msg.status
    assert (st.level, st.message) == (DiagnosticStatus.OK, 'active: controller')
    active, back = command_status_from_ros(st)
    assert active == 'controller'
    assert back == status
    assert back[0].age_s == math.inf and back[1].age_s == pytest.approx(0.125)
    idle = command_status_to_ros(9.0, 'x', None, mux.status(9.0)).status[0]
    assert idle.level == DiagnosticStatus.OK and command_status_from_ros(idle)[0] is None
    braking = command_status_to_ros(9.0, 'x', None, mux.status(9.0), braking=True).status[0]
    assert braking.level == DiagnosticStatus.WARN and 'watchdog' in braking.message
    del braking.values[2]
    with pytest.raises(ValueError, match='teleop.topic'):
        command_status_from_ros(braking)


def test_command_status_with_locks_round_trip_and_messages():
    mux = CommandMux([CommandSource('controller', '/observer/cmd_vel', 10, 0.2)],
                     [CommandLock('controller_stop', '/observer/controller/stop', 15),
                      CommandLock('estop', '/observer/estop', 40, 0.5)])
    mux.set_lock('estop', 1.0, False)
    mux.set_lock('controller_stop', 1.1, True)
    locks = mux.lock_status(1.25)
    (st,) = command_status_to_ros(1.25, 'x', None, mux.status(1.25), True, locks).status
    assert st.level == DiagnosticStatus.WARN
    assert st.message == 'lock controller_stop engaged: watchdog stop'
    back = command_locks_from_ros(st)
    assert back == locks and [k.lock.name for k in back] == ['estop', 'controller_stop']
    assert back[1].engaged and not back[0].engaged
    assert back[0].age_s == pytest.approx(0.25)
    assert command_status_from_ros(st)[1] == mux.status(1.25)
    idle = command_status_to_ros(1.25, 'x', None, mux.status(1.25), False, locks).status[0]
    assert (idle.level, idle.message) == (DiagnosticStatus.OK,
                                          'idle: lock controller_stop engaged')
    # no locks: no lock keys, and none read back
    plain = command_status_to_ros(1.25, 'x', None, mux.status(1.25)).status[0]
    assert command_locks_from_ros(plain) == ()
    del st.values[-1]
    with pytest.raises(ValueError, match='controller_stop.engaged'):
        command_locks_from_ros(st)
