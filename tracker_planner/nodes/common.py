"""
Shared node plumbing, written once for every node.

QoS profiles named once; parameters (one at a time, or every field of a
configuration dataclass); the node clock; the frame check and the throttled
warning of a dropped message; the checked camera input of the perception nodes;
a Jazzy-style main.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, MISSING
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Hashable, Iterable, Mapping, Optional, Sequence, Tuple

from msg_adapters.geometry import time_from_ros
from msg_adapters.perception import image_from_ros, scan_from_ros
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy,
                       qos_profile_sensor_data, QoSProfile, ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from tracker_planner.errors import InputError, ScenarioError
from tracker_planner.perception.pipeline import FramePairer
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, Scenario
from tracker_planner.settings import description, setting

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


def declare(node: Node, name: str, default: Any, text: str) -> Any:
    """Declare a parameter with a description and return its value."""
    node.declare_parameter(name, default, ParameterDescriptor(description=text))
    return node.get_parameter(name).value


#: Python types a parameter can take its type from (the field's default).
_PARAMETER_TYPES = (bool, int, float, str, list, tuple)


def declare_config(node: Node, cls: type, *, prefix: str = '', skip: Iterable[str] = (),
                   names: Optional[Mapping[str, str]] = None,
                   defaults: Optional[Mapping[str, Any]] = None,
                   descriptions: Optional[Mapping[str, str]] = None) -> dict[str, Any]:
    """
    Declare one parameter per field of the dataclass ``cls``; return {field: value}.

    The parameter of field ``f`` is ``prefix + names.get(f, f)``, typed by its
    default (``defaults[f]`` if given, else the field's own) and described by
    ``descriptions[f]`` if given, else by the field's ``setting`` description.
    Fields in ``skip`` are not declared (and not returned). A field with no
    description, or whose default a parameter cannot hold (None, a nested
    dataclass), must be skipped: a TypeError names it otherwise. Values come back
    as the field's type (a list for a tuple field).
    """
    skip, names = set(skip), dict(names or {})
    defaults, descriptions = dict(defaults or {}), dict(descriptions or {})
    unknown = (skip | set(names) | set(defaults) | set(descriptions)) - \
        {f.name for f in fields(cls)}
    if unknown:
        raise TypeError(f'declare_config({cls.__name__}): no field(s) {sorted(unknown)}')
    values = {}
    for f in fields(cls):
        if f.name in skip:
            continue
        default = defaults.get(f.name, f.default)
        text = descriptions.get(f.name) or description(f)
        if default is MISSING or not isinstance(default, _PARAMETER_TYPES) or not text:
            raise TypeError(f'declare_config({cls.__name__}): field {f.name!r} needs a '
                            'description and a bool/int/float/str/list default, or skip it')
        if f.type in ('float', float) and type(default) is int:
            default = float(default)  # a double parameter, so that YAML may write 1.0
        ros_default = list(default) if isinstance(default, tuple) else default
        value = declare(node, prefix + names.get(f.name, f.name), ros_default, text)
        values[f.name] = tuple(value) if isinstance(default, tuple) else value
    return values


def declare_scenario(node: Node, use: str) -> Scenario:
    """
    Declare the ``scenario`` parameter and return the scenario it names.

    ``use`` says what the node takes from it (shown in the description). A
    scenario that does not load is logged as an error (naming the file and the
    problem) and its ScenarioError raised.
    """
    name = declare(node, 'scenario', 'default',
                   f'Scenario file path or name under config/scenarios/ ({use}).')
    try:
        return load_scenario(resolve_scenario(str(name)))
    except ScenarioError as exc:
        node.get_logger().error(str(exc))
        raise


def declare_member(node: Node, scenario: Scenario) -> tuple[str, Scenario]:
    """
    Declare ``member`` and return (its name, the scenario as that observer sees it).

    ``member`` names one observer of the scenario's team (``observers:``); empty takes
    the first (a single ``observer:`` is the team of one named ``observer``). The view
    is ``Scenario.member``: that observer's start, limits and sensor as ``observer``.
    An unknown name is logged and raised as InputError naming the parameter.
    """
    name = str(declare(node, 'member', '', 'Observer of the team (observers: name) this '
                       'node serves; empty = the first (or the single observer).'))
    names = scenario.team_names
    if not name:
        name = names[0]
    if name not in names:
        message = (f'parameter member: no observer {name!r} in scenario {scenario.name} '
                   f'(its observers: {", ".join(names)})')
        node.get_logger().error(message)
        raise InputError(message)
    index = names.index(name)
    return name, (scenario.member(index) if scenario.observers else scenario)


def now_s(node: Node) -> float:
    """Return the node clock in seconds (sim time under use_sim_time)."""
    return node.get_clock().now().nanoseconds * 1e-9


_last_warning_s: dict = {}


def warn_throttled(node: Node, message: str, key: Optional[Hashable] = None) -> bool:
    """
    Log a dropped-input warning at most every WARN_THROTTLE_S per node and call site.

    rclpy's own ``throttle_duration_sec`` keys on the first frame outside rclpy,
    which would be this function: one shared throttle for every topic of a node,
    so a stream of bad odometry would hide a bad image. Keyed on our caller
    instead, or on ``key`` when a shared validator (``frame_ok``, ``CameraInput``)
    names the topic and the problem itself. Return True when the warning was emitted.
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


def frame_ok(node: Node, topic: str, frame_id: str, expected: str) -> bool:
    """Return True when ``frame_id`` is ``expected``; else warn (throttled) and return False."""
    if frame_id == expected:
        return True
    warn_throttled(node, f'{topic}: dropped: frame_id {frame_id!r}, expected {expected!r}',
                   key=(topic, 'frame'))
    return False


def all_finite(*values: float) -> bool:
    """Return True when every value is a finite float (guards message fields)."""
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


def decode(node: Node, topic: str, msg: Any, from_ros: Callable[..., Any],
           frame: Optional[str] = None, *args: Any) -> Any:
    """
    Return ``from_ros(msg, *args)``, or None when the message is dropped.

    Dropped, with a throttled warning naming the topic and the problem: a
    ``header.frame_id`` other than ``frame`` (when given), and whatever the
    adapter refuses (its ValueError).
    """
    if frame is not None and not frame_ok(node, topic, msg.header.frame_id, frame):
        return None
    try:
        return from_ros(msg, *args)
    except ValueError as exc:
        warn_throttled(node, f'{topic}: dropped: {exc}', key=(topic, 'decode'))
        return None


IMAGE_TOPIC = '/observer/camera/image_raw'
SCAN_TOPIC = '/observer/camera/scan'

#: (stamp s, array): a checked image (H x W x 3 uint8) or scan (W ranges).
Stamped = Tuple[float, np.ndarray]


@dataclass(frozen=True)
class CameraSettings:
    """The camera input parameters every node that reads the camera declares."""

    image_width: int = setting(720, 'Expected image width / scan beams.')
    image_height: int = setting(32, 'Expected image height.')
    camera_frame: str = setting('observer/camera', 'frame_id of image and scan.')
    max_future_s: float = setting(
        0.5, 'Messages stamped further ahead of the clock are dropped (s).')


class CameraInput:
    """
    Checked camera input: the omnidirectional camera's image and scan of one node.

    It turns ``sensor_msgs/Image`` and ``sensor_msgs/LaserScan`` messages into
    (stamp, array) pairs, or drops them with a throttled warning that names the
    topic and the problem: wrong ``frame_id``, an encoding or size that is not the
    camera's, non-finite ranges, and stamps ahead of the node's clock. Each kind
    of problem of each topic is throttled on its own.
    """

    def __init__(self, node: Node, settings: CameraSettings, robot: str = 'observer') -> None:
        self.node = node
        self.settings = settings
        #: The robot's image and scan topics (``/<robot>/camera/...``).
        self.image_topic = f'/{robot}/camera/image_raw'
        self.scan_topic = f'/{robot}/camera/scan'
        self.pairer = FramePairer()
        self.subscriptions: list = []

    def in_future(self, t_s: float, topic: str) -> bool:
        """Return True (after a warning) when ``t_s`` is ahead of the node's clock."""
        now = now_s(self.node)
        if t_s > now + self.settings.max_future_s:
            warn_throttled(self.node, f'{topic}: dropped: stamp {t_s:.3f} s is ahead of the '
                           f'clock ({now:.3f} s)', key=(topic, 'future'))
            return True
        return False

    def image(self, msg: RosImage) -> Optional[Stamped]:
        """Return (stamp s, H x W x 3 uint8 image), or None when the message is dropped."""
        cfg = self.settings
        image = decode(self.node, self.image_topic, msg, image_from_ros, cfg.camera_frame)
        if image is None:
            return None
        if image.shape[:2] != (cfg.image_height, cfg.image_width):
            warn_throttled(self.node, f'{self.image_topic}: dropped: size {image.shape[1]} x '
                           f'{image.shape[0]}, expected {cfg.image_width} x {cfg.image_height}',
                           key=(self.image_topic, 'size'))
            return None
        t_s = time_from_ros(msg.header.stamp)
        if self.in_future(t_s, self.image_topic):
            return None
        return t_s, image

    def scan(self, msg: RosLaserScan) -> Optional[Stamped]:
        """Return (stamp s, W ranges in image-column order), or None when dropped."""
        cfg = self.settings
        ranges = decode(self.node, self.scan_topic, msg, scan_from_ros, cfg.camera_frame,
                        cfg.image_width)
        if ranges is None:
            return None
        t_s = time_from_ros(msg.header.stamp)
        if self.in_future(t_s, self.scan_topic):
            return None
        return t_s, ranges

    def close(self) -> None:
        """Destroy the image and scan subscriptions (the node stops reading the camera)."""
        for sub in self.subscriptions:
            self.node.destroy_subscription(sub)
        self.subscriptions = []


#: on_frame(t_s, image, ranges or None): a checked image and the scan of its stamp.
FrameCallback = Callable[[float, np.ndarray, Optional[np.ndarray]], None]


def subscribe_camera(node: Node, on_frame: FrameCallback, robot: str = 'observer',
                     settings: Optional[CameraSettings] = None) -> CameraInput:
    """
    Read the camera on ``node``: declare its parameters, subscribe, check, pair.

    Declares the ``CameraSettings`` parameters, subscribes to the image and the
    scan with sensor-data QoS, drops bad messages (``CameraInput``), pairs each
    image with the scan of its stamp (``FramePairer``; an image comes alone when
    no scan does) and calls ``on_frame(t_s, image, ranges)`` for each frame.
    Returns the ``CameraInput`` (its ``in_future`` check serves the node's other
    inputs; ``close`` ends the subscriptions). ``robot`` names the camera's robot
    (``/<robot>/camera/...``); ``settings`` given, nothing is declared (a node reading
    several cameras declares them once).
    """
    if settings is None:
        settings = CameraSettings(**declare_config(node, CameraSettings))
    camera = CameraInput(node, settings, robot)

    def on_image(msg: RosImage) -> None:
        checked = camera.image(msg)
        if checked is not None:
            for frame in camera.pairer.add_image(*checked):
                on_frame(*frame)

    def on_scan(msg: RosLaserScan) -> None:
        checked = camera.scan(msg)
        if checked is not None:
            for frame in camera.pairer.add_scan(*checked):
                on_frame(*frame)

    camera.subscriptions = [
        node.create_subscription(RosImage, camera.image_topic, on_image, SENSOR_QOS),
        node.create_subscription(RosLaserScan, camera.scan_topic, on_scan, SENSOR_QOS)]
    return camera


def declare_map_mode(node: Node) -> str:
    """Declare the ``map`` parameter (known | scan) and return it; InputError otherwise."""
    from tracker_planner.mapfree.planning import MAP_MODES
    mode = str(declare(node, 'map', 'known',
                       "Where the obstacles come from: known (the scenario file's) or scan "
                       '(only what /observer/camera/scan has shown; unknown space is not '
                       'free).'))
    if mode not in MAP_MODES:
        raise InputError(f'parameter map: must be one of {", ".join(MAP_MODES)}, got {mode!r}')
    return mode


def subscribe_scan(node: Node, on_scan: Callable[[float, np.ndarray], None], n_beams: int,
                   camera_frame: str = CameraSettings().camera_frame) -> None:
    """
    Subscribe to the panoramic scan alone (sensor-data QoS) for a map-free node.

    Calls ``on_scan(t_s, ranges)`` (LaserScan beam order, +inf: no return) for each
    scan that has the camera frame and the panoramic layout of ``n_beams`` beams;
    drops the others with a throttled warning naming the topic and the problem.
    """
    def callback(msg: RosLaserScan) -> None:
        ranges = decode(node, SCAN_TOPIC, msg, scan_from_ros, camera_frame, n_beams)
        if ranges is not None:
            on_scan(time_from_ros(msg.header.stamp), ranges)

    node.create_subscription(RosLaserScan, SCAN_TOPIC, callback, SENSOR_QOS)


#: The parameters calibration_node sets on the perception nodes at run time.
CALIBRATION_PARAMS = ('camera_yaw_offset_rad', 'range_scale')


def accept_calibration(node: Node, apply: Callable[[dict], None]) -> None:
    """
    Let ``CALIBRATION_PARAMS`` be set on ``node`` at run time (SetParameters).

    A set with a non-finite value, or a ``range_scale`` <= 0, is refused as a whole;
    otherwise ``apply({name: float value})`` receives the calibration parameters of
    the set (other parameters pass unchecked).
    """
    def on_set_parameters(params) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in CALIBRATION_PARAMS:
                if not all_finite(p.value) or (p.name == 'range_scale' and p.value <= 0):
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name} must be finite (and > 0)')
                changes[p.name] = float(p.value)
        if changes:
            apply(changes)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set_parameters)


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
    return spin_nodes([node_factory], args)


def spin_nodes(node_factories: Sequence, args: Optional[Sequence[str]] = None) -> int:
    """
    Like :func:`spin_node` for several nodes in this process, on one executor.

    The factories run in order (a node's name, namespace and parameters come
    from what each factory passes, e.g. its own ``cli_args``); if one raises,
    the nodes built before it are destroyed and the error propagates. On
    shutdown the nodes are destroyed in reverse order.
    """
    stop = ShutdownRequest()
    installed = stop.install()
    if installed:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        rclpy.init(args=args)
    nodes = []
    try:
        for factory in node_factories:
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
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
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        if installed:
            stop.ignore()
    return 0
