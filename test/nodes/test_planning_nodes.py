"""planner_node and controller_node under a private rclpy context and executor."""

import math

from conftest import spin_until
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
from msg_adapters.planning import belief_to_ros, diagnostics_from_ros, observer_to_ros
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, Float64
from tracker_planner.nodes import controller_node
from tracker_planner.nodes.common import COMMAND_QOS, LIVELY_COMMAND_QOS
from tracker_planner.nodes.controller_node import ControllerNode
from tracker_planner.nodes.planner_node import PlannerNode
from tracker_planner.strategies import ObserverState, TargetBelief

TIMEOUT_S = 30.0


@pytest.fixture
def harness(ros_context):
    nodes = []
    ex = SingleThreadedExecutor(context=ros_context)

    def add(node):
        nodes.append(node)
        ex.add_node(node)
        return node
    yield ros_context, ex, add
    ex.shutdown()
    for n in nodes:
        n.destroy_node()


def _stamp_now(node):
    return node.get_clock().now().nanoseconds * 1e-9


def test_planner_publishes_goal_plan_score_and_diagnostics(harness):
    ctx, ex, add = harness
    add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='max_escape_time'),
        Parameter('planning_period_s', value=0.1)]))
    probe = add(Node('probe', context=ctx))
    got = {}
    for topic, kind in (('/planner/goal', PoseStamped), ('/planner/plan', Path),
                        ('/planner/score', Float64)):
        probe.create_subscription(kind, topic, lambda m, t=topic: got.__setitem__(t, m),
                                  COMMAND_QOS)
    from diagnostic_msgs.msg import DiagnosticArray
    # The decision's status (the start-up statuses before it say 'ready' or 'loading').
    probe.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: got.__setitem__('diag', m)
                              if m.status and m.status[0].name == 'planner_node: decision'
                              else None, COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)

    def feed():
        t = _stamp_now(probe)
        pub_t.publish(belief_to_ros(TargetBelief((3.5, 1.2), stamp_s=t)))
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))
        return len(got) == 4

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: len(got) == 4, timeout_s=TIMEOUT_S)
    assert got['/planner/goal'].header.frame_id == 'map'
    assert len(got['/planner/plan'].poses) >= 2
    kv = diagnostics_from_ros(got['diag'])
    assert kv['strategy'] == 'max_escape_time' and kv['score_name'] == 't_esc_s'
    assert float(kv['decision_time_ms']) > 0
    assert got['/planner/score'].data > 0


def test_planner_drops_bad_messages_and_keeps_running(harness):
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='chase'), Parameter('planning_period_s', value=0.1)]))
    probe = add(Node('probe2', context=ctx))
    goals = []
    probe.create_subscription(PoseStamped, '/planner/goal', goals.append, COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    phase = {'good': False}

    def feed():
        t = _stamp_now(probe)
        bad = belief_to_ros(TargetBelief((3.5, 1.2), stamp_s=t))
        bad.pose.pose.position.x = math.nan
        pub_t.publish(bad)
        wrong = observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t), frame_id='odom')
        pub_o.publish(wrong)
        if phase['good']:
            pub_t.publish(belief_to_ros(TargetBelief((3.5, 1.2), stamp_s=t)))
            pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))

    probe.create_timer(0.05, feed)
    assert not spin_until(ex, lambda: goals, timeout_s=1.5)
    assert planner.step.belief is None and planner.step.observer is None
    phase['good'] = True
    assert spin_until(ex, lambda: goals, timeout_s=TIMEOUT_S)


