"""sim_node, driver_node and target_node under a private context and executor."""

import math
import time

from conftest import spin_until
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, LaserScan
from tracker_planner.nodes.common import CLOCK_QOS, COMMAND_QOS, SENSOR_QOS
from tracker_planner.nodes.driver_node import DriverNode
from tracker_planner.nodes.sim_node import SimNode
from tracker_planner.nodes.target_node import TargetNode
import yaml

TIMEOUT_S = 10.0


def _param(name, value):
    kinds = {bool: Parameter.Type.BOOL, float: Parameter.Type.DOUBLE,
             int: Parameter.Type.INTEGER, str: Parameter.Type.STRING}
    return Parameter(name, kinds[type(value)], value)


class Probe:
    """A node that records the last messages of a set of topics."""

    def __init__(self, ctx, topics):
        self.node = Node('probe', context=ctx)
        self.msgs = {t: [] for t in topics}
        for topic, (kind, qos) in topics.items():
            self.node.create_subscription(kind, topic,
                                          lambda m, t=topic: self.msgs[t].append(m), qos)


@pytest.fixture
def executor(ros_context):
    ex = SingleThreadedExecutor(context=ros_context)
    yield ex
    for node in list(ex.get_nodes()):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()


TOPICS = {
    '/clock': (Clock, CLOCK_QOS),
    '/observer/odom': (Odometry, SENSOR_QOS), '/target/odom': (Odometry, SENSOR_QOS),
    '/observer/ground_truth': (Odometry, SENSOR_QOS),
    '/target/ground_truth': (Odometry, SENSOR_QOS),
    '/observer/camera/image_raw': (Image, SENSOR_QOS),
    '/observer/camera/scan': (LaserScan, SENSOR_QOS),
}


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_sim_node_publishes_every_topic_with_frames_stamps_encodings(ros_context, executor):
    sim = SimNode(context=ros_context, parameter_overrides=[_param('real_time_factor', 4.0)])
    probe = Probe(ros_context, TOPICS)
    executor.add_node(sim)
    executor.add_node(probe.node)
    assert spin_until(executor, lambda: all(len(v) >= 3 for v in probe.msgs.values()))
    m = probe.msgs
    clocks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in m['/clock']]
    assert all(b > a for a, b in zip(clocks, clocks[1:]))
    img = m['/observer/camera/image_raw'][-1]
    assert (img.encoding, img.width, img.height, img.step) == ('rgb8', 720, 32, 2160)
    assert len(img.data) == 720 * 32 * 3
    assert img.header.frame_id == 'observer/camera'
    scan = m['/observer/camera/scan'][-1]
    assert scan.header.frame_id == 'observer/camera' and len(scan.ranges) == 720
    assert scan.angle_min == pytest.approx(-math.pi + math.pi / 720)
    assert scan.angle_increment == pytest.approx(2 * math.pi / 720)
    assert _stamp(scan) == pytest.approx(_stamp(img))
    assert _stamp(img) == pytest.approx(round(_stamp(img) / 0.1) * 0.1, abs=1e-6)  # 10 Hz grid
    for robot in ('observer', 'target'):
        odom = m[f'/{robot}/odom'][-1]
        truth = m[f'/{robot}/ground_truth'][-1]
        assert (odom.header.frame_id, odom.child_frame_id) == (f'{robot}/odom',
                                                               f'{robot}/base_link')
        assert (truth.header.frame_id, truth.child_frame_id) == ('map', f'{robot}/base_link')
        assert 0.0 < _stamp(truth) <= max(clocks) + 1.0
    obs = m['/observer/ground_truth'][-1].pose.pose.position
    assert (obs.x, obs.y) == pytest.approx(sim.scenario.observer.start, abs=0.05)


def test_sim_node_follows_drive_commands_and_drops_bad_ones(ros_context, executor):
    sim = SimNode(context=ros_context, parameter_overrides=[_param('real_time_factor', 4.0)])
    probe = Probe(ros_context, {'/observer/ground_truth': (Odometry, SENSOR_QOS)})
    pub_node = Node('commander', context=ros_context)
    pub = pub_node.create_publisher(Twist, '/observer/drive/cmd_vel', COMMAND_QOS)
    for n in (sim, probe.node, pub_node):
        executor.add_node(n)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    bad = Twist()
    bad.linear.x = float('nan')
    pub.publish(bad)
    spin_until(executor, lambda: False, timeout_s=0.3)
    x0 = sim.scenario.observer.start[0]
    assert sim.world.state('observer').x_m == pytest.approx(x0, abs=1e-6)
    good = Twist()
    good.linear.x = 0.5
    pub.publish(good)
    assert spin_until(executor, lambda: probe.msgs['/observer/ground_truth'] and
                      probe.msgs['/observer/ground_truth'][-1].pose.pose.position.x > x0 + 0.2)


