"""visualization_msgs markers for the graphic interface (gui_node), and its inputs."""

from __future__ import annotations

from typing import Optional, Sequence

from builtin_interfaces.msg import Time as RosTime
from geometry_msgs.msg import Point as RosPoint
from msg_adapters.geometry import yaw_to_quaternion
from nav_msgs.msg import Path as RosPath
import numpy as np
from std_msgs.msg import ColorRGBA as RosColor
from visualization_msgs.msg import Marker as RosMarker
from visualization_msgs.msg import MarkerArray as RosMarkerArray

Rgba = tuple[float, float, float, float]


def colour_to_ros(rgba: Rgba) -> RosColor:
    """(r, g, b, a) in [0, 1] to std_msgs/ColorRGBA."""
    return RosColor(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _marker(ns: str, marker_id: int, kind: int, frame_id: str, stamp: RosTime,
            rgba: Rgba) -> RosMarker:
    m = RosMarker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.ns = ns
    m.id = int(marker_id)
    m.type = kind
    m.action = RosMarker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color = colour_to_ros(rgba)
    return m


def _points(xy: np.ndarray, z_m: float) -> list[RosPoint]:
    return [RosPoint(x=float(x), y=float(y), z=float(z_m)) for x, y in np.asarray(xy)]


def line_strip_to_ros(ns: str, marker_id: int, xy: np.ndarray, rgba: Rgba, width_m: float,
                      frame_id: str, stamp: RosTime, z_m: float = 0.02) -> RosMarker:
    """Return a polyline (N, 2) as a LINE_STRIP marker of the given width."""
    m = _marker(ns, marker_id, RosMarker.LINE_STRIP, frame_id, stamp, rgba)
    m.scale.x = float(width_m)
    m.points = _points(xy, z_m)
    return m


def line_list_to_ros(ns: str, marker_id: int, segments: np.ndarray, colours: Sequence[Rgba],
                     width_m: float, frame_id: str, stamp: RosTime,
                     z_m: float = 0.05) -> RosMarker:
    """Segments (S, 2, 2) with one colour per segment as a LINE_LIST marker."""
    m = _marker(ns, marker_id, RosMarker.LINE_LIST, frame_id, stamp, (1.0, 1.0, 1.0, 1.0))
    m.scale.x = float(width_m)
    segs = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    m.points = _points(segs.reshape(-1, 2), z_m)
    m.colors = [colour_to_ros(c) for c in colours for _ in range(2)]
    return m


def triangles_to_ros(ns: str, marker_id: int, triangles: np.ndarray, rgba: Rgba,
                     frame_id: str, stamp: RosTime, z_m: float = 0.0) -> RosMarker:
    """Return filled triangles (T, 3, 2) as a TRIANGLE_LIST marker."""
    m = _marker(ns, marker_id, RosMarker.TRIANGLE_LIST, frame_id, stamp, rgba)
    m.points = _points(np.asarray(triangles, dtype=float).reshape(-1, 2), z_m)
    return m


def disc_to_ros(ns: str, marker_id: int, xy, radius_m: float, height_m: float, rgba: Rgba,
                frame_id: str, stamp: RosTime, yaw_rad: float = 0.0) -> RosMarker:
    """Return a vertical cylinder (robot, landmark post) standing at xy."""
    m = _marker(ns, marker_id, RosMarker.CYLINDER, frame_id, stamp, rgba)
    m.pose.position.x, m.pose.position.y = float(xy[0]), float(xy[1])
    m.pose.position.z = height_m / 2
    m.pose.orientation = yaw_to_quaternion(yaw_rad)
    m.scale.x = m.scale.y = 2.0 * float(radius_m)
    m.scale.z = float(height_m)
    return m


def text_to_ros(ns: str, marker_id: int, xy, text: str, size_m: float, rgba: Rgba,
                frame_id: str, stamp: RosTime, z_m: float = 0.6) -> RosMarker:
    """Return a camera-facing text label at xy."""
    m = _marker(ns, marker_id, RosMarker.TEXT_VIEW_FACING, frame_id, stamp, rgba)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(xy[0]), float(xy[1]), z_m
    m.scale.z = float(size_m)
    m.text = text
    return m


def delete_to_ros(ns: str, marker_id: int, frame_id: str, stamp: RosTime) -> RosMarker:
    """Return a DELETE marker (removes a marker that has nothing to show any more)."""
    m = _marker(ns, marker_id, RosMarker.LINE_STRIP, frame_id, stamp, (0.0, 0.0, 0.0, 0.0))
    m.action = RosMarker.DELETE
    return m


def markers_to_ros(markers: Sequence[RosMarker]) -> RosMarkerArray:
    """Markers to one visualization_msgs/MarkerArray."""
    return RosMarkerArray(markers=list(markers))


def path_xy_from_ros(msg: RosPath) -> Optional[np.ndarray]:
    """nav_msgs/Path to its (N, 2) xy points; None unless every coordinate is finite."""
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses],
                  dtype=float).reshape(-1, 2)
    return xy if np.all(np.isfinite(xy)) else None
