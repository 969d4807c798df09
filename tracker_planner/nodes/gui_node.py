"""
gui_node: the paper's graphic interface as RViz markers on /gui/markers.

It draws the obstacles and landmarks of the scenario, the observer (from its
localised pose) with its current visibility region, the target estimate with
its 2-sigma covariance ellipse, the planned path, and the line of sight from
the observer to the target estimate, green while it is clear within sensor
range and red while it is blocked.

With a cone sensor (the scenario's ``sensor.fov`` < 2*pi) it also draws the
turret: the camera's view cone (namespace ``view_cone``, the sector of half-angle
fov/2 between the sensor's min and max range, the max capped at the workspace
diagonal) around the turret yaw, and the visibility region is clipped to it (what
the camera sees now). The turret yaw is the /observer/pose yaw: ``base_link``
turns with the turret (the simulator's contract; controller_node aims with it).

A team scenario (``observers:``): every member from its ``/<name>/pose`` (marker id =
its index in the team) with its own visibility region (together: the team's union of
visibility) and its own line of sight, green for the members that see the target.
"""

from __future__ import annotations

import math
import sys
from typing import Optional

from geometry_msgs.msg import PoseWithCovarianceStamped
from msg_adapters.geometry import (covariance3_from_ros6, pose2d_from_ros, time_from_ros,
                                   time_to_ros)
from msg_adapters.gui import (delete_to_ros, disc_to_ros, line_list_to_ros,
                              line_strip_to_ros, markers_to_ros, path_xy_from_ros,
                              text_to_ros, triangles_to_ros)
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.node import Node
import shapely
from shapely.geometry import Polygon
from tracker_planner.cli import command
from tracker_planner.colours import landmark_code
from tracker_planner.geometry import visible_mask
from tracker_planner.nodes.common import (all_finite, COMMAND_QOS, declare, declare_scenario,
                                          frame_ok, LATCHED_QOS, now_s, spin_node, warn_throttled)
from tracker_planner.trial.view import covariance_ellipse_xy, triangles_xy, visible_region_xy
from visualization_msgs.msg import MarkerArray

FRAME = 'map'
OBSTACLE = (0.45, 0.45, 0.45, 1.0)
WALL = (0.1, 0.1, 0.1, 1.0)
VIEW = (1.0, 0.85, 0.3, 0.35)
OBSERVER = (0.1, 0.1, 0.1, 1.0)
TARGET = (0.15, 0.4, 0.85, 1.0)
PLAN = (0.2, 0.7, 0.9, 1.0)
SEEN = (0.16, 0.62, 0.23, 1.0)
LOST = (0.84, 0.16, 0.16, 1.0)
CONE = (0.85, 0.55, 0.05, 1.0)
MAX_COORD_M = 1e4


def view_cone_xy(xy, yaw_rad: float, fov_rad: float, min_range_m: float,
                 max_range_m: float, n_arc: int = 24) -> np.ndarray:
    """
    Return the closed outline (M, 2) of a camera's view cone (an annular sector).

    Centred on ``yaw_rad``, half-angle ``fov_rad / 2``; from ``min_range_m`` (the
    apex itself when 0) to ``max_range_m`` (finite). First point == last point.
    """
    ang = yaw_rad + np.linspace(-fov_rad / 2, fov_rad / 2, n_arc + 1)
    arc = np.column_stack([np.cos(ang), np.sin(ang)])
    p = np.asarray(xy, dtype=float)
    outer = p + max_range_m * arc
    inner = p + min_range_m * arc[::-1] if min_range_m > 0 else p[None, :]
    ring = np.concatenate([inner, outer])
    return np.concatenate([ring, ring[:1]])


def _clipped_triangles(region_xy: np.ndarray, cone_xy: np.ndarray) -> np.ndarray:
    """Return the triangles tiling the part of the region inside the cone (simple outlines)."""
    region = Polygon(region_xy)
    if not region.is_valid:
        region = region.buffer(0)
    parts = [g for g in shapely.get_parts(region.intersection(Polygon(cone_xy)))
             if g.geom_type == 'Polygon' and not g.is_empty]
    tris = [triangles_xy(np.asarray(g.exterior.coords)) for g in parts]
    return np.concatenate(tris) if tris else np.zeros((0, 3, 2))


