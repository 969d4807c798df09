"""
calibration_node: camera yaw offset and scan range scale by least squares.

At start-up it spins the observer on the spot (``spin``: commands
/observer/calibration/cmd_vel with angular.z = ``spin_rate_radps`` for
``spin_turns`` turns, then one stop; the observer's driver_node ranks that source
over the controller's /observer/cmd_vel, so the spin overrides the controller and
the controller takes over once it ends; with ``spin: false`` it only watches for
``collect_duration_s``), pairing
each image + scan with the odometry yaw at its stamp.  The robot's map pose is
the scenario start pose composed with the odometry since the first message.
It then fits the offset and scale (tracker_planner.perception.calibration),
writes ``output_path`` as a params file for ``--ros-args --params-file`` and
sets ``camera_yaw_offset_rad`` / ``range_scale`` on every node in
``target_nodes`` through their SetParameters services (retried until
``apply_timeout_s``).

The collection and the fit are ``tracker_planner.loop.perception.CalibrationStep``'s,
which ``evaluate`` runs too; the node converts messages, calls the step, commands the
spin and hands the result over.
"""

from __future__ import annotations

import os
import sys

from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.geometry import odometry_from_ros
from msg_adapters.sim import drive_command_to_ros
from nav_msgs.msg import Odometry as RosOdometry
from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters as RosSetParameters
from rclpy.node import Node
from tracker_planner.cli import command
from tracker_planner.loop.perception import CalibrationStep
from tracker_planner.nodes.common import (CALIBRATION_PARAMS, COMMAND_QOS, declare,
                                          declare_scenario, now_s, SENSOR_QOS, spin_node,
                                          subscribe_camera, warn_throttled)
from tracker_planner.perception.calibration import CalibrationResult, params_yaml
from tracker_planner.perception.pipeline import PerceptionMap


def _double(name: str, value: float) -> RosParameter:
    return RosParameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                        double_value=float(value)))


