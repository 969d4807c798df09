"""driver_node's command arbitration under a private context and executor."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from msg_adapters.sim import command_locks_from_ros, command_status_from_ros
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, String
from tracker_planner.nodes import common, driver_node
from tracker_planner.nodes.common import COMMAND_QOS, LATCHED_QOS
from tracker_planner.nodes.driver_node import DriverNode

TIMEOUT_S = 10.0
STATUS = '/observer/driver_node: command source'
#: The three sources' commands: (speed m/s, steer rate rad/s), each distinct.
COMMANDS = {'controller': (0.3, -0.2), 'calibration': (0.0, 0.8), 'teleop': (0.1, -0.5)}
TOPICS = {'controller': '/observer/cmd_vel', 'calibration': '/observer/calibration/cmd_vel',
          'teleop': '/observer/teleop/cmd_vel'}


def _twist(speed, rate):
    msg = Twist()
    msg.linear.x, msg.angular.z = float(speed), float(rate)
    return msg


@pytest.fixture
def executor(ros_context):
    ex = SingleThreadedExecutor(context=ros_context)
    yield ex
    for node in list(ex.get_nodes()):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()


class Bench:
    """The observer's driver, publishers for the three sources and a probe."""

    def __init__(self, ctx, executor, **params):
        overrides = [Parameter('control_period_s', value=0.02),
                     Parameter('diagnostics_period_s', value=0.5)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.driver = DriverNode(context=ctx, namespace='/observer',
                                 parameter_overrides=overrides)
        self.node = Node('sources', context=ctx)
        self.pubs = {n: self.node.create_publisher(Twist, t, COMMAND_QOS)
                     for n, t in TOPICS.items()}
        self.out, self.active, self.status = [], [], []
        self.node.create_subscription(Twist, '/observer/drive/cmd_vel',
                                      lambda m: self.out.append(m), COMMAND_QOS)
        self.node.create_subscription(String, '/observer/active_source',
                                      lambda m: self.active.append(m.data), LATCHED_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      COMMAND_QOS)
        self.executor = executor
        for n in (self.driver, self.node):
            executor.add_node(n)
        used = {s.topic for s in self.driver.driver.mux.sources}
        assert self.spin(lambda: all(p.get_subscription_count() > 0 for n, p in
                                     self.pubs.items() if TOPICS[n] in used) and self.active)

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name == STATUS:
                self.status.append(st)

    def spin(self, condition, timeout_s=TIMEOUT_S, sending=(), bad=(), commands=None):
        """Publish ``sending``'s commands (and NaN ones on ``bad``) at 20 Hz until done."""
        commands = {**COMMANDS, **(commands or {})}
        deadline = time.monotonic() + timeout_s
        next_s = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_s:
                next_s = time.monotonic() + 0.05
                for name in sending:
                    self.pubs[name].publish(_twist(*commands[name]))
                for name in bad:
                    self.pubs[name].publish(_twist(math.nan, 0.0))
                if sending:
                    self.last_sent_s = time.monotonic()
            self.executor.spin_once(timeout_sec=0.01)
            if condition():
                return True
        return False

    def now_active(self):
        return self.active[-1] if self.active else None

    def following(self, name):
        """True once the latest drive command carries source ``name``'s steer rate."""
        return self.out and self.out[-1].angular.z == pytest.approx(COMMANDS[name][1])


def _dedup(seq):
    return [x for i, x in enumerate(seq) if i == 0 or x != seq[i - 1]]


def test_three_interleaved_sources_hand_over_by_priority_and_back(
        ros_context, executor, monkeypatch):
    warnings = []
    original = driver_node.warn_throttled

    def recording(node, msg, **kw):
        warnings.append(msg)
        return original(node, msg, **kw)
    # The node's own warnings and those of the shared input checks (nodes.common).
    monkeypatch.setattr(driver_node, 'warn_throttled', recording)
    monkeypatch.setattr(common, 'warn_throttled', recording)
    b = Bench(ros_context, executor)
    assert b.active == ['']
    # The controller alone; NaN teleop commands are dropped, naming the topic, and do not
    # make teleop alive.
    assert b.spin(lambda: b.now_active() == 'controller' and b.following('controller'),
                  sending=['controller'], bad=['teleop'])
    assert b.spin(lambda: len(warnings) >= 1, sending=['controller'], bad=['teleop'])
    assert any('/observer/teleop/cmd_vel' in w and 'non-finite' in w for w in warnings)
    assert b.now_active() == 'controller'
    # Calibration's spin overrides the controller while both publish ...
    assert b.spin(lambda: b.now_active() == 'calibration' and b.following('calibration'),
                  sending=['controller', 'calibration'])
    n = len(b.out)
    b.spin(lambda: len(b.out) > n + 15, sending=['controller', 'calibration'])
    assert {round(m.angular.z, 9) for m in b.out[n:]} == {0.8}  # no chatter
    # ... and teleop overrides both.
    assert b.spin(lambda: b.now_active() == 'teleop' and b.following('teleop'),
                  sending=['controller', 'calibration', 'teleop'])
    n = len(b.out)
    b.spin(lambda: len(b.out) > n + 15, sending=['controller', 'calibration', 'teleop'])
    assert {round(m.angular.z, 9) for m in b.out[n:]} == {-0.5}
    # Teleop stops: calibration again, after teleop's 0.5 s timeout.
    teleop_last_s = b.last_sent_s
    assert b.spin(lambda: b.now_active() == 'calibration', sending=['controller',
                                                                    'calibration'])
    handover_s = time.monotonic() - teleop_last_s
    assert 0.45 <= handover_s <= 0.5 + 1.0, handover_s
    # Calibration ends with a stop: the controller again, after calibration's timeout.
    b.pubs['calibration'].publish(_twist(0.0, 0.0))
    assert b.spin(lambda: b.now_active() == 'controller' and b.following('controller'),
                  sending=['controller'])
    assert b.spin(lambda: b.out[-1].linear.x == pytest.approx(0.3), sending=['controller'])
    # Every source silent: the watchdog brakes to a stop, nothing is followed.
    assert b.spin(lambda: b.now_active() == '' and b.out[-1].linear.x == 0.0)
    assert b.out[-1].angular.z == 0.0
    assert _dedup(b.active) == ['', 'controller', 'calibration', 'teleop', 'calibration',
                                'controller', '']
    # /diagnostics told the same story, on every change and periodically in between.
    assert b.spin(lambda: b.status and b.status[-1].message.startswith('idle'))
    actives = [command_status_from_ros(st)[0] or '' for st in b.status]
    # /diagnostics is volatile: the first idle status may go out before the probe matched.
    assert _dedup(actives) in (_dedup(b.active), _dedup(b.active)[1:])
    assert actives.count('calibration') >= 2  # a periodic status while it was active
    levels = [st.level for st in b.status]
    assert DiagnosticStatus.WARN in levels and levels[-1] == DiagnosticStatus.OK
    _, sources = command_status_from_ros(b.status[-1])
    assert [(s.source.name, s.source.topic, s.source.priority) for s in sources] == [
        ('teleop', TOPICS['teleop'], 30), ('calibration', TOPICS['calibration'], 20),
        ('controller', TOPICS['controller'], 10)]
    assert not any(s.alive for s in sources)


def test_the_speed_ramps_across_a_hand_over(ros_context, executor):
    # The controller at 0.3 m/s, then teleop at 0.1 m/s: no jump, max_accel per period.
    b = Bench(ros_context, executor, max_accel_mps2=0.5)
    assert b.spin(lambda: b.out and b.out[-1].linear.x == pytest.approx(0.3),
                  sending=['controller'])
    n = len(b.out)
    assert b.spin(lambda: b.out[-1].linear.x == pytest.approx(0.1),
                  sending=['controller', 'teleop'])
    speeds = [m.linear.x for m in b.out[n - 1:]]
    assert sum(1 for v in speeds if 0.1 + 1e-6 < v < 0.3 - 1e-6) >= 2  # a ramp, not a jump
    assert all(b2 <= a + 1e-12 for a, b2 in zip(speeds, speeds[1:]))


def test_the_shipped_yaml_gives_the_declared_sources(repo_root):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file',
                                  f'{repo_root}/config/driver_node.yaml'])
    try:
        node = DriverNode(context=ctx, namespace='/observer')
        plain = DriverNode(context=ctx, namespace='/target')
        got = [(s.name, s.topic, s.priority, s.timeout_s) for s in node.driver.mux.sources]
        assert got == [('teleop', '/observer/teleop/cmd_vel', 30, 0.5),
                       ('calibration', '/observer/calibration/cmd_vel', 20, 0.5),
                       ('controller', '/observer/cmd_vel', 10, 0.2)]
        assert node.get_parameter('use_sim_time').value is True
        assert [s.topic for s in plain.driver.mux.sources] == [
            '/target/teleop/cmd_vel', '/target/calibration/cmd_vel', '/target/cmd_vel']
        # controller_node's stop lock: over the controller, under calibration and teleop,
        # no heartbeat (so the target's, which nothing publishes, stays open)
        assert [(k.name, k.topic, k.priority, k.timeout_s)
                for k in node.driver.mux.locks] == [
            ('controller_stop', '/observer/controller/stop', 15, 0.0)]
        assert not plain.driver.mux.engaged('controller_stop', 1e9)
        node.destroy_node()
        plain.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_declared_defaults_match_the_shipped_yaml(ros_context, repo_root):
    import yaml
    with open(f'{repo_root}/config/driver_node.yaml', encoding='utf-8') as f:
        params = yaml.safe_load(f)['/**/driver_node']['ros__parameters']
    node = DriverNode(context=ros_context, namespace='/observer')
    try:
        flat = {k: v for k, v in params.items()
                if k not in ('source', 'lock', 'use_sim_time')}
        for group in ('source', 'lock'):
            for name, fields in params[group].items():
                flat.update({f'{group}.{name}.{k}': v for k, v in fields.items()})
        for key, value in flat.items():
            assert node.get_parameter(key).value == value, key
    finally:
        node.destroy_node()


