"""
The node run_trial uses to watch a trial: the node graph and the simulated clock.

Not a stand-alone executable: run_trial builds it in its own private context.
It only reads the graph (``get_node_names_and_namespaces``) and /clock.
"""

from __future__ import annotations

from typing import Iterable, Optional

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from tracker_planner.nodes.common import CLOCK_QOS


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
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_clock(self, msg: Clock) -> None:
        self.clock_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.clock_count += 1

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

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