class GuiNode(Node):
    """Publish the graphic interface's MarkerArray on a timer."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('gui_node', **node_kwargs)
        period_s = float(declare(self, 'publish_period_s', 0.2,
                                 'How often the markers are republished (s).'))
        self.stale_s = float(declare(self, 'stale_after_s', 2.0,
                                     'Inputs older than this (s, node clock) are not drawn.'))
        self.scenario = declare_scenario(self, 'what is drawn')
        sensor, ws = self.scenario.sensor, self.scenario.workspace
        self.cone = sensor.fov < 2 * math.pi - 1e-9
        self.cone_range_m = min(sensor.max_range, math.hypot(ws.width, ws.height))
        #: The observers drawn: every member of a team (``/<name>/pose``; marker id =
        #: its index), each with its own visibility region and line of sight.
        self.members = self.scenario.team_names
        self.views = [self.scenario.member(i) for i in range(len(self.members))]
        self.observers: list[Optional[tuple[float, float, float, float]]] = \
            [None] * len(self.members)  # t, x, y, yaw
        self.target: Optional[tuple[float, np.ndarray, np.ndarray]] = None  # t, xy, cov
        self.plan: Optional[np.ndarray] = None
        self.pub = self.create_publisher(MarkerArray, '/gui/markers', LATCHED_QOS)
        for i, name in enumerate(self.members):
            self.create_subscription(PoseWithCovarianceStamped, f'/{name}/pose',
                                     lambda m, i=i: self.on_pose(m, i), COMMAND_QOS)
        self.create_subscription(Odometry, '/target/estimate', self.on_estimate, COMMAND_QOS)
        self.create_subscription(Path, '/planner/plan', self.on_plan, COMMAND_QOS)
        self.static = self._static_markers()
        self.create_timer(period_s, self.publish)

    # ---------------------------------------------------------------- inputs
    @property
    def observer(self) -> Optional[tuple[float, float, float, float]]:
        """Return the (first) observer's latest pose: (t, x, y, yaw), None before one."""
        return self.observers[0]

    def on_pose(self, msg: PoseWithCovarianceStamped, member: int = 0) -> None:
        """Keep an observer's localised pose (of team member ``member``)."""
        topic = f'/{self.members[member]}/pose'
        if not frame_ok(self, topic, msg.header.frame_id, FRAME):
            return
        pose = pose2d_from_ros(msg.pose.pose)
        if not all_finite(pose.x_m, pose.y_m, pose.yaw_rad) or \
                max(abs(pose.x_m), abs(pose.y_m)) > MAX_COORD_M:
            warn_throttled(self, f'{topic}: non-finite or huge pose, dropped')
            return
        self.observers[member] = (time_from_ros(msg.header.stamp), pose.x_m, pose.y_m,
                                  pose.yaw_rad)

    def on_estimate(self, msg: Odometry) -> None:
        """Keep the target estimate and its x-y covariance."""
        if not frame_ok(self, '/target/estimate', msg.header.frame_id, FRAME):
            return
        pose = pose2d_from_ros(msg.pose.pose)
        cov = np.array(covariance3_from_ros6(msg.pose.covariance))[:2, :2]
        if not all_finite(pose.x_m, pose.y_m) or max(abs(pose.x_m), abs(pose.y_m)) > MAX_COORD_M:
            warn_throttled(self, '/target/estimate: non-finite or huge position, dropped')
            return
        if not np.all(np.isfinite(cov)) or np.abs(cov).max() > MAX_COORD_M ** 2:
            cov = np.zeros((2, 2))
            warn_throttled(self, '/target/estimate: bad covariance, drawn without ellipse')
        self.target = (time_from_ros(msg.header.stamp), np.array([pose.x_m, pose.y_m]), cov)

    def on_plan(self, msg: Path) -> None:
        """Keep the planned path."""
        if not frame_ok(self, '/planner/plan', msg.header.frame_id, FRAME):
            return
        xy = path_xy_from_ros(msg)
        if xy is None or (len(xy) and np.abs(xy).max() > MAX_COORD_M):
            warn_throttled(self, '/planner/plan: non-finite or huge points, dropped')
            return
        self.plan = xy

    # --------------------------------------------------------------- drawing
    def _static_markers(self) -> list:
        sc, stamp = self.scenario, time_to_ros(0.0)
        ws = sc.workspace
        out = [line_strip_to_ros('workspace', 0, np.array(
            [[0, 0], [ws.width, 0], [ws.width, ws.height], [0, ws.height], [0, 0]]),
            WALL, 0.05, FRAME, stamp)]
        for i, poly in enumerate(sc.obstacles):
            out.append(triangles_to_ros('obstacles', i, triangles_xy(poly), OBSTACLE,
                                        FRAME, stamp))
        for i, lm in enumerate(sc.landmarks):
            top, _ = landmark_code(i)
            rgba = tuple(c / 255 for c in top) + (1.0,)
            out.append(disc_to_ros('landmarks', i, lm.position, max(lm.radius, 0.05), 1.0,
                                   rgba, FRAME, stamp))
            out.append(text_to_ros('landmark_ids', i, lm.position, str(lm.id), 0.3,
                                   (0.0, 0.0, 0.0, 1.0), FRAME, stamp, z_m=1.3))
        return out

    def _fresh(self, t_s: float, now: float) -> bool:
        return now - t_s <= self.stale_s

    def markers(self) -> list:
        """Return every marker of the current picture (static and dynamic)."""
        now = now_s(self)
        stamp = time_to_ros(max(now, 0.0))
        sc = self.scenario
        out = list(self.static)
        tgt = self.target if self.target and self._fresh(self.target[0], now) else None
        team = [o if o and self._fresh(o[0], now) else None for o in self.observers]
        for i, (obs, view) in enumerate(zip(team, self.views)):
            out += self._observer_markers(i, obs, view, stamp)
        if tgt is not None:
            out.append(disc_to_ros('target_estimate', 0, tgt[1], max(sc.target.radius, 0.1),
                                   0.4, TARGET, FRAME, stamp))
            out.append(line_strip_to_ros('target_covariance', 0,
                                         covariance_ellipse_xy(tgt[1], tgt[2]), TARGET, 0.03,
                                         FRAME, stamp))
        else:
            out += [delete_to_ros('target_estimate', 0, FRAME, stamp),
                    delete_to_ros('target_covariance', 0, FRAME, stamp)]
        if self.plan is not None and len(self.plan) >= 2:
            out.append(line_strip_to_ros('plan', 0, self.plan, PLAN, 0.05, FRAME, stamp))
        else:
            out.append(delete_to_ros('plan', 0, FRAME, stamp))
        # Who sees the target: each member's line of sight, green while clear in range.
        for i, (obs, view) in enumerate(zip(team, self.views)):
            if obs is not None and tgt is not None:
                seen = bool(visible_mask(view, np.array(obs[1:3]), tgt[1][None, :],
                                         view.sensor.min_range, view.sensor.max_range)[0])
                seg = np.array([[obs[1:3], tgt[1]]])
                out.append(line_list_to_ros('line_of_sight', i, seg, [SEEN if seen else LOST],
                                            0.04, FRAME, stamp))
            else:
                out.append(delete_to_ros('line_of_sight', i, FRAME, stamp))
        return out

    def _observer_markers(self, i: int, obs, view, stamp) -> list:
        """Return member ``i``'s disc, visibility region (and view cone), or their deletes."""
        if obs is None:
            out = [delete_to_ros('visibility', i, FRAME, stamp),
                   delete_to_ros('observer', i, FRAME, stamp)]
            if self.cone:
                out.append(delete_to_ros('view_cone', i, FRAME, stamp))
            return out
        out = []
        xy = np.array(obs[1:3])
        region = visible_region_xy(view, xy)
        if self.cone:
            cone = view_cone_xy(xy, obs[3], view.sensor.fov, view.sensor.min_range,
                                self.cone_range_m)
            tris = _clipped_triangles(region, cone)
            out.append(line_strip_to_ros('view_cone', i, cone, CONE, 0.03, FRAME, stamp))
        else:
            tris = triangles_xy(region)
        out.append(triangles_to_ros('visibility', i, tris, VIEW, FRAME, stamp, z_m=0.01))
        out.append(disc_to_ros('observer', i, xy, max(view.observer.radius, 0.1), 0.5,
                               OBSERVER, FRAME, stamp, obs[3]))
        return out

    def publish(self) -> None:
        """Publish the whole picture."""
        self.pub.publish(markers_to_ros(self.markers()))


@command
def main(args=None) -> int:
    """Run the GUI marker publisher."""
    return spin_node(GuiNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``gui_node: error``.
    from tracker_planner.nodes.gui_node import main as _main
    sys.exit(_main())