def test_driver_limits_and_watchdog_ramps_to_stop(ros_context, executor):
    driver = DriverNode(context=ros_context, namespace='/observer', parameter_overrides=[
        _param('max_speed_mps', 0.5), _param('max_accel_mps2', 1.0),
        _param('max_steer_rate_radps', 1.0), _param('cmd_timeout_s', 0.5),
        _param('control_period_s', 0.02)])
    probe = Probe(ros_context, {'/observer/drive/cmd_vel': (Twist, COMMAND_QOS)})
    talker = Node('talker', context=ros_context)
    pub = talker.create_publisher(Twist, '/observer/cmd_vel', COMMAND_QOS)
    for n in (driver, probe.node, talker):
        executor.add_node(n)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                      and probe.msgs['/observer/drive/cmd_vel'])
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 3.0, -5.0
    out = probe.msgs['/observer/drive/cmd_vel']
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline and not (out and out[-1].linear.x >= 0.5 - 1e-9):
        pub.publish(cmd)
        executor.spin_once(timeout_sec=0.02)
    assert out[-1].linear.x == pytest.approx(0.5)
    assert out[-1].angular.z == pytest.approx(-1.0)
    speeds = [m.linear.x for m in out]
    assert max(speeds) <= 0.5 + 1e-9
    # silence: the watchdog brakes the speed down to zero (a ramp, not a jump, at
    # watchdog_decel_mps2 = 4 m/s^2 > max_accel: 0.08 m/s per 0.02 s period)
    n0 = len(out)
    assert spin_until(executor, lambda: out[-1].linear.x == 0.0)
    tail = [m.linear.x for m in out[n0 - 1:]]
    assert all(b <= a + 1e-12 for a, b in zip(tail, tail[1:]))
    assert sum(1 for v in tail if 0.0 < v < 0.5) >= 2           # intermediate ramp values
    assert max(a - b for a, b in zip(tail, tail[1:])) > 1.0 * 0.02 * 1.5  # harder than accel
    assert out[-1].angular.z == 0.0


def test_driver_watchdog_stops_the_sim_robot_at_top_speed_within_half_a_second(
        ros_context, executor):
    # sim_node + observer driver_node with its shipped defaults (config/driver_node.yaml
    # values are the declared defaults), all on sim time; the test is the controller.
    # A slow real-time factor keeps sim_node's catch-up bursts short on a loaded machine.
    sim = SimNode(context=ros_context, parameter_overrides=[_param('real_time_factor', 0.5)])
    driver = DriverNode(context=ros_context, namespace='/observer',
                        parameter_overrides=[_param('use_sim_time', True)])
    talker = Node('controller', context=ros_context)
    pub = talker.create_publisher(Twist, '/observer/cmd_vel', COMMAND_QOS)
    for n in (sim, driver, talker):
        executor.add_node(n)
    assert driver.driver.mux.source('controller').timeout_s == pytest.approx(0.2)
    top = sim.world.limits('observer')[0]
    cmd = Twist()
    cmd.linear.x = top
    last_cmd_s = -1.0
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and sim.world.state('observer').speed_mps < top - 1e-9:
        if sim.world.time_s - last_cmd_s >= 0.1 - 1e-9:  # 10 Hz in sim time
            pub.publish(cmd)
            last_cmd_s = sim.world.time_s
        executor.spin_once(timeout_sec=0.01)
    assert sim.world.state('observer').speed_mps == pytest.approx(top)
    pub.publish(cmd)
    last_cmd_s = sim.world.time_s  # then silence: the controller is gone
    assert spin_until(executor, lambda: sim.world.state('observer').speed_mps == 0.0)
    delay_s = sim.world.time_s - last_cmd_s
    print(f'\nwatchdog stop (sim_node + driver_node): {delay_s:.3f} sim s after the last '
          f'command at {top:g} m/s')
    assert delay_s <= 0.5
    limiter = driver.driver.limiter
    assert limiter.speed_mps == 0.0 and limiter.steer_rate_radps == 0.0


