"""
Checked camera input shared by the perception nodes (tracker, localizer, calibration).

``CameraInput`` turns ``sensor_msgs/Image`` and ``sensor_msgs/LaserScan`` messages of
the omnidirectional camera into (stamp, array) pairs, or drops them with one throttled
warning that names the topic and the problem: wrong ``frame_id``, an encoding or size
that is not the camera's, non-finite ranges, and stamps ahead of the node's clock.
The warning goes through the callable the node passes in, ``warn(message, key)``, with
a key naming the topic and the kind of problem, so each kind is throttled on its own
(and tests can count the drops per node module).
"""

from typing import Callable, Optional, Tuple

from msg_adapters.geometry import time_from_ros
from msg_adapters.perception import image_from_ros, scan_from_ros
import numpy as np
from rclpy.node import Node
from tracker_planner.nodes.common import declare

IMAGE_TOPIC = '/observer/camera/image_raw'
SCAN_TOPIC = '/observer/camera/scan'

Stamped = Tuple[float, np.ndarray]


class CameraInput:
    """Validate the camera's image and scan messages for one node."""

    def __init__(self, node: Node, camera_frame: str, width: int, height: int,
                 max_future_s: float, warn: Callable[[str, tuple], None]) -> None:
        self.node = node
        self.camera_frame = camera_frame
        self.width = int(width)
        self.height = int(height)
        self.max_future_s = float(max_future_s)
        self.warn = warn

    @classmethod
    def declared(cls, node: Node, warn: Callable[[str, tuple], None]) -> 'CameraInput':
        """Declare the camera input parameters on ``node`` and return its validator."""
        width = declare(node, 'image_width', 720, 'Expected image width / scan beams.')
        max_future_s = declare(node, 'max_future_s', 0.5,
                               'Messages stamped further ahead of the clock are dropped (s).')
        height = declare(node, 'image_height', 32, 'Expected image height.')
        camera_frame = declare(node, 'camera_frame', 'observer/camera',
                               'frame_id of image and scan.')
        return cls(node, camera_frame, width, height, max_future_s, warn)

    def in_future(self, t_s: float, topic: str) -> bool:
        """Return True (after a warning) when ``t_s`` is ahead of the node's clock."""
        now = self.node.get_clock().now().nanoseconds * 1e-9
        if t_s > now + self.max_future_s:
            self.warn(f'{topic}: stamp {t_s:.3f} s is ahead of the clock ({now:.3f} s); '
                      'dropped', (topic, 'future'))
            return True
        return False

    def _frame_ok(self, msg, topic: str) -> bool:
        if msg.header.frame_id != self.camera_frame:
            self.warn(f'{topic}: frame_id {msg.header.frame_id!r}, expected '
                      f'{self.camera_frame!r}; dropped', (topic, 'frame'))
            return False
        return True

    def image(self, msg) -> Optional[Stamped]:
        """Return (stamp s, H x W x 3 uint8 image), or None when the message is dropped."""
        if not self._frame_ok(msg, IMAGE_TOPIC):
            return None
        try:
            image = image_from_ros(msg)
        except ValueError as exc:
            self.warn(f'{IMAGE_TOPIC}: {exc}; dropped', (IMAGE_TOPIC, 'decode'))
            return None
        if image.shape[:2] != (self.height, self.width):
            self.warn(f'{IMAGE_TOPIC}: size {image.shape[1]} x {image.shape[0]}, expected '
                      f'{self.width} x {self.height}; dropped', (IMAGE_TOPIC, 'size'))
            return None
        t_s = time_from_ros(msg.header.stamp)
        if self.in_future(t_s, IMAGE_TOPIC):
            return None
        return t_s, image

    def scan(self, msg) -> Optional[Stamped]:
        """Return (stamp s, W ranges in image-column order), or None when dropped."""
        if not self._frame_ok(msg, SCAN_TOPIC):
            return None
        try:
            ranges = scan_from_ros(msg, self.width)
        except ValueError as exc:
            self.warn(f'{SCAN_TOPIC}: {exc}; dropped', (SCAN_TOPIC, 'decode'))
            return None
        t_s = time_from_ros(msg.header.stamp)
        if self.in_future(t_s, SCAN_TOPIC):
            return None
        return t_s, ranges
