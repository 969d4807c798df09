"""
recorder_node: record topics into a rosbag2 (version 9, MCAP) with the rosbags library.

It discovers topics as they appear (a given list, or all of them), subscribes
to each with a raw (serialized) subscription whose QoS matches its publishers
(reliable / transient-local only when every publisher offers it, as rosbag2
does), and writes the bytes unchanged. The bag is split into one complete MCAP
file per ``split_period_s`` (rolled by a thread of the writer, independent of
the executor) so that a SIGKILLed recorder loses little more than that.
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from typing import Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from tracker_planner.cli import command
from tracker_planner.nodes.common import declare
from tracker_planner.trial.bag import BagExistsError, jazzy_typestore, ros_type_name
from tracker_planner.trial.bag import SplitBagWriter
from tracker_planner.trial.metrics import DURATION_KEY, SCENARIO_KEY, STRATEGY_KEY

#: Subscription depth: deep enough that a slow disk write drops nothing reliable.
RECORD_DEPTH = 100
#: On shutdown, keep draining until caught up with the signal time, or no message
#: came for this long (s) ...
DRAIN_QUIET_S = 0.3
#: ... but never longer than this (s).
DRAIN_MAX_S = 5.0
#: Once caught up on one topic, take what the other topics still queue for this long (s).
DRAIN_TAIL_S = 0.2


def _qos_time(duration) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos(profile: QoSProfile) -> Qos:
    """Return a publisher's offered QoS in the rosbags form stored in metadata.yaml."""
    return Qos(history=QosHistory[profile.history.name],
               depth=int(profile.depth),
               reliability=QosReliability[profile.reliability.name],
               durability=QosDurability[profile.durability.name],
               deadline=_qos_time(profile.deadline),
               lifespan=_qos_time(profile.lifespan),
               liveliness=QosLiveliness[profile.liveliness.name],
               liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def matched_qos(profiles: list[QoSProfile]) -> QoSProfile:
    """Return a QoS that connects to every publisher: the strongest all of them offer."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        depth=RECORD_DEPTH, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def message_class(type_name: str):
    """
    Import the Python class of ``pkg/msg/Name``; None if it is not installed.

    Type names come from the graph, i.e. from any publisher, so only types of
    the ROS 2 Jazzy type store in ``*_msgs`` / ``*_interfaces`` packages are
    imported: a made-up name never makes the recorder import arbitrary code.
    """
    msgtype = ros_type_name(type_name)
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not parts[0].isidentifier():
        return None
    if not parts[0].endswith(('_msgs', '_interfaces')) or \
            msgtype not in jazzy_typestore().fielddefs:
        return None
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError, ValueError):
        return None


class RecorderNode(Node):
    """Record topics as they appear into a split rosbag2 MCAP bag."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('recorder_node', **node_kwargs)
        self.bag_path = declare(self, 'bag_path', 'bag',
                                'Bag folder to create (refused if it exists).')
        self.topics_wanted = list(declare(
            self, 'topics', [''],
            'Topics to record (absolute names); empty or [""] records all topics.'))
        self.topics_wanted = [t for t in self.topics_wanted if t]
        self.exclude = set(declare(self, 'exclude', ['/rosout', '/parameter_events'],
                                   'Topics never recorded (with all-topics mode).'))
        self.split_period_s = float(declare(
            self, 'split_period_s', 0.25,
            'Close the current bag file once its first message is this old (s), from a '
            'thread of its own: a killed recorder loses about this much data, plus what '
            'it had not received yet.'))
        discovery_period_s = float(declare(self, 'discovery_period_s', 0.25,
                                           'How often the graph is polled for new topics (s).'))
        self.stamp_source = declare(
            self, 'stamp_source', 'publish',
            'Bag time of each message: publish = the send time of the publisher (DDS source '
            'timestamp, system clock; publish-to-publish latencies come out exact), '
            'receive = the receive time of the middleware (as ros2 bag record), '
            'sim = the node clock on receipt (sim time with use_sim_time).')
        if self.stamp_source not in ('publish', 'receive', 'sim'):
            self.get_logger().fatal(f'stamp_source must be publish, receive or sim, got '
                                    f'{self.stamp_source!r}')
            raise SystemExit(2)
        scenario_file = declare(self, 'scenario_file', '',
                                'Scenario YAML stored in the bag metadata (custom_data) so '
                                'trial_report can analyse the bag alone; empty = none.')
        strategy = declare(self, 'strategy', '', 'Strategy name stored in the bag metadata.')
        duration_s = float(declare(self, 'trial_duration_s', 0.0,
                                   'Trial duration in simulated s stored in the bag metadata, '
                                   'so the report covers the trial and not the stop; 0 = none.'))
        custom = {STRATEGY_KEY: strategy} if strategy else {}
        if duration_s > 0:
            custom[DURATION_KEY] = repr(duration_s)
        if scenario_file:
            try:
                with open(scenario_file, encoding='utf-8') as stream:
                    custom[SCENARIO_KEY] = stream.read()
            except (OSError, UnicodeDecodeError) as exc:
                self.get_logger().warning(f'scenario_file {scenario_file!r} unreadable: {exc}')
        self.system_clock = Clock(clock_type=ClockType.SYSTEM_TIME)
        try:
            self.writer: Optional[SplitBagWriter] = SplitBagWriter(
                self.bag_path, split_period_s=self.split_period_s, custom_data=custom)
        except BagExistsError as exc:
            self.get_logger().fatal(str(exc))
            raise SystemExit(2) from None
        self.store = jazzy_typestore()
        self.subs: dict[str, object] = {}
        self.received = 0
        self.last_stamp_ns = 0
        self.skipped: set[str] = set()
        # Wall-clock timers: discovery and file rolling must not wait for /clock.
        self.create_timer(discovery_period_s, self.discover, clock=self.system_clock)
        # Files are rolled by the writer's own thread on the monotonic clock: a busy
        # or starved executor cannot hold a file open (and lose it on a kill).
        self.writer.start_rolling()
        self.discover()
        self.get_logger().info(f'recording into {self.bag_path}')

    def discover(self) -> None:
        """Subscribe to every wanted topic that now has a publisher."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in self.skipped:
                continue
            if self.topics_wanted and topic not in self.topics_wanted:
                continue
            if not self.topics_wanted and topic in self.exclude:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # wait for a publisher, so the QoS can match it
            msgtype = ros_type_name(types[0])
            cls = message_class(msgtype)
            if cls is None or msgtype not in self.store.fielddefs:
                self.get_logger().warning(f'{topic}: type {msgtype} unknown, not recorded')
                self.skipped.add(topic)
                continue
            profiles = [i.qos_profile for i in infos]
            self.writer.add_topic(topic, msgtype, [offered_qos(p) for p in profiles])
            # No QoS-event handlers (rclpy adds two waitables per subscription by default,
            # rebuilt into every wait set): the QoS is matched to the publishers already,
            # and each message then costs the starved recorder less.
            self.subs[topic] = self.create_subscription(
                cls, topic, self._make_callback(topic), matched_qos(profiles), raw=True,
                event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
            self.get_logger().info(f'recording {topic} [{msgtype}]')

    def _make_callback(self, topic: str):
        def callback(raw: bytes, info) -> None:
            if self.writer is None:
                return
            if self.stamp_source == 'sim':
                t_ns = self.get_clock().now().nanoseconds
            else:
                # Middleware times: exact even when this callback runs late.
                key = 'source_timestamp' if self.stamp_source == 'publish' \
                    else 'received_timestamp'
                t_ns = info.get(key) or self.system_clock.now().nanoseconds
            self.writer.write(topic, t_ns, raw)
            self.received += 1
            self.last_stamp_ns = t_ns
        return callback

    def destroy_node(self) -> None:
        """Close the bag (final file and metadata) before the node goes."""
        if self.writer is not None:
            writer, self.writer = self.writer, None
            writer.close()
            self.get_logger().info(f'bag closed: {self.bag_path} {writer.counts()}')
        super().destroy_node()


@command
def main(args=None) -> int:
    """
    Run the recorder until SIGINT/SIGTERM, drain what is queued, then close the bag.

    rclpy's own signal handler would shut the context down at once and lose
    the messages still queued in the middleware, so the recorder handles the
    signals itself. It then keeps taking messages until it has caught up with
    the moment of the signal (a message published or received after it, with
    ``stamp_source`` publish/receive), or until none came for DRAIN_QUIET_S,
    at most DRAIN_MAX_S. Stop the recorder before the publishers: a middleware
    may drop the queued samples of a publisher that has gone.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.append(time.time_ns()))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = RecorderNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        stop_ns = stop[0] if stop else time.time_ns()
        wall_stamps = node.stamp_source in ('publish', 'receive')
        deadline = time.monotonic() + DRAIN_MAX_S
        quiet_since, seen = time.monotonic(), node.received
        while rclpy.ok() and time.monotonic() < deadline and \
                time.monotonic() - quiet_since < DRAIN_QUIET_S and \
                not (wall_stamps and node.last_stamp_ns >= stop_ns):
            executor.spin_once(timeout_sec=0.02)
            if node.received != seen:
                quiet_since, seen = time.monotonic(), node.received
        tail_end = min(deadline, time.monotonic() + DRAIN_TAIL_S)
        while rclpy.ok() and time.monotonic() < tail_end:
            executor.spin_once(timeout_sec=0.02)  # the other topics' last backlog
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``recorder_node: error``.
    from tracker_planner.nodes.recorder_node import main as _main
    sys.exit(_main())
