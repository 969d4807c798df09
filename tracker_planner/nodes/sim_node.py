"""
sim_node: steps the sim_world World and publishes /clock, odometry, ground truth and camera.

It runs on a wall-clock (steady) timer and is the source of sim time: every
``tick_period_s`` of wall time it advances the world by the elapsed wall time
times ``real_time_factor`` (at most ``MAX_CATCH_UP_S`` = 0.1 s of wall time, or 4
ticks if longer: a timer that fires late under load is caught up, an overloaded
machine runs slower rather than jumping) in fixed ``step_period_s`` steps, publishing each
topic whenever its period (in sim time) is due, stamped with sim time. It never
follows /clock itself. /clock goes out at most once per tick, after the tick's
steps, with the latest time (so at real_time_factor 10 it advances in 0.1 s
jumps at 100 Hz wall; messages of the tick carry their own exact stamps, up to one
tick ahead of /clock). Drive commands older than ``cmd_timeout_s`` (sim time)
are replaced by a stop (a safety net behind driver_node's own watchdog).
``/<robot>/drive/turret/cmd_vel`` (std_msgs/Float64, rad/s relative to the steering;
cone sensors) turns the turret; it is held the same way and zeroed after
``cmd_timeout_s``.

With ``start_paused`` it publishes nothing until the parameter is set false at
run time (run_trial does it once the recorder subscribes to every topic); it
then waits, at most ``start_match_timeout_s`` of wall time, until each of its
publishers is matched (DDS) with every subscription the graph shows on its topic,
so a recorder's late DDS matching cannot cut the start of a trial off the bag.
"""

from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.sim import (CameraFrameBytes, ClockBytes, drive_command_from_ros,
                              OdometryBytes, turret_command_from_ros)
from nav_msgs.msg import Odometry as RosOdometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as RosClock
from sensor_msgs.msg import Image as RosImage
from sensor_msgs.msg import LaserScan as RosLaserScan
from sim_world.camera import CameraConfig
from sim_world.runner import HeldCommand, Periodic
from sim_world.world import ROBOTS, World, WorldConfig
from std_msgs.msg import Float64 as RosFloat64
from tracker_planner.cli import command
from tracker_planner.nodes.common import (CLOCK_QOS, COMMAND_QOS, declare, declare_config,
                                          declare_scenario, decode, SENSOR_QOS, spin_node)
from tracker_planner.pose import Pose2D, Twist2D

#: Most wall time (s) one tick catches up (at least 4 ticks). On a loaded machine the
#: 10 ms timer often fires 20-80 ms late; a 40 ms limit lost 14-27 % of the wall time.
MAX_CATCH_UP_S = 0.1


def _bad_settings(rtf: float, tick_s: float, step_s: float, config: WorldConfig) -> list[str]:
    """Return what is wrong with the settings (empty when all are usable)."""
    cam = config.camera
    out = [f'{name} must be a finite number > 0, got {value}'
           for name, value in (('real_time_factor', rtf), ('tick_period_s', tick_s),
                               ('step_period_s', step_s), ('range_scale', cam.range_scale),
                               ('substep_s', config.substep_s))
           if not (math.isfinite(value) and value > 0)]
    out += [f'{name} must be a finite number >= 0, got {value}'
            for name, value in (('pixel_noise_std', cam.pixel_noise_std),
                                ('range_noise_std_m', cam.range_noise_std_m),
                                ('odom_dist_noise_per_sqrt_m', config.odom_dist_noise_per_sqrt_m),
                                ('odom_yaw_noise_per_sqrt_m', config.odom_yaw_noise_per_sqrt_m))
            if not (math.isfinite(value) and value >= 0)]
    out += [f'{name} must be finite, got {value}'
            for name, value in (('camera_yaw_offset_rad', cam.camera_yaw_offset_rad),
                                ('odom_dist_scale_error', config.odom_dist_scale_error),
                                ('odom_yaw_drift_radps', config.odom_yaw_drift_radps))
            if not math.isfinite(value)]
    if not 0.0 <= cam.frame_drop_rate <= 1.0:
        out.append(f'frame_drop_rate must be in [0, 1], got {cam.frame_drop_rate}')
    if cam.width < 4 or cam.height < 2:
        out.append(f'image size {cam.width} x {cam.height} too small (>= 4 x 2)')
    return out