def test_controller_follows_a_goal_and_holds_still_when_it_goes_stale(harness):
    ctx, ex, add = harness
    add(ControllerNode(context=ctx, parameter_overrides=[
        Parameter('stale_after_s', value=0.6), Parameter('control_period_s', value=0.05)]))
    probe = add(Node('probe3', context=ctx))
    cmds = []
    probe.create_subscription(Twist, '/cmd_vel_probe', cmds.append, COMMAND_QOS)
    probe.create_subscription(Twist, '/observer/cmd_vel', cmds.append, COMMAND_QOS)
    pub_g = probe.create_publisher(PoseStamped, '/planner/goal', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    state = {'goals': True}

    def feed():
        t = _stamp_now(probe)
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))
        if state['goals']:
            g = PoseStamped()
            g.header.frame_id = 'map'
            g.pose.position.x, g.pose.position.y = 2.5, 1.2
            g.pose.orientation.w = 1.0
            pub_g.publish(g)

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: any(c.linear.x > 0.2 for c in cmds), timeout_s=TIMEOUT_S)
    state['goals'] = False
    n = len(cmds)
    assert spin_until(ex, lambda: len(cmds) > n + 5 and cmds[-1].linear.x == 0.0
                      and cmds[-1].angular.z == 0.0, timeout_s=TIMEOUT_S)


def test_planner_decides_on_each_new_image_not_on_a_timer(harness):
    ctx, ex, add = harness
    # A fallback timer of 1000 s never fires here: every goal comes from an image event.
    add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='chase'), Parameter('planning_period_s', value=0.01),
        Parameter('fallback_period_s', value=1000.0)]))
    probe = add(Node('probe4', context=ctx))
    goals = []
    probe.create_subscription(PoseStamped, '/planner/goal', goals.append, COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_d = probe.create_publisher(Bool, '/target/detected', COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    mode = {'images': False}

    def feed():
        t = _stamp_now(probe)
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))
        pub_t.publish(belief_to_ros(TargetBelief((3.5, 1.2), stamp_s=t)))
        if mode['images']:
            pub_d.publish(Bool(data=True))

    probe.create_timer(0.05, feed)
    # Estimates alone (the tracker's timer predictions) trigger no decision.
    assert not spin_until(ex, lambda: goals, timeout_s=1.5)
    mode['images'] = True
    assert spin_until(ex, lambda: len(goals) >= 3, timeout_s=TIMEOUT_S)


def test_lost_target_is_planned_from_the_last_image_that_saw_it(harness):
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='chase'), Parameter('planning_period_s', value=0.01)]))
    seen_by_strategy = []
    decide = planner.strategy.decide

    def spy(observer, belief, time_s):
        seen_by_strategy.append(belief)
        return decide(observer, belief, time_s)
    planner.strategy.decide = spy
    probe = add(Node('probe_lost', context=ctx))
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_d = probe.create_publisher(Bool, '/target/detected', COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    mode = {'seen': True, 'stamp_seen': None}

    def feed():
        t = _stamp_now(probe)
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))
        if mode['seen']:
            mode['stamp_seen'] = t
            pub_t.publish(belief_to_ros(TargetBelief((3.5, 1.2), (0.4, 0.0), stamp_s=t)))
        else:   # the tracker's prediction drifts on (here into the wall at x = 12)
            pub_t.publish(belief_to_ros(TargetBelief((30.0, 1.2), (0.4, 0.0), stamp_s=t)))
        pub_d.publish(Bool(data=mode['seen']))

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: any(b.visible for b in seen_by_strategy), timeout_s=TIMEOUT_S)
    mode['seen'] = False
    n = len(seen_by_strategy)
    assert spin_until(ex, lambda: sum(not b.visible for b in seen_by_strategy[n:]) >= 3,
                      timeout_s=TIMEOUT_S)
    lost = [b for b in seen_by_strategy[n:] if not b.visible]
    assert all(b.position == pytest.approx((3.5, 1.2)) for b in lost), lost
    assert all(b.stamp_s <= mode['stamp_seen'] + 1e-6 for b in lost)


