"""
Fuzz harness for subscribing nodes: bad input is dropped, the node keeps running.

``fuzz_node`` builds a node in a private context, finds every topic it
subscribes to (``node.subscriptions``), and feeds each one bad messages:
NaN, Inf and huge values in every float field, wrong frame ids, stale, future
and out-of-order stamps, wrong image encodings and sizes, wrong scan lengths.
Most go straight into the subscription callback (fast: >= 10,000 per node),
one copy of each distinct variant goes through DDS and the executor. Drops are
counted by wrapping ``warn_throttled`` in the node module and in
``tracker_planner.nodes.common`` (whose shared checks drop messages too). Afterwards each topic
gets a good message, which must be accepted (no drop warning), and the caller
can check the node's outputs.
"""

from __future__ import annotations

import array
import copy
from dataclasses import dataclass, field
import importlib
import math
import time
from typing import Callable, Optional

from builtin_interfaces.msg import Time as RosTime
from conftest import spin_until
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from tracker_planner.nodes import common

IMAGE_W = 720
IMAGE_H = 32
NASTY_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300)
WRONG_FRAMES = ('wrong_frame', '', 'map ', 'observer/base_link', 'x' * 300, 'câmera')
#: Expected frame of each topic (the shared contract).
FRAMES = {
    '/observer/odom': ('observer/odom', 'observer/base_link'),
    '/target/odom': ('target/odom', 'target/base_link'),
    '/observer/ground_truth': ('map', 'observer/base_link'),
    '/target/ground_truth': ('map', 'target/base_link'),
    '/observer/camera/image_raw': ('observer/camera', ''),
    '/observer/camera/scan': ('observer/camera', ''),
    '/observer/pose': ('map', ''),
    '/target/estimate': ('map', 'target/base_link'),
    '/planner/goal': ('map', ''),
    '/planner/plan': ('map', ''),
}


def stamp_of(seconds: float) -> RosTime:
    """Return a builtin_interfaces/Time for ``seconds`` (clamped to >= 0)."""
    seconds = max(0.0, seconds)
    sec = int(seconds)
    return RosTime(sec=sec, nanosec=int((seconds - sec) * 1e9))


def _type_name(msg) -> str:
    return f'{type(msg).__module__.split(".")[0]}/{type(msg).__name__}'


def good_message(topic: str, msg_type, now_s: float):
    """Build a valid message of ``msg_type`` for ``topic`` stamped ``now_s``."""
    msg = msg_type()
    frame, child = FRAMES.get(topic, ('map', ''))
    if hasattr(msg, 'header'):
        msg.header.frame_id = frame
        msg.header.stamp = stamp_of(now_s)
    if hasattr(msg, 'child_frame_id'):
        msg.child_frame_id = child
    name = _type_name(msg)
    if name == 'sensor_msgs/Image':
        msg.height, msg.width, msg.encoding = IMAGE_H, IMAGE_W, 'rgb8'
        msg.step = IMAGE_W * 3
        msg.data = bytes([40, 40, 40]) * (IMAGE_W * IMAGE_H)
    elif name == 'sensor_msgs/LaserScan':
        msg.angle_min = -math.pi + math.pi / IMAGE_W
        msg.angle_increment = 2 * math.pi / IMAGE_W
        msg.angle_max = msg.angle_min + (IMAGE_W - 1) * msg.angle_increment
        msg.range_min, msg.range_max = 0.3, 6.0
        msg.ranges = [math.inf] * IMAGE_W
    elif name in ('nav_msgs/Odometry', 'geometry_msgs/PoseWithCovarianceStamped'):
        msg.pose.pose.position.x, msg.pose.pose.position.y = 1.5, 1.2
        msg.pose.pose.orientation.w = 1.0
        msg.pose.covariance = [0.01 if i % 7 == 0 else 0.0 for i in range(36)]
        if name == 'nav_msgs/Odometry':
            msg.twist.covariance = [0.01 if i % 7 == 0 else 0.0 for i in range(36)]
    elif name == 'geometry_msgs/PoseStamped':
        msg.pose.position.x, msg.pose.position.y = 2.0, 1.5
        msg.pose.orientation.w = 1.0
    elif name == 'nav_msgs/Path':
        from geometry_msgs.msg import PoseStamped
        for i in range(5):
            p = PoseStamped()
            p.header.frame_id = frame
            p.header.stamp = stamp_of(now_s)
            p.pose.position.x, p.pose.position.y = 1.5 + 0.2 * i, 1.2
            p.pose.orientation.w = 1.0
            msg.poses.append(p)
    elif name == 'geometry_msgs/Twist':
        msg.linear.x, msg.angular.z = 0.1, 0.05
    elif name == 'std_msgs/Float64':
        msg.data = 1.0
    elif name == 'std_msgs/Bool':
        msg.data = True
    return msg


