"""
Ctrl-C / SIGTERM end a busy node process quietly (spin_node's ShutdownRequest).

Each case starts a node with ``python -m`` (the test's private ROS_DOMAIN_ID, localhost
discovery, both inherited from conftest), keeps it busy (sim_node stepping at 20x with a
100 Hz camera; planner_node fed an estimate and a pose every 50 ms, deciding on each),
then sends SIGINT (and a SIGTERM) several times at random moments, then SIGINT every
50 ms until the process has gone.  Before the fix a signal inside a callback gave
``[FATAL] ... Exception in 'timers' callback`` (a publish on the context rclpy's
handler had just shut down) or a KeyboardInterrupt traceback.
"""

import os
import signal
import subprocess
import sys
import time

from conftest import REPO, spin_for
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from msg_adapters.planning import belief_to_ros, observer_to_ros
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool
from tracker_planner.nodes.common import CLOCK_QOS, COMMAND_QOS, EXECUTOR_ENV, LIVELY_COMMAND_QOS
from tracker_planner.strategies import ObserverState, TargetBelief

#: Start-up (imports, DDS discovery, numba in the background) on 2 loaded cores.
START_TIMEOUT_S = 60.0
EXIT_TIMEOUT_S = 20.0

CASES = {
    'sim_node': ['-p', 'real_time_factor:=20.0', '-p', 'camera_period_s:=0.01'],
    'planner_node': ['-p', 'planning_period_s:=0.05', '-p', 'preload_kernels:=false'],
}


def _feeder(probe: Node, name: str, seen: list):
    """Subscribe to the node's output; for the planner also publish its inputs."""
    if name == 'sim_node':
        probe.create_subscription(Clock, '/clock', seen.append, CLOCK_QOS)
        return
    probe.create_subscription(PoseStamped, '/planner/goal', seen.append, COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pub_o = probe.create_publisher(PoseWithCovarianceStamped, '/observer/pose', LIVELY_COMMAND_QOS)
    pub_d = probe.create_publisher(Bool, '/target/detected', COMMAND_QOS)
    rng = np.random.default_rng(3)

    def feed():
        t = probe.get_clock().now().nanoseconds * 1e-9
        target = (3.5 + rng.uniform(-0.3, 0.3), 1.2 + rng.uniform(-0.2, 0.2))
        pub_o.publish(observer_to_ros(ObserverState((1.5, 1.2), 0.0, 0.0, t)))
        pub_t.publish(belief_to_ros(TargetBelief(target, (0.3, 0.1), stamp_s=t)))
        pub_d.publish(Bool(data=True))
    probe.create_timer(0.05, feed)


@pytest.mark.parametrize('name,executor_name,seed', [
    ('sim_node', 'events', 1), ('sim_node', 'single', 2), ('planner_node', 'events', 3)])
def test_signals_end_a_busy_node_quietly(ros_context, tmp_path, name, executor_name, seed):
    rng = np.random.default_rng(seed)
    env = dict(os.environ, **{EXECUTOR_ENV: executor_name, 'PYTHONUNBUFFERED': '1'})
    log_path = tmp_path / f'{name}.log'
    probe = Node('shutdown_probe', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(probe)
    seen = []
    _feeder(probe, name, seen)
    with open(log_path, 'w') as log:
        proc = subprocess.Popen(
            [sys.executable, '-m', f'tracker_planner.nodes.{name}', '--ros-args',
             *CASES[name]], cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while len(seen) < 5 and time.monotonic() < deadline and proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        assert len(seen) >= 5, f'{name} never got busy:\n{log_path.read_text()}'
        # Several signals at random moments while it works: the first inside or between
        # callbacks, the others during the shutdown it started.
        signals = [signal.SIGINT, signal.SIGINT, signal.SIGTERM, signal.SIGINT]
        spin_for(executor, rng.uniform(0.0, 0.5))
        assert proc.poll() is None, f'{name} died:\n{log_path.read_text()}'
        for sig in signals:
            if proc.poll() is not None:
                break
            proc.send_signal(sig)
            spin_for(executor, rng.uniform(0.0, 0.08))
        # And through the whole teardown (the middleware's takes ~1 s after Python's
        # finalisation has reset the handlers), every 50 ms until the process is gone.
        deadline = time.monotonic() + EXIT_TIMEOUT_S
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                proc.send_signal(signal.SIGINT)
            except ProcessLookupError:  # pragma: no cover - gone in between
                break
            spin_for(executor, 0.05)
        code = proc.wait(timeout=EXIT_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        probe.destroy_node()
    out = log_path.read_text()
    assert code == 0, out
    assert 'FATAL' not in out and 'Traceback' not in out, out
    assert 'context is invalid' not in out, out