class SimNode(Node):
    """Publish the simulated world's topics; see the module docstring."""

    def __init__(self, **node_kwargs) -> None:
        overrides = list(node_kwargs.pop('parameter_overrides', []))
        # The simulator is the clock: it must never wait for /clock itself.
        overrides = [p for p in overrides if p.name != 'use_sim_time']
        overrides.append(Parameter('use_sim_time', Parameter.Type.BOOL, False))
        super().__init__('sim_node', parameter_overrides=overrides, **node_kwargs)
        seed = declare(self, 'seed', 0, 'Seed of the odometry and camera noise.')
        self.rtf = float(declare(self, 'real_time_factor', 1.0,
                                 'Sim seconds per wall second (>0); nodes follow /clock.'))
        self.tick_s = float(declare(self, 'tick_period_s', 0.01,
                                    'Wall-clock period of the stepping timer (s).'))
        self.step_s = float(declare(self, 'step_period_s', 0.01,
                                    'Sim time per world.step call; publish times are '
                                    'multiples of it (s).'))
        periods = {
            'clock': declare(self, 'clock_period_s', 0.01,
                             'Sim-time period of /clock (s); 0 = every step. Published at '
                             'most once per tick (the latest time).'),
            'odom': declare(self, 'odom_period_s', 0.02, 'Period of <robot>/odom (s).'),
            'ground_truth': declare(self, 'ground_truth_period_s', 0.02,
                                    'Period of <robot>/ground_truth (s).'),
            'camera': declare(self, 'camera_period_s', 0.1,
                              'Period of the camera image and scan (s).'),
        }
        self.cmd_timeout_s = float(declare(self, 'cmd_timeout_s', 1.0,
                                           'Sim seconds after which an old drive command '
                                           'is replaced by a stop.'))
        self.paused = bool(declare(self, 'start_paused', False,
                                   'Publish nothing (no /clock) until this is set false at '
                                   'run time; then start once the DDS matches are complete.'))
        self.match_timeout_s = float(declare(
            self, 'start_match_timeout_s', 5.0,
            'Wall seconds to wait, on unpausing, for every subscription in the graph on our '
            'topics to be matched by our publishers (then start anyway, with a warning).'))
        camera = CameraConfig(**declare_config(
            self, CameraConfig, skip=('min_range_m', 'max_range_m'),
            names={'width': 'image_width', 'height': 'image_height'}))
        config = WorldConfig(camera=camera, **declare_config(self, WorldConfig, skip=('camera',)))
        problems = _bad_settings(self.rtf, self.tick_s, self.step_s, config)
        if problems:
            message = 'sim_node: bad parameters: ' + '; '.join(problems)
            self.get_logger().error(message)
            raise ValueError(message)
        self.scenario = declare_scenario(self, 'the world simulated')
        self.world = World(self.scenario, config=config, seed=int(seed))
        # Now, not in the first tick: that tick stalled ~0.6 s and the clock then jumped
        # 0.1 s, past the localizer's first poses (the first two images were dropped).
        self.world.warm_up_camera()
        self.periodic = {k: Periodic(float(v) if v > 0 else self.step_s)
                         for k, v in periods.items()}

        self.pub_clock = self.create_publisher(RosClock, '/clock', CLOCK_QOS)
        self.pub_odom, self.pub_truth = {}, {}
        #: Each robot's commands, held until cmd_timeout_s old (sim time).
        self.held = {robot: HeldCommand(self.cmd_timeout_s) for robot in ROBOTS}
        # One pre-serialized message per topic, rewritten in place and published as
        # bytes: the same messages as building them, ~5x cheaper (msg_adapters.sim).
        self.odom_bytes = {r: OdometryBytes(f'{r}/odom', f'{r}/base_link') for r in ROBOTS}
        self.truth_bytes = {r: OdometryBytes('map', f'{r}/base_link', zero_covariance=True)
                            for r in ROBOTS}
        self.clock_bytes = ClockBytes()
        self.camera_bytes = CameraFrameBytes(camera.width, camera.height, 'observer/camera',
                                             self.scenario.sensor.min_range,
                                             self.scenario.sensor.max_range)
        for robot in ROBOTS:
            self.pub_odom[robot] = self.create_publisher(RosOdometry, f'/{robot}/odom',
                                                         SENSOR_QOS)
            self.pub_truth[robot] = self.create_publisher(
                RosOdometry, f'/{robot}/ground_truth', SENSOR_QOS)
            self.create_subscription(RosTwist, f'/{robot}/drive/cmd_vel',
                                     lambda msg, r=robot: self.on_cmd(r, msg), COMMAND_QOS)
            self.create_subscription(RosFloat64, f'/{robot}/drive/turret/cmd_vel',
                                     lambda msg, r=robot: self.on_turret(r, msg), COMMAND_QOS)
        self.pub_image = self.create_publisher(RosImage, '/observer/camera/image_raw',
                                               SENSOR_QOS)
        self.pub_scan = self.create_publisher(RosLaserScan, '/observer/camera/scan',
                                              SENSOR_QOS)
        self.budget_s = 0.0
        self._clock_due = False
        self._last_tick = time.monotonic()
        self.steps = 0
        self.started = False
        self._unpaused_at = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.timer = self.create_timer(self.tick_s, self.on_tick,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'sim_node: scenario {self.scenario.name!r}, real_time_factor {self.rtf:g}'
            + (', paused until start_paused is set false' if self.paused else ''))
        if not self.paused:
            self._start()

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == 'start_paused':
                if p.type_ != Parameter.Type.BOOL:
                    return SetParametersResult(successful=False, reason='must be a bool')
                if p.value and self.started:
                    return SetParametersResult(successful=False,
                                               reason='the simulation runs already')
                if not p.value and self.paused:
                    self.paused = False
                    self._unpaused_at = time.monotonic()
        return SetParametersResult(successful=True)

    def unmatched_topics(self) -> list[str]:
        """Return our topics with a subscription in the graph not yet matched in DDS."""
        pubs = [self.pub_clock, self.pub_image, self.pub_scan, *self.pub_odom.values(),
                *self.pub_truth.values()]
        return [p.topic_name for p in pubs
                if p.get_subscription_count() < self.count_subscribers(p.topic_name)]

    def _start(self) -> None:
        """Publish the initial state (time 0) and start stepping."""
        self.started = True
        self._last_tick = time.monotonic()
        self.publish_due(force=True)

    def on_cmd(self, robot: str, msg: RosTwist) -> None:
        """Store a drive command (validated) for the robot."""
        command = decode(self, f'/{robot}/drive/cmd_vel', msg, drive_command_from_ros)
        if command is None:
            return
        self.held[robot].drive(self.world.time_s, *command)

    def on_turret(self, robot: str, msg: RosFloat64) -> None:
        """Store a turret rate command (validated) for the robot."""
        rate = decode(self, f'/{robot}/drive/turret/cmd_vel', msg, turret_command_from_ros)
        if rate is None:
            return
        self.held[robot].turret(self.world.time_s, rate)

    def on_tick(self) -> None:
        """Advance the world by one tick of sim time, publishing whatever falls due."""
        now = time.monotonic()
        if not self.started:
            if self.paused:
                return
            unmatched = self.unmatched_topics()
            waited_s = now - self._unpaused_at
            if unmatched and waited_s < self.match_timeout_s:
                return
            if unmatched:
                self.get_logger().warning(
                    f'sim_node: starting with subscriptions still unmatched after '
                    f'{waited_s:.1f} s on {", ".join(unmatched)}')
            else:
                self.get_logger().info(f'sim_node: every subscription matched after '
                                       f'{waited_s:.2f} s; starting')
            self._start()
            return
        # Advance by the wall time really elapsed (timers fire late under load), but
        # never catch up more than MAX_CATCH_UP_S: a slow machine just runs slower.
        elapsed = min(now - self._last_tick, max(MAX_CATCH_UP_S, 4 * self.tick_s))
        self._last_tick = now
        self.budget_s += elapsed * self.rtf
        while self.budget_s >= self.step_s - 1e-12:
            self.budget_s -= self.step_s
            for robot in ROBOTS:
                self.world.command(robot, *self.held[robot].current(self.world.time_s))
            self.world.step(self.step_s)
            self.steps += 1
            self.publish_due()
        if self._clock_due:
            # /clock at most once per wall tick (the latest time): at a high
            # real_time_factor every use_sim_time node would otherwise wake up
            # (real_time_factor / clock_period_s) times per wall second.
            self.pub_clock.publish(self.clock_bytes(self.world.time_s))
            self._clock_due = False

    def publish_due(self, force: bool = False) -> None:
        """Publish every topic whose period has elapsed at the world's time."""
        t = self.world.time_s
        due = {k: p.due(t) or force for k, p in self.periodic.items()}
        if due['clock']:
            self._clock_due = True
        if force:
            self.pub_clock.publish(self.clock_bytes(t))
            self._clock_due = False
        for robot in ROBOTS:
            if due['odom']:
                pose, twist = self.world.odometry(robot)
                self.pub_odom[robot].publish(self.odom_bytes[robot](
                    t, pose, twist, self.world.odometry_covariance(robot)))
            if due['ground_truth']:
                s = self.world.state(robot)
                self.pub_truth[robot].publish(self.truth_bytes[robot](
                    t, Pose2D(s.x_m, s.y_m, s.yaw_rad),
                    Twist2D(s.speed_mps, s.steer_rate_radps)))
        if due['camera']:
            frame = self.world.render_camera()
            if not frame.dropped:
                image, scan = self.camera_bytes(frame, t)
                self.pub_image.publish(image)
                self.pub_scan.publish(scan)


@command
def main(args=None) -> int:
    """Run sim_node."""
    return spin_node(SimNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``sim_node: error``.
    from tracker_planner.nodes.sim_node import main as _main
    sys.exit(_main())