def _float_paths(msg, prefix=()):
    """Yield attribute paths (names and sequence indices) of every float leaf."""
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        path = prefix + (name,)
        if kind in ('double', 'float'):
            yield path
        elif kind.startswith(('sequence<double', 'sequence<float', 'double[', 'float[')):
            if len(value):
                yield path + (0,)
                if len(value) > 1:
                    yield path + (len(value) - 1,)
        elif kind.startswith('sequence<') and len(value) \
                and hasattr(value[0], 'get_fields_and_field_types'):
            yield from _float_paths(value[0], path + (0,))
        elif hasattr(value, 'get_fields_and_field_types') and kind != 'builtin_interfaces/Time':
            yield from _float_paths(value, path)


def _set_path(msg, path, value) -> bool:
    node = msg
    for key in path[:-1]:
        node = node[key] if isinstance(key, int) else getattr(node, key)
    last = path[-1]
    try:
        if isinstance(last, int):
            if isinstance(node, array.array):
                node[last] = value
            else:
                node[last] = value
        else:
            setattr(node, last, value)
    except (AssertionError, ValueError, TypeError, OverflowError):
        return False
    return True


@dataclass
class Variant:
    """One bad message; ``stamp_offset_s`` is relative to the node clock's now."""

    label: str
    msg: object
    stamp_offset_s: Optional[float] = 0.0
    expensive: bool = False  # sent once (through DDS), not cycled


