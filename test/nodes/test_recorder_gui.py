"""recorder_node and gui_node in a private context."""

import math
from pathlib import Path
import shutil
import subprocess
import time

from conftest import REPO, spin_until
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import Bool
from tracker_planner.nodes.common import (COMMAND_QOS, LATCHED_QOS, LIVELINESS_LEASE_S,
                                          LIVELY_COMMAND_QOS, SENSOR_QOS)
from tracker_planner.trial.bag import read_messages


def test_recorder_records_topics_with_matched_qos(ros_context, tmp_path):
    bag = tmp_path / 'bag'
    pub_node = Node('pub', context=ros_context)
    p_bool = pub_node.create_publisher(Bool, '/test/flag', COMMAND_QOS)
    p_img = pub_node.create_publisher(Image, '/test/image', SENSOR_QOS)
    p_latched = pub_node.create_publisher(Bool, '/test/latched', LATCHED_QOS)
    p_latched.publish(Bool(data=True))  # before the recorder exists: transient local
    # a lively publisher (a liveliness lease, as the planner's goal): matched and recorded
    p_lively = pub_node.create_publisher(Bool, '/test/lively', LIVELY_COMMAND_QOS)
    rec = _make_recorder(ros_context, bag)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    try:
        assert spin_until(ex, lambda: {'/test/flag', '/test/image', '/test/latched',
                                       '/test/lively'} <= set(rec.subs))
        assert spin_until(ex, lambda: p_bool.get_subscription_count() > 0
                          and p_img.get_subscription_count() > 0
                          and p_lively.get_subscription_count() > 0)
        for i in range(20):
            p_bool.publish(Bool(data=bool(i % 2)))
            p_lively.publish(Bool(data=bool(i % 3)))
            img = Image(height=2, width=3, encoding='rgb8', step=9, data=bytes(range(18)))
            p_img.publish(img)
            ex.spin_once(timeout_sec=0.01)
        assert spin_until(ex, lambda: rec.writer.counts().get('/test/flag', 0) == 20
                          and rec.writer.counts().get('/test/lively', 0) == 20
                          and rec.writer.counts().get('/test/latched', 0) == 1)
        spin_until(ex, lambda: rec.writer.counts().get('/test/image', 0) >= 15, 3.0)
    finally:
        ex.remove_node(rec)
        rec.destroy_node()
        pub_node.destroy_node()
        ex.shutdown()
    msgs = list(read_messages(bag))
    flags = [m.data for t, _, m in msgs if t == '/test/flag']
    assert flags == [bool(i % 2) for i in range(20)]
    images = [m for t, _, m in msgs if t == '/test/image']
    assert images and bytes(images[0].data) == bytes(range(18))
    assert [m.data for t, _, m in msgs if t == '/test/latched'] == [True]
    assert [m.data for t, _, m in msgs if t == '/test/lively'] == [bool(i % 3) for i in range(20)]
    assert '/rosout' not in {t for t, _, _ in msgs}
    # the publisher's offered lease is what metadata.yaml says
    import yaml
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    (lively,) = [t['topic_metadata'] for t in info['topics_with_message_count']
                 if t['topic_metadata']['name'] == '/test/lively']
    profiles = lively['offered_qos_profiles']  # a list in version 9 (a string before)
    lease = profiles[0]['liveliness_lease_duration']
    assert lease['sec'] + lease['nsec'] * 1e-9 == pytest.approx(LIVELINESS_LEASE_S)