@pytest.mark.parametrize('params, match', [
    ({'sources': ['controller', 'nav']}, 'source.nav.topic'),
    ({'sources': ['controller', 'nav'], 'source.nav.topic': 'nav/cmd_vel',
      'source.nav.priority': 10}, 'priority 10'),
    ({'source.teleop.topic': 'cmd_vel'}, 'topic /observer/cmd_vel'),
    ({'source.teleop.timeout_s': math.inf}, 'source.teleop'),
    ({'source.teleop.timeout_s': math.nan}, 'source.teleop'),
    ({'diagnostics_period_s': 0.0}, 'diagnostics_period_s'),
    ({'locks': ['controller_stop', 'estop']}, 'lock.estop.topic'),
    ({'lock.controller_stop.priority': 10}, 'priority 10'),
    ({'lock.controller_stop.topic': 'cmd_vel'}, 'topic /observer/cmd_vel'),
    ({'lock.controller_stop.timeout_s': -1.0}, 'lock.controller_stop'),
])
def test_bad_source_parameters_are_refused_naming_the_parameter(ros_context, params, match):
    with pytest.raises(ValueError, match=match):
        DriverNode(context=ros_context, namespace='/observer',
                   parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_a_custom_source_list_is_arbitrated(ros_context, executor):
    # Two sources of a user's own: nav (priority 5) under joystick (priority 50).
    b = Bench(ros_context, executor, **{
        'sources': ['nav', 'joystick'],
        'source.nav.topic': 'cmd_vel', 'source.nav.priority': 5,
        'source.joystick.topic': 'teleop/cmd_vel', 'source.joystick.priority': 50,
        'source.joystick.timeout_s': 0.3})
    assert [s.name for s in b.driver.driver.mux.sources] == ['joystick', 'nav']
    assert b.driver.driver.mux.source('nav').timeout_s == pytest.approx(0.2)  # cmd_timeout_s
    assert b.spin(lambda: b.now_active() == 'nav', sending=['controller'])
    assert b.spin(lambda: b.now_active() == 'joystick', sending=['controller', 'teleop'])
    assert b.spin(lambda: b.now_active() == 'nav', sending=['controller'])


def test_a_stand_alone_calibration_spin_overrides_the_controller_then_hands_back(
        ros_context, executor):
    # sim_node, the observer's driver, calibration_node with spin true, and a controller
    # that keeps asking for the opposite turn all along: the spin is followed alone (no
    # chatter between the two), then the controller takes over again.
    from tracker_planner.nodes.calibration_node import CalibrationNode
    from tracker_planner.nodes.sim_node import SimNode
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('real_time_factor', value=1.0)])
    sim_time = [Parameter('use_sim_time', value=True)]
    driver = DriverNode(context=ros_context, namespace='/observer', parameter_overrides=[
        *sim_time, Parameter('control_period_s', value=0.02)])
    calib = CalibrationNode(context=ros_context, parameter_overrides=[
        *sim_time, Parameter('spin', value=True), Parameter('spin_turns', value=0.3),
        Parameter('output_path', value=''), Parameter('target_nodes', value=[''])])
    controller = Node('controller', context=ros_context)
    pub = controller.create_publisher(Twist, '/observer/cmd_vel', COMMAND_QOS)
    controller.create_timer(0.1, lambda: pub.publish(_twist(0.0, -0.6)))
    out, active = [], []
    probe = Node('probe', context=ros_context)
    probe.create_subscription(Twist, '/observer/drive/cmd_vel',
                              lambda m: out.append((driver.active, m.angular.z)), COMMAND_QOS)
    probe.create_subscription(String, '/observer/active_source',
                              lambda m: active.append(m.data), LATCHED_QOS)
    for n in (sim, driver, controller, probe):
        executor.add_node(n)
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline and 'controller' not in active:
        executor.spin_once(timeout_sec=0.01)
    assert active[-1] == 'controller'
    executor.add_node(calib)  # the calibration starts while the controller drives
    yaw = []

    def back_to_the_controller():
        yaw.append((driver.active, sim.world.state('observer').yaw_rad))
        return calib.phase == 'done' and active and active[-1] == 'controller' and \
            len([a for a in _dedup(active) if a]) >= 3
    deadline = time.monotonic() + 40.0
    while time.monotonic() < deadline and not back_to_the_controller():
        executor.spin_once(timeout_sec=0.01)
    assert back_to_the_controller(), (calib.phase, active)
    assert [a for a in _dedup(active) if a] == ['controller', 'calibration', 'controller']
    spin = [w for a, w in out if a == 'calibration']
    # the spin's rate until its final stop, and never the controller's turn in between
    assert spin and {round(w, 9) for w in spin} <= {0.8, 0.0}
    assert spin.count(0.8) >= 0.3 * 2 * math.pi / 0.8 / 0.02 * 0.5
    first_stop = spin.index(0.0)
    assert all(w == 0.0 for w in spin[first_stop:])
    assert [w for a, w in out if a == 'controller'][-1] == pytest.approx(-0.6)
    # the robot turned about the spin (0.3 turn) while calibration drove it
    turned = [y for a, y in yaw if a == 'calibration']
    unwrapped = [0.0]
    for y0, y1 in zip(turned, turned[1:]):
        unwrapped.append(unwrapped[-1] + math.remainder(y1 - y0, 2 * math.pi))
    assert unwrapped[-1] == pytest.approx(0.3 * 2 * math.pi, abs=0.35)
    assert calib.result is not None and calib.result.n_bearings > 0