@pytest.fixture
def teleop_scenario(tmp_path, repo_root):
    with open(f'{repo_root}/config/scenarios/default.yaml', encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['target']['motion'] = {'type': 'teleop'}
    path = tmp_path / 'teleop.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return str(path)


def test_target_teleop_drives_the_target_driver_directly(
        ros_context, executor, teleop_scenario):
    # With motion teleop, target_node publishes nothing: the target's driver takes the
    # person's /target/teleop/cmd_vel as its teleop source.
    node = TargetNode(context=ros_context,
                      parameter_overrides=[_param('scenario', teleop_scenario)])
    driver = DriverNode(context=ros_context, namespace='/target', parameter_overrides=[
        _param('scenario', teleop_scenario), _param('control_period_s', 0.02)])
    probe = Probe(ros_context, {'/target/cmd_vel': (Twist, COMMAND_QOS),
                                '/target/drive/cmd_vel': (Twist, COMMAND_QOS)})
    talker = Node('person', context=ros_context)
    pub = talker.create_publisher(Twist, '/target/teleop/cmd_vel', COMMAND_QOS)
    for n in (node, driver, probe.node, talker):
        executor.add_node(n)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.1, 0.2
    out = probe.msgs['/target/drive/cmd_vel']

    def following():
        pub.publish(cmd)
        return out and out[-1].linear.x == pytest.approx(0.1)
    assert spin_until(executor, following)
    assert out[-1].angular.z == pytest.approx(0.2) and driver.active == 'teleop'
    assert probe.msgs['/target/cmd_vel'] == []


def test_target_node_drives_the_target_through_the_driver(ros_context, executor):
    sim = SimNode(context=ros_context, parameter_overrides=[_param('real_time_factor', 4.0)])
    target = TargetNode(context=ros_context, parameter_overrides=[_param('use_sim_time', True)])
    driver = DriverNode(context=ros_context, namespace='/target',
                        parameter_overrides=[_param('use_sim_time', True)])
    for n in (sim, target, driver):
        executor.add_node(n)
    start = sim.scenario.target.start

    def moved():
        s = sim.world.state('target')
        return math.hypot(s.x_m - start[0], s.y_m - start[1]) > 0.3
    assert spin_until(executor, moved, timeout_s=15.0)
    assert sim.world.state('target').speed_mps <= sim.scenario.target.max_speed + 1e-9


def test_sim_node_refuses_bad_parameters(ros_context):
    with pytest.raises(ValueError, match='frame_drop_rate'):
        SimNode(context=ros_context, parameter_overrides=[_param('frame_drop_rate', 1.5)])
    with pytest.raises(ValueError, match='real_time_factor'):
        SimNode(context=ros_context, parameter_overrides=[_param('real_time_factor', 0.0)])


@pytest.fixture
def team_scenario(tmp_path, repo_root):
    with open(f'{repo_root}/config/scenarios/default.yaml', encoding='utf-8') as f:
        data = yaml.safe_load(f)
    one = data.pop('observer')
    data['observers'] = [dict(one, name='scout'),
                         dict(one, name='guard', start=[4.0, 1.2], sensor={'max_range': 5.0})]
    path = tmp_path / 'team.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return str(path)


def test_sim_node_namespaces_every_team_member(ros_context, executor, team_scenario):
    sim = SimNode(context=ros_context, parameter_overrides=[
        _param('real_time_factor', 4.0), _param('scenario', team_scenario)])
    topics = {f'/{n}/{t}': (kind, SENSOR_QOS) for n in ('scout', 'guard')
              for t, kind in (('odom', Odometry), ('ground_truth', Odometry),
                              ('camera/image_raw', Image), ('camera/scan', LaserScan))}
    probe = Probe(ros_context, topics)
    pub_node = Node('commander', context=ros_context)
    pub = pub_node.create_publisher(Twist, '/guard/drive/cmd_vel', COMMAND_QOS)
    for n in (sim, probe.node, pub_node):
        executor.add_node(n)
    assert spin_until(executor, lambda: all(probe.msgs.values()) and
                      pub.get_subscription_count() > 0)
    assert probe.msgs['/guard/camera/scan'][-1].header.frame_id == 'guard/camera'
    assert probe.msgs['/guard/camera/scan'][-1].range_max == pytest.approx(5.0)
    assert probe.msgs['/scout/odom'][-1].header.frame_id == 'scout/odom'
    go = Twist()
    go.linear.x = 0.5
    pub.publish(go)
    assert spin_until(executor, lambda: probe.msgs['/guard/ground_truth'][-1]
                      .pose.pose.position.x > 4.2)
    assert sim.world.state('scout').x_m == pytest.approx(sim.scenario.team[0].start[0],
                                                         abs=1e-6)