def _make_recorder(ctx, bag, **params):
    from tracker_planner.nodes.recorder_node import RecorderNode

    overrides = [Parameter('bag_path', value=str(bag)), Parameter('split_period_s', value=0.3)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return RecorderNode(context=ctx, parameter_overrides=overrides)


def test_recorder_refuses_existing_bag(ros_context, tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(SystemExit):
        _make_recorder(ros_context, tmp_path / 'bag')


def test_split_writer_rolls_from_its_thread_and_lists_only_closed_files(tmp_path):
    from rosbags.rosbag2 import Reader
    from tracker_planner.trial.bag import iter_raw, SplitBagWriter
    import yaml
    bag = tmp_path / 'bag'
    writer = SplitBagWriter(bag, split_period_s=0.05)
    writer.add_topic('/test/flag', 'std_msgs/msg/Bool')
    writer.start_rolling()
    raw = bytes([0, 1, 0, 0, 1, 0, 0, 0])  # CDR header + Bool(data=True)
    try:
        for k in range(3):
            writer.write('/test/flag', 1000 + k, raw)
            # No further write, no executor: only the writer's thread can close the file.
            deadline = time.monotonic() + 5.0
            while writer.file_count < k + 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert writer.file_count == k + 1
            info = yaml.safe_load((bag / 'metadata.yaml').read_text())
            info = info['rosbag2_bagfile_information']
            listed = info['relative_file_paths']
            assert listed == [f'bag_{i}.mcap' for i in range(k + 1)]
            assert sorted(p.name for p in bag.glob('*.mcap')) == listed
            assert info['message_count'] == k + 1 == len(list(iter_raw(bag)))
        writer.write('/test/flag', 2000, raw)  # open file: not listed until closed
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())
        assert info['rosbag2_bagfile_information']['message_count'] in (3, 4)
    finally:
        writer.close()
    assert writer.counts() == {'/test/flag': 4}
    with Reader(bag) as reader:
        assert [t for _, t, _ in reader.messages()] == [1000, 1001, 1002, 2000]
        assert reader.message_count == 4


@pytest.fixture(scope='module')
def yaml_cpp_check(tmp_path_factory):
    """Compile rosbag2_metadata_check.cpp (yaml-cpp, as rosbag2 parses metadata.yaml)."""
    if shutil.which('g++') is None or not Path('/usr/include/yaml-cpp/yaml.h').is_file():
        pytest.skip('g++ or yaml-cpp (libyaml-cpp-dev) not installed')
    exe = tmp_path_factory.mktemp('yaml_cpp') / 'check'
    src = Path(__file__).with_name('rosbag2_metadata_check.cpp')
    subprocess.run(['g++', '-std=c++17', '-O0', '-o', str(exe), str(src), '-lyaml-cpp'],
                   check=True, capture_output=True, timeout=120)
    return lambda path: subprocess.run([str(exe), str(path)], capture_output=True, text=True,
                                       timeout=30)


def test_metadata_reads_with_yaml_cpp_as_rosbag2_does(ros_context, tmp_path, yaml_cpp_check):
    """ros2 bag info's parser (yaml-cpp) reads metadata.yaml mid-recording and after close."""
    import yaml
    bag = tmp_path / 'bag'
    pub_node = Node('pub', context=ros_context)
    p_bool = pub_node.create_publisher(Bool, '/test/flag', COMMAND_QOS)
    p_img = pub_node.create_publisher(Image, '/test/image', SENSOR_QOS)
    scenario = REPO / 'config' / 'scenarios' / 'default.yaml'
    # An explicit topic list: recording all topics would also pick up the graph entries that
    # earlier tests of this process left behind for a moment (a fresh-clone run saw 6 topics).
    rec = _make_recorder(ros_context, bag, scenario_file=str(scenario), strategy='chase',
                         topics=['/test/flag', '/test/image'])
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    try:
        assert spin_until(ex, lambda: {'/test/flag', '/test/image'} <= set(rec.subs))
        assert spin_until(ex, lambda: p_bool.get_subscription_count() > 0
                          and p_img.get_subscription_count() > 0)
        for i in range(10):
            p_bool.publish(Bool(data=bool(i % 2)))
            p_img.publish(Image(height=1, width=1, encoding='rgb8', step=3, data=b'abc'))
            ex.spin_once(timeout_sec=0.01)
        assert spin_until(ex, lambda: rec.writer.file_count >= 1)
        # What a SIGKILL leaves: metadata.yaml lists the closed files only.
        mid = yaml_cpp_check(bag / 'metadata.yaml')
        assert mid.returncode == 0 and mid.stdout.startswith('ok version 9 mcap'), mid.stdout
    finally:
        ex.remove_node(rec)
        rec.destroy_node()
        pub_node.destroy_node()
        ex.shutdown()
    done = yaml_cpp_check(bag / 'metadata.yaml')
    assert done.returncode == 0, done.stdout
    assert ' 2 topics ' in done.stdout and ' 2 custom jazzy' in done.stdout, done.stdout
    # The check can fail: the version-8 form (QoS profiles as one string) is refused.
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())
    topic = info['rosbag2_bagfile_information']['topics_with_message_count'][0]
    topic['topic_metadata']['offered_qos_profiles'] = 'history: 1'
    bad = tmp_path / 'v8.yaml'
    bad.write_text(yaml.safe_dump(info))
    assert yaml_cpp_check(bad).returncode == 1