def test_controller_publishes_at_once_when_a_goal_arrives(harness):
    ctx, ex, add = harness
    # A 1000 s control period: the timer never ticks, so commands come from goal events.
    add(ControllerNode(context=ctx, parameter_overrides=[
        Parameter('control_period_s', value=1000.0)]))
    probe = add(Node('probe5', context=ctx))
    cmds = []
    probe.create_subscription(Twist, '/observer/cmd_vel', cmds.append, COMMAND_QOS)
    pub_g = probe.create_publisher(PoseStamped, '/planner/goal', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)

    def feed():
        t = _stamp_now(probe)
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))
        g = PoseStamped()
        g.header.frame_id = 'map'
        g.header.stamp = probe.get_clock().now().to_msg()
        g.pose.position.x, g.pose.position.y = 2.5, 1.2
        g.pose.orientation.w = 1.0
        pub_g.publish(g)

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: len(cmds) >= 3, timeout_s=TIMEOUT_S)
    assert any(c.linear.x > 0 for c in cmds)


# --------------------------------------------------------------- strategy-specific parameters

def _described(node, name):
    desc = node.describe_parameter(name)
    return desc.description


def test_planner_declares_and_passes_the_strategy_parameters(harness):
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='chase'), Parameter('chase.distance_m', value=0.7),
        # Another strategy's section in the same params file is ignored.
        Parameter('offline.no_such_key', value=1)]))
    assert planner.strategy.param('distance_m') == pytest.approx(0.7)
    assert planner.get_parameter('chase.distance_m').value == pytest.approx(0.7)
    assert 'double' in _described(planner, 'chase.distance_m')
    assert not planner.has_parameter('offline.no_such_key')


def test_planner_strategy_parameter_defaults_are_declared_not_forced(harness):
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='max_escape_time'),
        Parameter('planning_period_s', value=0.1)]))
    for key in ('distance', 't_cap_s', 'resolution_m'):
        assert planner.has_parameter(f'max_escape_time.{key}')
    # Unset keys keep the strategy's own defaults (nothing passed to it).
    assert planner.strategy.params == {}


@pytest.mark.parametrize('override, words', [
    (Parameter('chase.distanse_m', value=0.7), ['chase.distanse_m', 'chase.distance_m']),
    (Parameter('chase.distance_m', value=1), ['chase.distance_m', 'double', '1.0']),
    (Parameter('chase.distance_m', value='far'), ['chase.distance_m', 'double', 'far']),
])
def test_planner_rejects_unknown_or_ill_typed_strategy_parameters(ros_context, override, words):
    from tracker_planner.errors import InputError
    with pytest.raises(InputError) as err:
        PlannerNode(context=ros_context, parameter_overrides=[
            Parameter('strategy', value='chase'), override])
    for w in words:
        assert w in str(err.value)


def test_planner_rejects_a_bad_strategy_value_naming_it(ros_context):
    from tracker_planner.errors import InputError
    with pytest.raises(InputError, match='execution'):
        PlannerNode(context=ros_context, parameter_overrides=[
            Parameter('strategy', value='optimal_worst_case'),
            Parameter('optimal_worst_case.execution', value='teleport')])


def _first_goal(ex, probe, observer=(1.5, 1.2), target=(3.5, 1.2)):
    got = {}
    probe.create_subscription(PoseStamped, '/planner/goal',
                              lambda m: got.setdefault('goal', m), COMMAND_QOS)
    probe.create_subscription(Float64, '/planner/score',
                              lambda m: got.setdefault('score', m), COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)

    def feed():
        t = _stamp_now(probe)
        pub_t.publish(belief_to_ros(TargetBelief(target, stamp_s=t)))
        pub_o.publish(observer_to_ros(ObserverState(observer, 0.0, 0.0, t)))

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: len(got) == 2, timeout_s=TIMEOUT_S)
    return got['goal'], got['score'].data