def bad_variants(topic: str, msg_type, now_s: float) -> list[Variant]:
    """Return the distinct bad messages for one topic (mutations of a good one)."""
    good = good_message(topic, msg_type, now_s)
    out = []
    for path in _float_paths(good):
        for value in NASTY_FLOATS:
            msg = copy.deepcopy(good)
            if _set_path(msg, path, value):
                out.append(Variant(f'{".".join(map(str, path))}={value}', msg))
    if hasattr(good, 'header'):
        for frame in WRONG_FRAMES:
            msg = copy.deepcopy(good)
            msg.header.frame_id = frame
            out.append(Variant(f'frame_id={frame[:20]!r}', msg))
        for offset in (-3600.0, -30.0, 3600.0, 1e6):
            out.append(Variant(f'stamp{offset:+g}s', copy.deepcopy(good), offset))
        out.append(Variant('stamp=0', copy.deepcopy(good), None))
    name = _type_name(good)
    if name == 'sensor_msgs/Image':
        for enc in ('bgr8', 'mono8', 'rgba8', '32FC1', '', 'rgb16', '8UC3', 'y' * 50):
            msg = copy.deepcopy(good)
            msg.encoding = enc
            out.append(Variant(f'encoding={enc[:10]!r}', msg))
        for w, h, step, n in [(0, 0, 0, 0), (IMAGE_W, IMAGE_H, IMAGE_W * 3, 10),
                              (IMAGE_W // 2, IMAGE_H, IMAGE_W // 2 * 3, IMAGE_W // 2 * 3 * 32),
                              (IMAGE_W, IMAGE_H, IMAGE_W * 3 - 1, IMAGE_W * 3 * IMAGE_H),
                              (IMAGE_W, 2 * IMAGE_H, IMAGE_W * 3, IMAGE_W * 3 * IMAGE_H),
                              (10 ** 6, 10 ** 6, 3 * 10 ** 6, 30), (1, 1, 3, 3),
                              (IMAGE_W, IMAGE_H, 0, IMAGE_W * 3 * IMAGE_H),
                              (IMAGE_W, IMAGE_H, 2 ** 31, IMAGE_W * 3 * IMAGE_H)]:
            msg = copy.deepcopy(good)
            msg.width, msg.height, msg.step = w, h, step
            msg.data = bytes(n)
            out.append(Variant(f'size={w}x{h} step={step} len={n}', msg))
        msg = copy.deepcopy(good)
        msg.is_bigendian = 1
        out.append(Variant('is_bigendian=1', msg))
    elif name == 'sensor_msgs/LaserScan':
        for n in (0, 1, IMAGE_W - 1, IMAGE_W + 1, 10 * IMAGE_W):
            msg = copy.deepcopy(good)
            msg.ranges = [1.0] * n
            out.append(Variant(f'ranges len={n}', msg))
        for value in (math.nan, -1.0, -math.inf):
            msg = copy.deepcopy(good)
            msg.ranges = [value] * IMAGE_W
            out.append(Variant(f'ranges all {value}', msg))
        msg = copy.deepcopy(good)
        msg.angle_increment = 0.0
        out.append(Variant('angle_increment=0', msg))
    elif name == 'nav_msgs/Path':
        msg = copy.deepcopy(good)
        msg.poses = []
        out.append(Variant('no poses', msg))
        msg = copy.deepcopy(good)
        msg.poses = [copy.deepcopy(good.poses[0]) for _ in range(20000)]
        out.append(Variant('20000 poses', msg, expensive=True))
        msg = copy.deepcopy(good)
        msg.poses[2].header.frame_id = 'wrong_frame'
        out.append(Variant('pose frame wrong', msg))
    elif hasattr(good, 'pose') and hasattr(good.pose, 'orientation'):
        msg = copy.deepcopy(good)
        msg.pose.orientation.w = 0.0
        out.append(Variant('zero quaternion', msg))
    elif hasattr(good, 'pose') and hasattr(good.pose, 'pose'):
        msg = copy.deepcopy(good)
        msg.pose.pose.orientation.w = 0.0
        out.append(Variant('zero quaternion', msg))
    if hasattr(good, 'pose') and hasattr(good.pose, 'covariance'):
        msg = copy.deepcopy(good)
        msg.pose.covariance = [-1.0 if i % 7 == 0 else 0.0 for i in range(36)]
        out.append(Variant('negative covariance', msg))
    return out


def _restamp(msg, now_s: float, offset_s: Optional[float]):
    if hasattr(msg, 'header'):
        msg.header.stamp = stamp_of(0.0 if offset_s is None else now_s + offset_s)
    return msg


@dataclass
class TopicReport:
    """What one topic received and how the node reacted."""

    topic: str
    type_name: str
    variants: int = 0
    sent_direct: int = 0
    sent_dds: int = 0
    drop_calls: int = 0
    good_accepted: bool = False
    good_drop_message: str = ''


@dataclass
class FuzzReport:
    """Counts for one node: messages sent, drops counted, warnings actually emitted."""

    node_name: str
    topics: dict = field(default_factory=dict)
    warnings_emitted: int = 0
    drop_calls: int = 0
    elapsed_s: float = 0.0

    @property
    def total_sent(self) -> int:
        """Return the number of bad messages delivered to the node."""
        return sum(t.sent_direct + t.sent_dds for t in self.topics.values())


def node_factory(module_name: str):
    """Return the factory a node module's ``main`` hands to ``spin_node``."""
    module = importlib.import_module(f'tracker_planner.nodes.{module_name}')
    captured = {}
    original = module.spin_node

    def grab(factory, args=None):
        captured['factory'] = factory
        return 0

    module.spin_node = grab
    try:
        module.main([])
    finally:
        module.spin_node = original
    return module, captured['factory']


def make_node(module_name: str, context, parameters: Optional[dict] = None,
              namespace: Optional[str] = None) -> Node:
    """Build the node of ``tracker_planner.nodes.<module_name>`` in ``context``."""
    _, factory = node_factory(module_name)
    overrides = [Parameter(k, value=v) for k, v in (parameters or {}).items()]
    kwargs = {'context': context, 'parameter_overrides': overrides}
    if namespace:
        kwargs['namespace'] = namespace
    return factory(**kwargs)


def fuzz_node(module_name: str, context, *, total: int = 10_000,
              parameters: Optional[dict] = None, namespace: Optional[str] = None,
              skip_topics: tuple = ('/clock', '/parameter_events'),
              dds_copies: bool = True,
              after: Optional[Callable] = None) -> FuzzReport:
    """
    Feed ``total`` bad messages (spread over its topics) to a node; return a report.

    ``after(node, executor, helper_node)`` runs at the end, while everything is
    alive, to check outputs. Exceptions from callbacks propagate (a crash fails
    the caller's test).
    """
    module = importlib.import_module(f'tracker_planner.nodes.{module_name}')
    # The node's own drops and those of the shared checks (frame_ok, CameraInput).
    patched = [m for m in (module, common) if hasattr(m, 'warn_throttled')]
    original_warn = common.warn_throttled
    counter = {'calls': 0, 'emitted': 0, 'last': ''}

    def counting_warn(node, message, key=None):
        counter['calls'] += 1
        counter['last'] = message
        emitted = original_warn(node, message, key=key)
        counter['emitted'] += bool(emitted)
        return emitted

    for m in patched:
        m.warn_throttled = counting_warn
    node = helper = executor = None
    t0 = time.monotonic()
    try:
        node = make_node(module_name, context, parameters, namespace)
        helper = Node('fuzz_helper', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(helper)
        subs = [s for s in node.subscriptions if not s.raw and s.topic_name not in skip_topics]
        report = FuzzReport(node.get_name())

        def now_s():
            return node.get_clock().now().nanoseconds * 1e-9

        # Topics with nothing to get wrong (std_msgs/Bool) do not count towards the total.
        fuzzable = [s for s in subs if bad_variants(s.topic_name, s.msg_type, now_s())]
        per_topic = math.ceil(total / max(1, len(fuzzable)))

        for sub in subs:
            topic = sub.topic_name
            rep = TopicReport(topic, _type_name(sub.msg_type()))
            report.topics[topic] = rep
            variants = bad_variants(topic, sub.msg_type, now_s())
            rep.variants = len(variants)
            before = counter['calls']
            pub = helper.create_publisher(sub.msg_type, topic, sub.qos_profile) \
                if dds_copies else None
            if pub is not None:
                spin_until(executor, lambda: pub.get_subscription_count() > 0, 5.0)
                for v in variants:
                    pub.publish(_restamp(v.msg, now_s(), v.stamp_offset_s))
                    rep.sent_dds += 1
                    executor.spin_once(timeout_sec=0.0)
                spin_until(executor, lambda: False, 0.3)
            cheap = [v for v in variants if not v.expensive]
            if not dds_copies:
                for v in variants:
                    if v.expensive:
                        sub.callback(_restamp(v.msg, now_s(), v.stamp_offset_s))
                        rep.sent_direct += 1
            i = 0
            while cheap and rep.sent_direct + rep.sent_dds < per_topic:
                v = cheap[i % len(cheap)]
                if i % len(cheap) == 0 and hasattr(v.msg, 'header'):
                    # An out-of-order pair: a good message, then one 1 s older.
                    t = now_s()
                    sub.callback(good_message(topic, sub.msg_type, t))
                    sub.callback(good_message(topic, sub.msg_type, t - 1.0))
                    rep.sent_direct += 1
                sub.callback(_restamp(v.msg, now_s(), v.stamp_offset_s))
                rep.sent_direct += 1
                i += 1
                if i % 500 == 0:
                    executor.spin_once(timeout_sec=0.0)
            rep.drop_calls = counter['calls'] - before
        # The node is still alive and accepts a good message on every topic: one
        # round to refill what nodes pair (pose with image...), then the checked one.
        spin_until(executor, lambda: False, 0.2)
        for sub in subs:
            sub.callback(good_message(sub.topic_name, sub.msg_type, now_s()))
        for sub in subs:
            rep = report.topics[sub.topic_name]
            before = counter['calls']
            sub.callback(good_message(sub.topic_name, sub.msg_type, now_s()))
            rep.good_accepted = counter['calls'] == before
            if not rep.good_accepted:
                rep.good_drop_message = counter['last']
        if after is not None:
            after(node, executor, helper)
        report.warnings_emitted = counter['emitted']
        report.drop_calls = counter['calls']
        report.elapsed_s = time.monotonic() - t0
        return report
    finally:
        for m in patched:
            m.warn_throttled = original_warn
        if executor is not None:
            executor.shutdown()
        for n in (node, helper):
            if n is not None:
                n.destroy_node()
