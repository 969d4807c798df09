"""Shared node plumbing: QoS profiles named once, parameters, a Jazzy-style main."""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Hashable, Optional, Sequence

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy,
                       qos_profile_sensor_data, QoSProfile, ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions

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
#: Liveliness lease (s, wall clock) of the lively chain topics: a publisher whose
#: process died is reported not alive by its subscriptions' liveliness-changed event
#: 0.15-0.20 s later (measured, SIGKILL, Fast DDS). A subscription asking for a lease
#: must ask >= this one; subscriptions with the default (infinite) lease match too.
LIVELINESS_LEASE_S = 0.2


def lively_command_qos(lease_s: float = LIVELINESS_LEASE_S) -> QoSProfile:
    """Return COMMAND_QOS with AUTOMATIC liveliness and a lease of ``lease_s`` seconds."""
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(
                          nanoseconds=int(round(lease_s * 1e9))))


#: Commands, goals and poses whose publisher's death must be noticed at once (the
#: planner's goal, the localizer's pose, the tracker's estimate): COMMAND_QOS plus
#: AUTOMATIC liveliness with a LIVELINESS_LEASE_S lease, for both ends.
LIVELY_COMMAND_QOS = lively_command_qos()


def liveliness_callbacks(on_change: Callable[[bool], None]) -> SubscriptionEventCallbacks:
    """
    Return a subscription's event callbacks that report its publishers' liveliness.

    ``on_change(alive)`` is called on each liveliness-changed event, alive being
    True while at least one matched publisher is alive (a lively publisher whose
    process died turns not alive after its lease; a new one, e.g. a restart, alive
    again). Only a subscription with a finite lease (LIVELY_COMMAND_QOS) gets the
    not-alive events of a dead process.
    """
    return SubscriptionEventCallbacks(liveliness=lambda info: on_change(info.alive_count > 0))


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


class ShutdownRequest:
    """
    SIGINT/SIGTERM as a request the spin loop honours between callbacks.

    rclpy's own handlers shut the context down from another thread at once, so a
    callback that is running publishes on an invalid context (an RCLError the
    EventsExecutor logs as FATAL with a traceback), and Python's SIGINT handler
    raises KeyboardInterrupt wherever the main thread is, a callback included.
    Instead the Python handlers here only set ``requested``, and a daemon thread
    reading the signal wakeup fd calls ``wake`` (the executor's ``wake``) so a
    blocked ``spin_once`` returns at once. Install from the main thread only
    (``install`` returns False elsewhere and changes nothing).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = threading.Event()
        self.wake = None
        self._lock = threading.Lock()

    def install(self) -> bool:
        """Install the handlers and the wakeup thread; return False off the main thread."""
        if threading.current_thread() is not threading.main_thread():
            return False
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        for sig in self.SIGNALS:
            signal.signal(sig, self._on_signal)
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        threading.Thread(target=self._watch, args=(read_fd,), name='shutdown-signals',
                         daemon=True).start()
        return True

    def ignore(self) -> None:
        """
        Ignore further SIGINT/SIGTERM (the node is down; the process is ending).

        Python's finalisation resets a signal with a Python handler to its default
        action, and the middleware's teardown after it takes ~1 s: a signal then
        killed the process (exit -2). An ignored signal is left ignored.
        """
        for sig in self.SIGNALS:
            signal.signal(sig, signal.SIG_IGN)

    def _on_signal(self, signum, frame) -> None:
        self.requested.set()

    def _watch(self, read_fd: int) -> None:
        # Python writes the number of every signal it handles: react to ours only.
        ours = {int(sig) for sig in self.SIGNALS}
        while True:
            data = os.read(read_fd, 64)
            if not data:
                return
            if ours.intersection(data):
                self.requested.set()
                self.trigger()

    def set_wake(self, wake) -> None:
        """Call ``wake()`` (or nothing, for None) when a signal arrives."""
        with self._lock:
            self.wake = wake
        if wake is not None and self.requested.is_set():
            self.trigger()

    def trigger(self) -> None:
        """Wake the executor if a wake-up is set (never raises)."""
        with self._lock:
            if self.wake is None:
                return
            try:
                self.wake()
            except Exception:  # noqa: B902 - a node being destroyed; the loop polls anyway
                pass


#: spin_node's timeout per spin_once (s): how often the loop polls without a wake-up.
SPIN_TIMEOUT_S = 0.5


def spin_node(node_factory, args: Optional[Sequence[str]] = None) -> int:
    """
    Init, build the node, spin until shutdown, clean up; the Jazzy main form.

    SIGINT and SIGTERM (any number of them, at any moment after the call) end the
    spin between callbacks: the callback running finishes, the node is destroyed,
    the context shut down, and 0 returned, without a traceback or a FATAL log
    (see ShutdownRequest). Off the main thread rclpy's own handlers apply.
    """
    stop = ShutdownRequest()
    installed = stop.install()
    if installed:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        stop.set_wake(executor.wake)
        while rclpy.ok() and not stop.requested.is_set():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # A signal can invalidate the context while spin builds its wait set: that is a
        # shutdown, not a fault. Anything else is a real error.
        if rclpy.ok():
            raise
    finally:
        stop.set_wake(None)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if installed:
            stop.ignore()
    return 0