def test_planner_optimal_worst_case_runs_from_a_policy_file(harness, tmp_path):
    from dataclasses import replace
    from tracker_planner.optimal.solver import WORST
    from tracker_planner.optimal.strategies import make_optimal_table
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.scenario import load_scenario
    sc = load_scenario(resolve_scenario('default'))
    table = make_optimal_table(sc, WORST, resolution_m=0.75, discount=0.9)
    path = replace(table, meta={**table.meta, 'marker': 'from-file'}).save(tmp_path / 'p.npz')
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='optimal_worst_case'),
        Parameter('planning_period_s', value=0.1),
        Parameter('optimal_worst_case.policy_file', value=str(path)),
        Parameter('optimal_worst_case.execution', value='interpolate')]))
    assert planner.strategy.table.meta['marker'] == 'from-file'
    assert planner.strategy.execution == 'interpolate'
    assert planner.strategy.table.resolution_m == pytest.approx(0.75)
    goal, score = _first_goal(ex, add(Node('probe_opt', context=ctx)))
    assert goal.header.frame_id == 'map' and score <= 0.0


def test_planner_offline_follows_its_plan_file(harness, tmp_path):
    import json
    plan = tmp_path / 'plan.json'
    # plan_offline --json keys: stage 3 (the last point) is a lost stage.
    plan.write_text(json.dumps({'observer_path': [[1.0, 1.0], [2.0, 1.0], [2.5, 1.5]],
                                'lost_stages': [3]}))
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='offline'), Parameter('planning_period_s', value=0.1),
        Parameter('offline.plan_file', value=str(plan))]))
    assert planner.strategy.params == {'plan_file': str(plan)}
    # The node clock is far past the plan's 3 stages: the goal is its last point.
    goal, score = _first_goal(ex, add(Node('probe_off', context=ctx)))
    assert (goal.pose.position.x, goal.pose.position.y) == pytest.approx((2.5, 1.5))
    assert score == 0.0


def test_planner_offline_bad_plan_file_names_the_file(ros_context, tmp_path):
    from tracker_planner.errors import InputError
    bad = tmp_path / 'bad.json'
    bad.write_text('{"observer_path": [[1, 2, 3]]}')
    with pytest.raises(InputError, match='bad.json: observer_path'):
        PlannerNode(context=ros_context, parameter_overrides=[
            Parameter('strategy', value='offline'),
            Parameter('offline.plan_file', value=str(bad))])


def test_planner_reads_strategy_parameters_from_a_params_file(tmp_path):
    import rclpy
    params = tmp_path / 'planner.yaml'
    params.write_text('planner_node:\n  ros__parameters:\n    strategy: chase\n'
                      '    chase:\n      distance_m: 0.9\n'
                      '    offline:\n      plan_file: /nonexistent.json\n')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(params)])
    try:
        planner = PlannerNode(context=ctx)
        assert planner.strategy.params == {'distance_m': pytest.approx(0.9)}
        planner.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


# ----------------------------------------------------------------------- strategy plugins
def test_planner_runs_an_installed_plugin_with_its_typed_parameter(harness, strategy_plugins):
    ctx, ex, add = harness
    planner = add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('strategy', value='standoff'), Parameter('planning_period_s', value=0.1),
        Parameter('standoff.standoff_m', value=0.9)]))
    assert type(planner.strategy).__name__ == 'StandoffStrategy'
    assert planner.strategy.standoff_m == pytest.approx(0.9)
    assert _described(planner, 'standoff.standoff_m') == \
        'Distance (m) to keep from the target. (double, default 1.2)'
    goal, score = _first_goal(ex, add(Node('probe_plugin', context=ctx)))
    assert goal.header.frame_id == 'map'
    # From (1.5, 1.2) toward the standoff point 0.9 m before the target at (3.5, 1.2).
    assert 1.5 < goal.pose.position.x <= 2.6 and score > -1000.0


