"""Shared node plumbing: QoS profiles named once, parameters, a Jazzy-style main."""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any, Hashable, Optional, Sequence

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

#: Sensors (camera, scan, odometry, ground truth): best effort, keep last 5.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data
#: Map-like and calibration topics: reliable, transient local, depth 1 (latched).
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Commands and estimates: reliable, volatile, depth 10.
COMMAND_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: /clock: reliable keep-last 1, as rosgraph expects.
CLOCK_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

WARN_THROTTLE_S = 2.0


def declare(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare a parameter with a description and return its value."""
    node.declare_parameter(name, default, ParameterDescriptor(description=description))
    return node.get_parameter(name).value


_last_warning_s: dict = {}


def warn_throttled(node: Node, message: str, key: Optional[Hashable] = None) -> bool:
    """
    Log a dropped-input warning at most every WARN_THROTTLE_S per node and call site.

    rclpy's own ``throttle_duration_sec`` keys on the first frame outside rclpy,
    which would be this function: one shared throttle for every topic of a node,
    so a stream of bad odometry would hide a bad image. Keyed on our caller
    instead, or on ``key`` when a shared validator (``camera_input``) names the topic and
    the problem itself. Return True when the warning was emitted.
    """
    if key is None:
        caller = sys._getframe(1)
        key = (caller.f_code.co_filename, caller.f_lineno)
    key = (id(node), key)
    now_s = time.monotonic()
    if now_s - _last_warning_s.get(key, -math.inf) < WARN_THROTTLE_S:
        return False
    _last_warning_s[key] = now_s
    node.get_logger().warning(message)
    return True


def all_finite(*values: float) -> bool:
    """Return True when every value is a finite float (guards message fields)."""
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


#: Environment variable choosing the executor of spin_node: ``events`` (default) or
#: ``single`` (rclpy's SingleThreadedExecutor).
EXECUTOR_ENV = 'TRACKER_PLANNER_EXECUTOR'


def make_executor(name: Optional[str] = None):
    """
    Return the executor spin_node uses: rclpy's EventsExecutor unless ``single``.

    The EventsExecutor (rclpy.experimental, Jazzy >= 7.1.4) dispatches in C++:
    an idle node with use_sim_time (a /clock message ~every 10-20 ms, a timer,
    50 Hz odometry) costs about half the CPU of the Python
    SingleThreadedExecutor (measured 4.3 vs 8.3 % of a core), and on 2 shared
    cores every CPU-ms saved is a wait saved in the image -> cmd_vel chain.
    ``name`` defaults to $TRACKER_PLANNER_EXECUTOR; a callback's exception still
    propagates out of spin_once, as with the Python executor. Not for a node with
    a subscription whose callback takes a MessageInfo (``lambda msg, info: ...``,
    as recorder_node's): rclpy 7.1.6's EventsExecutor then raises ``SystemError:
    null argument to internal routine`` from spin_once on the first message.
    """
    name = name or os.environ.get(EXECUTOR_ENV, 'events')
    if name == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:  # pragma: no cover - rclpy older than 7.1.4
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def spin_node(node_factory, args: Optional[Sequence[str]] = None) -> int:
    """Init, build the node, spin until shutdown, clean up; the Jazzy main form."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # A signal can invalidate the context while spin builds its wait set: that is a
        # shutdown, not a fault. Anything else is a real error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
