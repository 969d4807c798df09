"""
node_container: several nodes in one process, each with its own name, parameters and topics.

The container runs both drivers (same node name, two namespaces) and the
controller, wired from config/trial.yaml as run_trial wires them; the test
looks at them from another process through the graph and the parameter
services.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from tracker_planner.resources import resolve_scenario
from tracker_planner.trial.wiring import container_command, load_trial_config, node_wiring

NODES = {('/observer', 'driver_node'): 0.3, ('/target', 'driver_node'): 0.7,
         ('/', 'controller_node'): None}


def _wirings(tmp_path):
    table = {(n.namespace, n.name): n for n in load_trial_config()['nodes']}
    settings = {'scenario_path': str(resolve_scenario('default').resolve()), 'seed': 1,
                'strategy': 'chase', 'real_time_factor': 1.0}
    out = []
    for key, speed in NODES.items():
        wiring = node_wiring(table[key], settings, tmp_path / 'bag', tmp_path / 'cal.yaml')
        extra = {'use_sim_time': False}  # no /clock here: wall-clock timers
        if speed is not None:
            extra['max_speed_mps'] = speed
        out.append(wiring.with_overrides(extra))
    return out


@pytest.fixture
def container(tmp_path):
    """Start the container; SIGINT it at the end and return its exit code and output."""
    log = open(tmp_path / 'container.log', 'w+')
    proc = subprocess.Popen(container_command(_wirings(tmp_path)), stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    result = {'proc': proc, 'log': log}
    try:
        yield result
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


def _spin_until(executor, predicate, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.1)
    return predicate()


def _call(node, executor, srv_type, name, request):
    client = node.create_client(srv_type, name)
    try:
        assert _spin_until(executor, client.service_is_ready), f'no service {name}'
        future = client.call_async(request)
        assert _spin_until(executor, future.done), f'{name}: no answer'
        return future.result()
    finally:
        node.destroy_client(client)


def _get_parameters(node, executor, fqn, names):
    """Return the node's values of ``names`` (None: not declared on it)."""
    from rcl_interfaces.srv import GetParameters, ListParameters
    from rclpy.parameter import parameter_value_to_python
    declared = set(_call(node, executor, ListParameters, f'{fqn}/list_parameters',
                         ListParameters.Request()).result.names)
    asked = [n for n in names if n in declared]
    values = _call(node, executor, GetParameters, f'{fqn}/get_parameters',
                   GetParameters.Request(names=asked)).values
    got = dict.fromkeys(names)
    got.update(zip(asked, (parameter_value_to_python(v) for v in values)))
    return got


def test_container_runs_each_node_with_its_name_parameters_and_topics(ros_context,
                                                                      container):
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from tracker_planner.nodes.common import COMMAND_QOS
    node = Node('container_probe', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        expected = {(name, ns) for ns, name in NODES}
        present = lambda: expected <= set(node.get_node_names_and_namespaces())  # noqa: E731
        assert _spin_until(executor, present), (
            f'nodes in the graph: {node.get_node_names_and_namespaces()}; container log: '
            + open(container['log'].name).read()[-2000:])
        assert container['proc'].poll() is None

        def topics(kind, name, ns):
            fn = getattr(node, f'get_{kind}_names_and_types_by_node')
            return {t for t, _ in fn(name, ns)}
        want = {('driver_node', '/observer'): ('/observer/drive/cmd_vel', '/observer/cmd_vel'),
                ('driver_node', '/target'): ('/target/drive/cmd_vel', '/target/cmd_vel'),
                ('controller_node', '/'): ('/observer/cmd_vel', '/planner/goal')}
        for (name, ns), (pub, sub) in want.items():
            assert _spin_until(executor, lambda: pub in topics('publisher', name, ns)
                               and sub in topics('subscriber', name, ns)), (
                name, ns, topics('publisher', name, ns), topics('subscriber', name, ns))
        assert '/target/drive/cmd_vel' not in topics('publisher', 'driver_node', '/observer')

        # Parameters: each node's own overrides and its own params file.
        for (ns, name), speed in NODES.items():
            fqn = ns.rstrip('/') + '/' + name
            if speed is None:
                got = _get_parameters(node, executor, fqn, ['stale_after_s', 'use_sim_time',
                                                            'max_speed_mps'])
                assert got == {'stale_after_s': 1.5, 'use_sim_time': False,
                               'max_speed_mps': 0.0}, fqn
            else:
                got = _get_parameters(node, executor, fqn, ['max_speed_mps', 'cmd_timeout_s',
                                                            'stale_after_s'])
                # stale_after_s is the controller's: not set on a driver.
                assert got == {'max_speed_mps': speed, 'cmd_timeout_s': 0.2,
                               'stale_after_s': None}, fqn

        # Data through the container: a command to the observer reaches its driver's output.
        got = []
        node.create_subscription(Twist, '/observer/drive/cmd_vel', got.append, COMMAND_QOS)
        pub = node.create_publisher(Twist, '/observer/cmd_vel', COMMAND_QOS)
        cmd = Twist()
        cmd.linear.x = 0.25

        def forwarded():
            pub.publish(cmd)
            return any(m.linear.x > 0.0 for m in got)
        assert _spin_until(executor, forwarded), 'no /observer/drive/cmd_vel for the command'
        info = node.get_publishers_info_by_topic('/observer/drive/cmd_vel')
        assert [(i.node_name, i.node_namespace) for i in info] == [('driver_node', '/observer')]
    finally:
        executor.shutdown()
        node.destroy_node()
    proc = container['proc']
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=15) == 0
    text = open(container['log'].name).read()
    assert 'Traceback' not in text, text


@pytest.mark.parametrize('args, message', [
    (['no_such_node'], "no node 'no_such_node' (no module tracker_planner.nodes.no_such_node)"),
    (['common'], "no node 'common' (a node module is named <name>_node)"),
    ([], 'no node to run'),
])
def test_container_refuses_a_bad_node_list(args, message):
    proc = subprocess.run([sys.executable, '-m', 'tracker_planner.nodes.node_container', *args],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('node_container: error: '), proc.stderr
    assert message in lines[0]