def test_planner_takes_module_attr_with_its_parameters_under_a_ros_safe_name(
        ros_context, strategy_plugins):
    planner = PlannerNode(context=ros_context, parameter_overrides=[
        Parameter('strategy', value='example_strategy_plugin:standoff_near'),
        Parameter('example_strategy_plugin.standoff_near.standoff_m', value=0.7)])
    try:
        assert planner.strategy.name == 'example_strategy_plugin:standoff_near'
        assert planner.strategy.standoff_m == pytest.approx(0.7)
    finally:
        planner.destroy_node()


@pytest.mark.parametrize('overrides, words', [
    ([Parameter('strategy', value='not_a_strategy')],
     ['strategy plugin not_a_strategy', 'is not a subclass']),
    ([Parameter('strategy', value='example_strategy_plugin:Nope')],
     ["module example_strategy_plugin has no attribute 'Nope'"]),
    ([Parameter('strategy', value='standoff'), Parameter('standoff.standoff_m', value='far')],
     ['standoff.standoff_m', 'double', 'far']),
    ([Parameter('strategy', value='standoff'), Parameter('standoff.standoff_m', value=-1.0)],
     ['strategy plugin standoff', 'bad parameters', 'standoff_m must be']),
])
def test_planner_refuses_a_bad_plugin_naming_it(ros_context, strategy_plugins, overrides,
                                                words):
    from tracker_planner.errors import InputError
    with pytest.raises(InputError) as err:
        PlannerNode(context=ros_context, parameter_overrides=overrides)
    for w in words:
        assert w in str(err.value)


def test_planner_process_refuses_a_bad_plugin_in_one_line_with_exit_code_2(strategy_plugins):
    import subprocess
    import sys
    done = subprocess.run([sys.executable, '-m', 'tracker_planner.nodes.planner_node',
                           '--ros-args', '-p', 'strategy:=broken_import'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr, done.stderr
    assert lines[0].startswith('planner_node: error: strategy plugin broken_import ')
    assert 'ModuleNotFoundError' in lines[0]


# ------------------------------------------------------------------------------- turret

def _cone_scenario(tmp_path, fov=1.2):
    from tracker_planner.resources import resolve_scenario
    text = resolve_scenario('default').read_text()
    assert 'sensor: {min_range: 0.3, max_range: 6.0}' in text
    path = tmp_path / 'cone.yaml'
    path.write_text(text.replace('sensor: {min_range: 0.3, max_range: 6.0}',
                                 f'sensor: {{min_range: 0.3, max_range: 6.0, fov: {fov}}}'))
    return str(path)


def test_controller_turns_a_cone_turret_toward_the_estimate(harness, tmp_path):
    from tracker_planner.nodes.driver_node import DriverNode
    ctx, ex, add = harness
    cone = _cone_scenario(tmp_path)
    add(ControllerNode(context=ctx, parameter_overrides=[
        Parameter('scenario', value=cone), Parameter('control_period_s', value=0.05)]))
    add(DriverNode(context=ctx, namespace='/observer',
                   parameter_overrides=[Parameter('scenario', value=cone)]))
    probe = add(Node('probe_turret', context=ctx))
    turret, relayed = [], []
    probe.create_subscription(Float64, '/observer/turret/cmd_vel',
                              lambda m: turret.append(m.data), COMMAND_QOS)
    probe.create_subscription(Float64, '/observer/drive/turret/cmd_vel',
                              lambda m: relayed.append(m.data), COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    # The camera looks along +x; the estimate is straight to the left (+90 deg).
    state = {'yaw': 0.0}

    def feed():
        t = _stamp_now(probe)
        pub_t.publish(belief_to_ros(TargetBelief((1.5, 3.2), stamp_s=t)))
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), state['yaw'], 0.0, t)))

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: any(r > 1.0 for r in turret)
                      and any(r > 1.0 for r in relayed), timeout_s=TIMEOUT_S)
    # Past the target's bearing the turret turns back: it aims at the estimate.
    state['yaw'] = math.pi / 2 + 0.4
    n = len(turret)
    assert spin_until(ex, lambda: len(turret) > n + 3 and turret[-1] < -0.5, timeout_s=TIMEOUT_S)
    assert max(abs(r) for r in relayed) <= 3.0 + 1e-9