def _pose_msgs(observer_xy, target_xy, stamp, frame='map'):
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry, Path
    pose = PoseWithCovarianceStamped()
    pose.header.frame_id = frame
    pose.header.stamp = stamp
    pose.pose.pose.position.x, pose.pose.pose.position.y = observer_xy
    pose.pose.pose.orientation.w = 1.0
    est = Odometry()
    est.header.frame_id = frame
    est.header.stamp = stamp
    est.pose.pose.position.x, est.pose.pose.position.y = target_xy
    est.pose.pose.orientation.w = 1.0
    est.pose.covariance[0] = 0.09
    est.pose.covariance[7] = 0.04
    path = Path()
    path.header.frame_id = frame
    for x, y in (observer_xy, target_xy):
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = x, y
        path.poses.append(ps)
    return pose, est, path


@pytest.mark.parametrize('target_xy, seen', [((1.5, 4.0), True), ((3.5, 4.0), False)])
def test_gui_draws_scene_estimate_plan_and_line_of_sight(ros_context, target_xy, seen):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry, Path
    from tracker_planner.nodes.gui_node import GuiNode
    from visualization_msgs.msg import MarkerArray
    gui = GuiNode(context=ros_context, parameter_overrides=[
        Parameter('publish_period_s', value=0.05)])
    io = Node('io', context=ros_context)
    got = []
    io.create_subscription(MarkerArray, '/gui/markers', got.append, LATCHED_QOS)
    pubs = [io.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS),
            io.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS),
            io.create_publisher(Path, '/planner/plan', COMMAND_QOS)]
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(gui)
    ex.add_node(io)
    # Default scenario, observer at (1.5, 1.2): (1.5, 4.0) is in plain sight,
    # (3.5, 4.0) is behind the box [2.5, 4.5] x [2.0, 3.2].
    now = gui.get_clock().now().to_msg()
    msgs = _pose_msgs((1.5, 1.2), target_xy, now)
    bad = _pose_msgs((float('nan'), 1.0), (1e12, 0.0), now, frame='odom')

    def ready():
        if not got:
            return False
        ns = {m.ns for m in got[-1].markers if m.action == 0}
        return {'visibility', 'target_covariance', 'plan', 'line_of_sight'} <= ns

    try:
        assert spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs))
        for p, m in zip(pubs, bad):
            p.publish(m)
        for p, m in zip(pubs, msgs):
            p.publish(m)
        assert spin_until(ex, ready)
    finally:
        gui.destroy_node()
        io.destroy_node()
        ex.shutdown()
    by_ns = {}
    for m in got[-1].markers:
        if m.action == 0:
            by_ns.setdefault(m.ns, []).append(m)
    assert len(by_ns['obstacles']) == 5 and len(by_ns['landmarks']) == 9
    assert all(m.header.frame_id == 'map' for ms in by_ns.values() for m in ms)
    assert len(by_ns['obstacles'][0].points) % 3 == 0 and by_ns['obstacles'][0].points
    los = by_ns['line_of_sight'][0]
    assert [(p.x, p.y) for p in los.points] == [(1.5, 1.2), target_xy]
    green = los.colors[0].g > los.colors[0].r
    assert green == seen
    ellipse = np.array([[p.x, p.y] for p in by_ns['target_covariance'][0].points])
    assert ellipse[:, 0].max() - target_xy[0] == pytest.approx(0.6, abs=0.01)  # 2 sigma
    assert ellipse[:, 1].max() - target_xy[1] == pytest.approx(0.4, abs=0.01)
    assert all(math.isfinite(p.x) for ms in by_ns.values() for m in ms for p in m.points)
    assert 'view_cone' not in by_ns  # an omnidirectional sensor has no turret to draw


