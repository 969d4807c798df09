"""
The node run_trial uses to watch a trial: the node graph and the simulated clock.

Not a stand-alone executable: run_trial builds it in its own private context.
It reads the graph (``get_node_names_and_namespaces``), /clock and the
/diagnostics statuses (a node's start-up state), and sets
a node's parameter (the SetParameters service) to start sim_node's clock.
``FaultWatcher`` follows a trial whose nodes a benchmark or a test kills
(bench/kill_stop.py): the clock, the observer's ground-truth speed, the planner's
decisions.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from typing import Callable, Iterable, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
from msg_adapters.planning import READY
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from tracker_planner.nodes.common import CLOCK_QOS, COMMAND_QOS, SENSOR_QOS


class TrialMonitor:
    """A private rclpy context with one node that follows the graph and /clock."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('run_trial', context=self.context,
                         enable_rosout=False, start_parameter_services=False)
        self.clock_s: Optional[float] = None
        self.clock_count = 0
        self.node.create_subscription(Clock, '/clock', self._on_clock, CLOCK_QOS)
        #: The latest message of every /diagnostics status name (e.g. start-up states).
        self.status: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      COMMAND_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_clock(self, msg: Clock) -> None:
        self.clock_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.clock_count += 1

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.status[status.name] = status.message

    def ready(self, status_name: str) -> bool:
        """Return True once the status named ``status_name`` has said 'ready'."""
        return self.status.get(status_name) == READY

    def spin_once(self, timeout_s: float) -> None:
        """Process pending callbacks, waiting at most ``timeout_s``."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def node_names(self) -> set[str]:
        """Return the fully qualified names of every node in the graph now."""
        out = set()
        for name, ns in self.node.get_node_names_and_namespaces():
            out.add(ns.rstrip('/') + '/' + name)
        return out

    def missing(self, expected: Iterable[str]) -> list[str]:
        """Return the expected fully qualified node names not (yet) in the graph."""
        present = self.node_names()
        return [n for n in expected if n not in present]

    def unrecorded_topics(self, recorder: str = 'recorder_node',
                          ignore: Iterable[str] = ('/rosout', '/parameter_events')) -> list[str]:
        """Return the published topics that the recorder node does not subscribe to yet."""
        out = []
        for topic, _ in self.node.get_topic_names_and_types():
            if topic in ignore or not self.node.get_publishers_info_by_topic(topic):
                continue
            subs = self.node.get_subscriptions_info_by_topic(topic)
            if not any(s.node_name == recorder for s in subs):
                out.append(topic)
        return out

    def set_parameter(self, node_fqn: str, name: str, value, timeout_s: float,
                      alive: Callable[[], bool] = lambda: True) -> Optional[str]:
        """
        Set one parameter of a node through its SetParameters service.

        Waits (spinning, bounded by ``timeout_s``) for the service and the
        reply, and gives up early when ``alive()`` turns False. Returns None on
        success, else what went wrong in a few words.
        """
        client = self.node.create_client(SetParameters, node_fqn.rstrip('/') + '/set_parameters')
        try:
            deadline = time.monotonic() + timeout_s
            while not client.service_is_ready():
                self.spin_once(0.05)
                if not alive():
                    return 'a node died'
                if time.monotonic() > deadline:
                    return f'no SetParameters service after {timeout_s:g} s'
            request = SetParameters.Request()
            request.parameters = [Parameter(name, value=value).to_parameter_msg()]
            future = client.call_async(request)
            while not future.done():
                self.spin_once(0.05)
                if not alive():
                    return 'a node died'
                if time.monotonic() > deadline:
                    return f'no reply to SetParameters within {timeout_s:g} s'
            result = future.result().results[0]
            return None if result.successful else f'{name} refused: {result.reason}'
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


#: The topic each chain node sends (its first message after a restart: it acts again).
CHAIN_OUTPUTS = {'/planner/goal': PoseStamped, '/observer/cmd_vel': Twist,
                 '/observer/pose': PoseWithCovarianceStamped}


@contextlib.contextmanager
def _realtime_threads(priority: int = 1):
    """Run the block under SCHED_RR when permitted (threads started there inherit it)."""
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
    except (OSError, AttributeError):
        yield
        return
    try:
        yield
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class FaultWatcher:
    """
    Follow a trial from outside while its nodes are killed (a private rclpy context).

    It records /clock, the observer's ground-truth speed (sim stamp, |speed|) and
    planner_node's decisions on /diagnostics (sim stamp, whether it planned from the
    target as seen). ``tracker_planner.trial.faults`` has the process side.
    """

    #: Depth of its /clock and ground-truth histories: a watcher starved for a second
    #: under load still gets every sample from the middleware's queue afterwards.
    DEPTH = 500

    def __init__(self, name: str = 'fault_watcher') -> None:
        # The middleware's receive threads start with the context: under SCHED_RR (if
        # permitted) they keep taking samples while this process waits for the CPU.
        with _realtime_threads():
            self.context = rclpy.Context()
            rclpy.init(context=self.context)
            self.node = Node(name, context=self.context, enable_rosout=False,
                             start_parameter_services=False)
        self.clock_s = 0.0
        #: (publish wall time s: the DDS source timestamp, sim time s) of each /clock.
        self.clock_pairs: list[tuple[float, float]] = []
        self.speed_mps = 0.0
        self.gt: list[tuple[float, float]] = []
        #: The same samples by sim_node's send times (wall clock s, |speed|).
        self.gt_wall: list[tuple[float, float]] = []
        #: (sim stamp s, target seen) of planner_node's decisions.
        self.decisions: list[tuple[float, bool]] = []
        #: Publish wall times (DDS source timestamps, s) of the chain's outputs: what a
        #: restarted node sends first.
        self.sent: dict[str, list[float]] = {t: [] for t in CHAIN_OUTPUTS}
        for topic, kind in CHAIN_OUTPUTS.items():
            self.node.create_subscription(
                kind, topic, lambda _m, info, t=topic: self.sent[t].append(
                    info['source_timestamp'] * 1e-9), COMMAND_QOS)
        deep_clock = QoSProfile(depth=self.DEPTH, reliability=CLOCK_QOS.reliability,
                                durability=CLOCK_QOS.durability)
        deep_sensor = QoSProfile(depth=self.DEPTH, reliability=SENSOR_QOS.reliability,
                                 durability=SENSOR_QOS.durability)
        self.node.create_subscription(Clock, '/clock', self._on_clock, deep_clock)
        self.node.create_subscription(Odometry, '/observer/ground_truth', self._on_gt,
                                      deep_sensor)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      COMMAND_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_clock(self, msg: Clock, info) -> None:
        self.clock_s = _stamp_s(msg.clock)
        self.clock_pairs.append((info['source_timestamp'] * 1e-9, self.clock_s))

    def sim_at_wall(self, wall_s: float) -> float:
        """
        Return the simulated time at wall time ``wall_s``: the last /clock published then.

        By the publisher's (sim_node's) send times, so this watcher's own scheduling
        delays do not count; nan before the first /clock.
        """
        before = [sim for wall, sim in self.clock_pairs if wall <= wall_s]
        return before[-1] if before else math.nan

    def _on_gt(self, msg, info) -> None:
        self.speed_mps = abs(msg.twist.twist.linear.x)
        self.gt.append((_stamp_s(msg.header.stamp), self.speed_mps))
        self.gt_wall.append((info['source_timestamp'] * 1e-9, self.speed_mps))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != 'planner_node: decision':
                continue
            target = next((v.value for v in status.values if v.key == 'target'), None)
            if target is not None:
                self.decisions.append((_stamp_s(msg.header.stamp), target == 'seen'))

    def spin_until(self, condition: Callable[[], bool], timeout_s: float,
                   alive: Callable[[], bool] = lambda: True) -> bool:
        """Spin until ``condition()`` (True), the wall timeout or ``alive()`` False."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and alive():
            self.executor.spin_once(timeout_sec=0.02)
            if condition():
                return True
        return condition()

    def now_sim_s(self) -> float:
        """Return the latest /clock after taking what is waiting (the kill's sim time)."""
        for _ in range(50):
            before = self.clock_s
            self.executor.spin_once(timeout_sec=0.0)
            if self.clock_s == before:
                break
        return self.clock_s

    def spin_sim(self, dt_s: float, timeout_s: float = 60.0,
                 alive: Callable[[], bool] = lambda: True) -> bool:
        """Spin until /clock has advanced ``dt_s`` (True) or the timeout."""
        start = self.now_sim_s()
        return self.spin_until(lambda: self.clock_s - start >= dt_s, timeout_s, alive)

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