def test_driver_turret_watchdog_clips_and_stops(harness, tmp_path):
    from tracker_planner.nodes.driver_node import DriverNode
    ctx, ex, add = harness
    add(DriverNode(context=ctx, namespace='/observer', parameter_overrides=[
        Parameter('scenario', value=_cone_scenario(tmp_path))]))
    probe = add(Node('probe_watchdog', context=ctx))
    relayed = []
    probe.create_subscription(Float64, '/observer/drive/turret/cmd_vel',
                              lambda m: relayed.append(m.data), COMMAND_QOS)
    pub = probe.create_publisher(Float64, '/observer/turret/cmd_vel', COMMAND_QOS)
    state = {'on': True}
    probe.create_timer(0.05, lambda: state['on'] and pub.publish(Float64(data=5.0)))
    assert spin_until(ex, lambda: relayed and relayed[-1] == pytest.approx(3.0),
                      timeout_s=TIMEOUT_S)
    state['on'] = False
    assert spin_until(ex, lambda: relayed[-1] == 0.0, timeout_s=TIMEOUT_S)


def test_controller_sends_no_turret_command_for_an_omni_sensor(harness):
    ctx, ex, add = harness
    ctrl = add(ControllerNode(context=ctx, parameter_overrides=[
        Parameter('control_period_s', value=0.05)]))
    probe = add(Node('probe_omni', context=ctx))
    turret, cmds = [], []
    probe.create_subscription(Float64, '/observer/turret/cmd_vel', turret.append, COMMAND_QOS)
    probe.create_subscription(Twist, '/observer/cmd_vel', cmds.append, COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)

    def feed():
        t = _stamp_now(probe)
        pub_t.publish(belief_to_ros(TargetBelief((1.5, 3.2), stamp_s=t)))
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: len(cmds) >= 10, timeout_s=TIMEOUT_S)
    assert turret == [] and ctrl.pub_turret is None
    assert ctrl.count_publishers('/observer/turret/cmd_vel') == 0


def test_sim_turns_the_turret_on_command_and_stops_it_after_the_timeout(harness):
    from tracker_planner.nodes.sim_node import SimNode
    ctx, ex, add = harness
    sim = add(SimNode(context=ctx, parameter_overrides=[
        Parameter('real_time_factor', value=4.0), Parameter('cmd_timeout_s', value=0.5)]))
    probe = add(Node('probe_sim_turret', context=ctx))
    pub = probe.create_publisher(Float64, '/observer/drive/turret/cmd_vel', COMMAND_QOS)
    state = {'on': True}
    probe.create_timer(0.05, lambda: state['on'] and pub.publish(Float64(data=1.0)))
    yaw0 = sim.world.state('observer').yaw_rad
    start = sim.scenario.observer.start
    # The turret (base_link yaw) turns CCW while the robot stays where it is.
    assert spin_until(ex, lambda: sim.world.state('observer').yaw_rad > yaw0 + 0.5,
                      timeout_s=TIMEOUT_S)
    s = sim.world.state('observer')
    assert (s.x_m, s.y_m) == pytest.approx(start, abs=1e-3)
    state['on'] = False
    # No turret command for cmd_timeout_s (sim time): the turret stops.
    assert spin_until(ex, lambda: sim.held['observer'].current(sim.world.time_s)[2] == 0.0,
                      timeout_s=TIMEOUT_S)
    y1 = sim.world.state('observer').yaw_rad
    t1 = sim.world.time_s
    assert spin_until(ex, lambda: sim.world.time_s > t1 + 0.5, timeout_s=TIMEOUT_S)
    assert sim.world.state('observer').yaw_rad == pytest.approx(y1, abs=1e-6)