class CalibrationNode(Node):
    """Spin, collect landmark sightings and scans, fit, hand the result over."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('calibration_node', **node_kwargs)
        self.map = PerceptionMap.from_scenario(
            declare_scenario(self, 'landmarks, start pose, map'))
        self.spin = declare(self, 'spin', True,
                            'Spin on the spot at start-up (commands '
                            '/observer/calibration/cmd_vel, over the controller).')
        self.spin_rate = declare(self, 'spin_rate_radps', 0.8, 'Spin rate (rad/s).')
        self.spin_turns = declare(self, 'spin_turns', 1.0, 'Turns to spin.')
        self.collect_s = declare(self, 'collect_duration_s', 5.0,
                                 'Collection time when spin is false (s).')
        self.output_path = declare(self, 'output_path', 'calibration.yaml',
                                   'Params YAML to write ("" writes none).')
        self.target_nodes = [n for n in declare(
            self, 'target_nodes', ['tracker_node', 'localizer_node'],
            'Nodes whose camera_yaw_offset_rad / range_scale are set.') if n]
        self.apply_timeout_s = declare(self, 'apply_timeout_s', 30.0,
                                       'Give up setting parameters after this (s).')
        self.step = CalibrationStep(self.map, self.collect_s,
                                    self.spin_rate if self.spin else 0.0, self.spin_turns)
        self.phase = 'waiting'
        self.result: CalibrationResult | None = None
        self.pending: dict[str, object] = {}
        self.applied: set[str] = set()
        self._param_clients = {}
        self.t_done = None
        self.pub_cmd = self.create_publisher(RosTwist, '/observer/calibration/cmd_vel',
                                             COMMAND_QOS)
        # Sensor subscriptions only while collecting: dropped once the samples are in, so a
        # calibrated node no longer wakes (and deserialises every image) with the camera.
        # Odometry first: the executor then takes a stamp's odometry before its image, and
        # an image is placed between the odometry stamps around it.
        self._odom_sub = self.create_subscription(RosOdometry, '/observer/odom', self._on_odom,
                                                  SENSOR_QOS)
        self.camera = subscribe_camera(self, self._add_sample)
        self.create_timer(0.1, self._tick)

    # ------------------------------------------------------------------ inputs

    @property
    def samples(self) -> list:
        """Return the frames collected so far."""
        return self.step.samples

    @property
    def odom(self):
        """Return the odometry history of the collection."""
        return self.step.odom

    def _on_odom(self, msg: RosOdometry) -> None:
        t, pose, _ = odometry_from_ros(msg)
        if self.camera.in_future(t, '/observer/odom'):
            return
        problem = self.step.on_odometry(t, pose)
        if problem:
            warn_throttled(self, problem, key=problem)
        elif self.phase == 'waiting' and self.step.collecting:
            self.phase = 'collecting'

    def _add_sample(self, t_s: float, image, ranges) -> None:
        if self.phase == 'collecting':
            self.step.on_frame(t_s, image, ranges)

    # ------------------------------------------------------------------ phases

    def _tick(self) -> None:
        now = now_s(self)
        if self.phase == 'collecting':
            if self.step.elapsed_s() < self.step.collect_s:
                rate = self.step.spin_command()
                if rate is not None:
                    self.pub_cmd.publish(drive_command_to_ros(0.0, rate))
                return
            if self.spin:
                self.pub_cmd.publish(RosTwist())
            self._finish()
            self.t_done = now
        elif self.phase == 'applying':
            self._apply(now)

    def _finish(self) -> None:
        self.result = r = self.step.finish()
        self.get_logger().info(
            f'calibration from {len(self.samples)} frames: camera_yaw_offset_rad='
            f'{r.camera_yaw_offset_rad:.5f} (+-{r.yaw_offset_sigma_rad:.1e}, '
            f'{r.n_bearings} bearings), range_scale={r.range_scale:.5f} '
            f'(+-{r.range_scale_sigma:.1e}, {r.n_ranges} ranges)')
        if self.output_path:
            folder = os.path.dirname(os.path.abspath(self.output_path))
            os.makedirs(folder, exist_ok=True)
            with open(self.output_path, 'w', encoding='utf-8') as f:
                f.write(params_yaml(r, tuple(self.target_nodes) or ('tracker_node',)))
        self.phase = 'applying' if self.target_nodes else 'done'
        self.camera.close()
        if self._odom_sub is not None:
            self.destroy_subscription(self._odom_sub)
            self._odom_sub = None

    def _apply(self, now: float) -> None:
        r = self.result
        for name in self.target_nodes:
            if name in self.applied or name in self.pending:
                continue
            service = name if name.startswith('/') else f'/{name}'
            client = self._param_clients.get(name)
            if client is None:
                client = self._param_clients[name] = self.create_client(
                    RosSetParameters, f'{service}/set_parameters')
            if not client.service_is_ready():
                continue
            req = RosSetParameters.Request(parameters=[
                _double(p, getattr(r, p)) for p in CALIBRATION_PARAMS])
            future = client.call_async(req)
            self.pending[name] = future
            future.add_done_callback(lambda f, n=name: self._applied(n, f))
        if len(self.applied) == len(self.target_nodes):
            self.phase = 'done'
        elif now - self.t_done > self.apply_timeout_s:
            missing = sorted(set(self.target_nodes) - self.applied)
            self.get_logger().warning(f'calibration not applied to {missing} '
                                      f'within {self.apply_timeout_s} s')
            self.phase = 'done'

    def _applied(self, name: str, future) -> None:
        self.pending.pop(name, None)
        res = future.result()
        if res is not None and all(x.successful for x in res.results):
            self.applied.add(name)
            self.get_logger().info(f'calibration applied to {name}')
        else:
            warn_throttled(self, f'{name} refused the calibration parameters')


@command
def main(args=None) -> int:
    """Run calibration_node."""
    return spin_node(CalibrationNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``calibration_node: error``.
    from tracker_planner.nodes.calibration_node import main as _main
    sys.exit(_main())
