"""
LIVELY_COMMAND_QOS across processes: a SIGKILLed publisher is reported not alive.

A child process publishes with LIVELY_COMMAND_QOS; this process subscribes once
with it (and ``liveliness_callbacks``) and once with the plain COMMAND_QOS (as
gui_node, the recorder and the trial watcher do). Both get the messages; after
``kill -9`` of the child only the lively subscription hears of the death, and
does; a new publisher makes it alive again. The delay is printed (``-s``); its
distribution in trials is bench/kill_stop.py's.
"""

import os
import signal
import subprocess
import sys
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64
from tracker_planner.nodes.common import (COMMAND_QOS, liveliness_callbacks,
                                          LIVELINESS_LEASE_S, LIVELY_COMMAND_QOS)

TOPIC = '/test/lively'
CHILD = f"""
import rclpy, time
from std_msgs.msg import Float64
from tracker_planner.nodes.common import LIVELY_COMMAND_QOS
rclpy.init()
node = rclpy.create_node('lively_publisher')
pub = node.create_publisher(Float64, {TOPIC!r}, LIVELY_COMMAND_QOS)
while True:
    pub.publish(Float64(data=time.time()))
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def _start_child():
    return subprocess.Popen([sys.executable, '-c', CHILD], env=dict(os.environ),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _spin_until(executor, condition, timeout_s=15.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not condition():
        executor.spin_once(timeout_sec=0.01)
    return condition()


def test_a_killed_lively_publisher_is_reported_dead_and_a_new_one_alive(ros_context):
    node = Node('lively_subscriber', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    events, lively, plain = [], [], []
    node.create_subscription(Float64, TOPIC, lambda m: lively.append(m.data),
                             LIVELY_COMMAND_QOS,
                             event_callbacks=liveliness_callbacks(
                                 lambda alive: events.append((time.monotonic(), alive))))
    node.create_subscription(Float64, TOPIC, lambda m: plain.append(m.data), COMMAND_QOS)
    child = _start_child()
    second = None
    try:
        assert _spin_until(ex, lambda: len(lively) >= 3 and len(plain) >= 3)
        assert events and events[-1][1] is True
        kill_s = time.monotonic()
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        assert _spin_until(ex, lambda: events[-1][1] is False, timeout_s=5.0), events
        dead_s = next(t for t, alive in events if t > kill_s and not alive)
        print(f'\nFIGURE liveliness: lease {LIVELINESS_LEASE_S:g} s, reported dead '
              f'{dead_s - kill_s:.3f} s after the SIGKILL')
        # the plain subscription matched all along (it got the messages), and a new
        # publisher makes the lively one alive again
        second = _start_child()
        n = len(lively)
        assert _spin_until(ex, lambda: events[-1][1] is True and len(lively) > n)
    finally:
        for proc in (child, second):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
        ex.shutdown()
        node.destroy_node()