LOCK = '/observer/controller/stop'


def test_the_controller_lock_brakes_at_the_watchdog_deceleration_and_releases(
        ros_context, executor):
    b = Bench(ros_context, executor, max_accel_mps2=0.8, watchdog_decel_mps2=4.0)
    lock = b.node.create_publisher(Bool, LOCK, LATCHED_QOS)
    fast = {'controller': (0.6, 0.0)}
    assert b.spin(lambda: b.out and b.out[-1].linear.x == pytest.approx(0.6),
                  sending=['controller'], commands=fast)
    lock.publish(Bool(data=True))
    n = len(b.out)
    # the controller keeps talking, and is blocked: the emergency brake, at once
    assert b.spin(lambda: b.now_active() == '' and b.out[-1].linear.x == 0.0,
                  sending=['controller'], commands=fast)
    speeds = [m.linear.x for m in b.out[n:]]
    drops = [a - c for a, c in zip(speeds, speeds[1:]) if a > c]
    assert max(drops) > 0.8 * 0.02 * 2   # harder than the 0.8 m/s^2 ramp ...
    assert max(drops) <= 4.0 * 0.1      # ... and no jump (at most ~one late period)
    assert all(c <= a for a, c in zip(speeds, speeds[1:]))
    assert b.spin(lambda: b.status and 'lock controller_stop engaged' in
                  b.status[-1].message, sending=['controller'], commands=fast)
    # teleop (above the lock) still drives
    assert b.spin(lambda: b.now_active() == 'teleop', sending=['controller', 'teleop'])
    # released: the controller is followed again
    lock.publish(Bool(data=False))
    assert b.spin(lambda: b.now_active() == 'controller', sending=['controller'])
    st = b.status[-1]
    assert b.spin(lambda: b.status[-1] is not st, sending=['controller'])
    (state,) = command_locks_from_ros(b.status[-1])
    assert state.lock.topic == LOCK and not state.engaged