def _bearings(points, origin):
    xy = np.array([[p.x, p.y] for p in points]).reshape(-1, 2) - np.asarray(origin)
    return np.arctan2(xy[:, 1], xy[:, 0]), np.hypot(xy[:, 0], xy[:, 1])


@pytest.mark.parametrize('yaw', [math.pi / 2, -2.5])
def test_gui_draws_a_cone_sensors_view_cone_at_the_turret_yaw(ros_context, tmp_path, yaw):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from msg_adapters.geometry import yaw_to_quaternion
    from tracker_planner.nodes.gui_node import GuiNode
    from tracker_planner.resources import resolve_scenario
    from visualization_msgs.msg import MarkerArray
    fov = 1.2
    text = resolve_scenario('default').read_text()
    assert 'sensor: {min_range: 0.3, max_range: 6.0}' in text
    cone_yaml = tmp_path / 'cone.yaml'
    cone_yaml.write_text(text.replace('sensor: {min_range: 0.3, max_range: 6.0}',
                                      f'sensor: {{min_range: 0.3, max_range: 6.0, fov: {fov}}}'))
    gui = GuiNode(context=ros_context, parameter_overrides=[
        Parameter('publish_period_s', value=0.05), Parameter('scenario', value=str(cone_yaml))])
    io = Node('io', context=ros_context)
    got = []
    io.create_subscription(MarkerArray, '/gui/markers', got.append, LATCHED_QOS)
    pub = io.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(gui)
    ex.add_node(io)
    pose = _pose_msgs((1.5, 1.2), (3.0, 1.2), gui.get_clock().now().to_msg())[0]
    pose.pose.pose.orientation = yaw_to_quaternion(yaw)

    def cone_markers():
        if not got:
            return None
        by_ns = {m.ns: m for m in got[-1].markers if m.action == 0}
        return by_ns if {'view_cone', 'visibility'} <= set(by_ns) else None

    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        assert not spin_until(ex, cone_markers, 0.3)  # no pose yet: no cone
        pub.publish(pose)
        assert spin_until(ex, cone_markers)
        by_ns = cone_markers()
    finally:
        gui.destroy_node()
        io.destroy_node()
        ex.shutdown()
    cone = by_ns['view_cone']
    assert cone.header.frame_id == 'map'
    assert (cone.points[0].x, cone.points[0].y) == (cone.points[-1].x, cone.points[-1].y)
    bearing, dist = _bearings(cone.points, (1.5, 1.2))
    off = np.abs((bearing - yaw + math.pi) % (2 * math.pi) - math.pi)
    assert off.max() == pytest.approx(fov / 2, abs=1e-9)  # the sector's two edges
    assert dist.min() == pytest.approx(0.3) and dist.max() == pytest.approx(6.0)
    far = dist > 5.9
    mean = math.atan2(np.sin(bearing[far]).mean(), np.cos(bearing[far]).mean())
    assert abs((mean - yaw + math.pi) % (2 * math.pi) - math.pi) < 1e-6  # centred on yaw
    # The visibility region is what the camera sees now: inside the cone only.
    tri = np.array([[p.x, p.y] for p in by_ns['visibility'].points]).reshape(-1, 3, 2)
    assert len(tri)
    centre = tri.mean(axis=1)
    c_bearing = np.arctan2(centre[:, 1] - 1.2, centre[:, 0] - 1.5)
    assert np.all(np.abs((c_bearing - yaw + math.pi) % (2 * math.pi) - math.pi) <= fov / 2)