def test_cone_turret_closed_loop_through_driver_and_sim_faces_the_estimate(harness, tmp_path):
    # controller -> /observer/turret/cmd_vel -> driver -> drive/turret/cmd_vel -> sim; the
    # probe stands in for the localizer (ground truth as /observer/pose).
    from msg_adapters.geometry import odometry_from_ros
    from tracker_planner.nodes.common import SENSOR_QOS
    from tracker_planner.nodes.driver_node import DriverNode
    from tracker_planner.nodes.sim_node import SimNode
    from tracker_planner.pose import wrap_angle
    ctx, ex, add = harness
    cone = _cone_scenario(tmp_path)
    sim = add(SimNode(context=ctx, parameter_overrides=[
        Parameter('scenario', value=cone), Parameter('real_time_factor', value=2.0)]))
    add(DriverNode(context=ctx, namespace='/observer',
                   parameter_overrides=[Parameter('scenario', value=cone)]))
    add(ControllerNode(context=ctx, parameter_overrides=[
        Parameter('scenario', value=cone), Parameter('control_period_s', value=0.05)]))
    probe = add(Node('probe_turret_loop', context=ctx))
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    target = (1.5, 3.2)  # straight to the left of the observer's start (1.5, 1.2), heading 0

    def relay(msg):
        _, pose, _ = odometry_from_ros(msg)
        t = _stamp_now(probe)
        pub_o.publish(observer_to_ros(ObserverState((pose.x_m, pose.y_m), pose.yaw_rad, 0.0, t)))
        pub_t.publish(belief_to_ros(TargetBelief(target, stamp_s=t)))

    probe.create_subscription(Odometry, '/observer/ground_truth', relay, SENSOR_QOS)
    bearing = math.atan2(target[1] - 1.2, target[0] - 1.5)

    def error():
        return abs(wrap_angle(sim.world.state('observer').yaw_rad - bearing))
    assert error() > 1.0
    assert spin_until(ex, lambda: error() < 0.05, timeout_s=TIMEOUT_S)
    t1 = sim.world.time_s
    assert spin_until(ex, lambda: sim.world.time_s > t1 + 1.0, timeout_s=TIMEOUT_S)
    s = sim.world.state('observer')
    assert error() < 0.05 and (s.x_m, s.y_m) == pytest.approx((1.5, 1.2), abs=0.01)


def test_controller_speed_ramp_survives_goal_events_after_ticks(ros_context, monkeypatch):
    """Goal events 5 ms after each tick, odometry lagging at 0.05 m/s: the ramp still climbs."""
    node = ControllerNode(context=ros_context)
    try:
        clock = [10.0]
        sent = []
        monkeypatch.setattr(controller_node, 'now_s', lambda _node: clock[0])
        monkeypatch.setattr(node.pub, 'publish', sent.append)
        odom = Odometry()
        odom.header.frame_id, odom.child_frame_id = 'observer/odom', 'observer/base_link'
        odom.pose.pose.orientation.w = 1.0
        odom.twist.twist.linear.x = 0.05
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x, goal.pose.position.y = 5.5, 1.2
        goal.pose.orientation.w = 1.0
        for _ in range(20):
            clock[0] += 0.1
            node.on_pose(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, clock[0])))
            node.on_odom(odom)
            node.on_timer()
            clock[0] += 0.005
            goal.header.stamp.sec = int(clock[0])
            goal.header.stamp.nanosec = int((clock[0] % 1.0) * 1e9)
            node.on_goal(goal)
        speeds = [m.linear.x for m in sent]
        # 0.8 m/s^2 over 2 s of ticks reaches the scenario's 0.6 m/s top speed.
        assert max(speeds) == pytest.approx(0.6, abs=1e-9)
        assert all(b - a <= 0.8 * 0.1 + 1e-9 for a, b in zip(speeds, speeds[1:]))
    finally:
        node.destroy_node()