def test_a_lock_applies_on_arrival_not_at_the_next_period(ros_context, executor):
    # A 30 s period: only the lock's own update can stop following the controller here.
    b = Bench(ros_context, executor, control_period_s=30.0)
    lock = b.node.create_publisher(Bool, LOCK, LATCHED_QOS)
    assert b.spin(lambda: b.driver.driver.mux.alive(
        'controller', b.driver.get_clock().now().nanoseconds * 1e-9),
                  sending=['controller'])
    b.driver.on_timer()
    assert b.spin(lambda: b.now_active() == 'controller')
    lock.publish(Bool(data=True))
    assert b.spin(lambda: b.now_active() == '', timeout_s=5.0, sending=['controller'])


def test_a_latched_lock_reaches_a_driver_started_later(ros_context, executor):
    node = Node('locker', context=ros_context)
    executor.add_node(node)
    lock = node.create_publisher(Bool, LOCK, LATCHED_QOS)
    lock.publish(Bool(data=True))
    b = Bench(ros_context, executor)
    assert b.spin(lambda: b.driver.driver.mux.engaged('controller_stop', 0.0))
    b.spin(lambda: False, timeout_s=0.3, sending=['controller'])
    assert b.now_active() == ''
    assert b.spin(lambda: b.now_active() == 'calibration', sending=['controller',
                                                                    'calibration'])
