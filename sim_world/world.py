"""
The simulated world: a pymunk space with static obstacles and a Nomad 200 pair.

Model (the paper's Sec. 5 experiments used two Nomad 200 robots):

- Walls (the workspace border) and obstacle polygons are static pymunk segments.
  Landmark posts are visual only: they do not block motion.
- Each robot is a dynamic disc (infinite moment, never spins) driven by
  *velocity control*: every fixed physics substep the drive's velocity
  ``speed * (cos steer, sin steer)`` is written into the body and pymunk's
  contact solver keeps the robots out of the walls, the obstacles and each other.
- Synchro drive: the command is ``(speed_mps, steer_rate_radps)``. The robot
  translates along its steering direction; the steering direction turns at the
  commanded rate clipped to ``max_turn_rate``; the speed moves toward the command
  by at most ``max_accel * dt`` per substep while its magnitude grows and by at
  most ``max_decel * dt`` while it shrinks (braking: a real base brakes harder
  than it accelerates), and is clipped to ``max_speed`` (reverse allowed, same
  bound). Braking never crosses zero within a substep; reversing then
  accelerates. The turret (= ``base_link`` yaw) follows the
  steering plus a turret offset that only changes when ``turret_rate_radps`` is
  commanded.
- Wheel odometry integrates the measured motion with configurable noise and
  drift (see :class:`WorldConfig`). The ``<robot>/odom`` frame coincides with
  ``map`` at time 0 (odometry starts at the true start pose), so the
  map -> odom transform is the identity plus accumulated drift.

A team scenario (``observers:``) has one robot per member, named as in the scenario
(``World.observers``; a single observer is named ``observer``, and in a team that name
is the first member's alias). The observers collide with each other, and each has its
own camera (its own sensor ranges), which sees the other observers as occluders.

Everything is deterministic for a given seed and sequence of calls.

Example::

    from tracker_planner.scenario import load_scenario
    from sim_world.world import World
    world = World(load_scenario('config/scenarios/default.yaml'), seed=1)
    world.command('observer', 0.5, 0.2)
    for _ in range(100):
        world.step(0.1)
    print(world.state('observer'), world.odometry('observer'))
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np
import pymunk
from sim_world.camera import Camera, CameraConfig, CameraFrame
from tracker_planner import geometry
from tracker_planner.pose import Pose2D, Twist2D, wrap_angle
from tracker_planner.scenario import RobotSpec, Scenario
from tracker_planner.settings import setting

ROBOTS = ('observer', 'target')

#: pymunk collision categories (bit masks) used for ray-query filtering.
CATEGORY_STATIC = 0b001
CATEGORY_OBSERVER = 0b010
CATEGORY_TARGET = 0b100


@dataclass(frozen=True)
class WorldConfig:
    """
    Simulation settings that are not part of the scenario.

    Odometry model, per substep with true signed travel ``ds`` along the steering
    direction and true yaw change ``dyaw``::

        ds_meas   = ds * (1 + odom_dist_scale_error) + N(0, odom_dist_noise_per_sqrt_m^2 * |ds|)
        dyaw_meas = dyaw + odom_yaw_drift_radps * dt + N(0, odom_yaw_noise_per_sqrt_m^2 * |ds|)

    so after travelling a distance D straight the along-track error has std
    ``odom_dist_noise_per_sqrt_m * sqrt(D)`` and mean ``odom_dist_scale_error * D``,
    and the yaw error has std ``odom_yaw_noise_per_sqrt_m * sqrt(D)`` and mean
    ``odom_yaw_drift_radps * t``.

    ``camera`` configures :meth:`World.render_camera` (noise, yaw offset, drops, bias).

    Robot limits given as +inf in the scenario fall back to the Nomad 200
    defaults here (``default_max_accel_mps2``, ``default_max_turn_rate_radps``).
    The braking limit is ``max(default_max_decel_mps2, max_accel)`` for every robot
    (the scenario has no braking key): a robot always brakes at least as hard as
    it accelerates. The 4 m/s^2 default (0.4 g, below the ~6 m/s^2 at which a
    0.25 m radius base with its centre of mass ~0.4 m high would tip) lets the
    driver's watchdog stop a robot from the 0.6 m/s top speed in 0.15 s.
    """

    substep_s: float = setting(0.02, 'Longest physics substep (s).')
    odom_dist_noise_per_sqrt_m: float = setting(
        0.01, 'Odometry distance noise: std (m) after 1 m travelled.')
    odom_yaw_noise_per_sqrt_m: float = setting(
        0.01, 'Odometry yaw noise: std (rad) after 1 m travelled.')
    odom_dist_scale_error: float = setting(0.0, 'Systematic odometry distance scale error.')
    odom_yaw_drift_radps: float = setting(0.0, 'Systematic odometry yaw drift (rad/s).')
    default_max_accel_mps2: float = setting(
        1.0, 'Acceleration limit of a robot whose scenario gives none (m/s^2).')
    default_max_decel_mps2: float = setting(
        4.0, 'Least braking deceleration of every robot (m/s^2).')
    default_max_turn_rate_radps: float = setting(
        2.0, 'Steering rate limit of a robot whose scenario gives none (rad/s).')
    solver_iterations: int = setting(10, 'pymunk solver iterations per substep.')
    collision_slop_m: float = setting(0.001, 'pymunk collision slop (m).')
    camera: CameraConfig = CameraConfig()


@dataclass(frozen=True)
class RobotState:
    """
    Ground-truth state of one robot in ``map``.

    ``yaw_rad`` is the turret / ``base_link`` yaw, ``steer_rad`` the direction of
    translation, ``speed_mps`` the drive speed along it (what the wheels do),
    ``vx_mps``/``vy_mps`` the actual velocity over the last substep (zero when
    blocked by a wall), ``steer_rate_radps`` the applied steering rate.
    """

    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float
    steer_rate_radps: float
    steer_rad: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    radius_m: float = 0.0

    @property
    def position(self) -> tuple[float, float]:
        """Return (x_m, y_m)."""
        return (self.x_m, self.y_m)


@dataclass
class _Robot:
    spec: RobotSpec
    body: pymunk.Body
    shape: pymunk.Circle
    max_speed: float
    max_accel: float
    max_turn_rate: float
    steer: float
    max_decel: float = math.inf
    turret_offset: float = 0.0
    speed: float = 0.0
    steer_rate: float = 0.0
    cmd_speed: float = 0.0
    cmd_steer_rate: float = 0.0
    cmd_turret_rate: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    odom: list = field(default_factory=lambda: [0.0, 0.0, 0.0])  # x, y, steering
    px: float = 0.0
    py: float = 0.0
    desired: tuple = (0.0, 0.0)
    prev_steer: float = 0.0
    travelled_m: float = 0.0
    odom_v: float = 0.0
    odom_w: float = 0.0


def _ramp_speed(speed: float, target: float, accel_step: float, decel_step: float) -> float:
    """
    Return the drive speed after one substep toward ``target``.

    While the magnitude shrinks (braking) the speed changes by at most
    ``decel_step`` and stops at zero; otherwise by at most ``accel_step``.
    """
    if speed > 0.0 and target < speed:
        return max(speed - decel_step, target, 0.0)
    if speed < 0.0 and target > speed:
        return min(speed + decel_step, target, 0.0)
    return speed + min(max(target - speed, -accel_step), accel_step)


def _velocity_control(robot: _Robot):
    # pymunk calls this before the contact solver, so the solver corrects the drive
    # velocity against contacts before positions are integrated (no penetration).
    def velocity_func(body, gravity, damping, dt):
        body.velocity = robot.desired
        body.angular_velocity = 0.0
    return velocity_func


class World:
    """
    A deterministic two-robot world built from a scenario.

    Cheap to build (about a millisecond) and to step; no threads, clocks or I/O.
    ``render_camera()`` builds the :class:`sim_world.camera.Camera` on first use.
    """

    def __init__(self, scenario: Scenario, config: Optional[WorldConfig] = None,
                 seed: int = 0) -> None:
        self.scenario = scenario
        self.config = config if config is not None else WorldConfig()
        self.seed = int(seed)
        self._rng = np.random.default_rng([self.seed, 4])
        self.time_s = 0.0
        self._noisy = (self.config.odom_dist_noise_per_sqrt_m > 0.0
                       or self.config.odom_yaw_noise_per_sqrt_m > 0.0)
        ws = scenario.workspace

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.iterations = self.config.solver_iterations
        space.collision_slop = self.config.collision_slop_m
        space.damping = 1.0
        self.space = space

        # Static edges: obstacles then walls (kept for the ray casters too).
        obs = geometry.obstacles(scenario)
        self.edges_a, self.edges_b = obs.seg_a, obs.seg_b
        static = space.static_body
        for a, b in zip(self.edges_a, self.edges_b):
            seg = pymunk.Segment(static, tuple(a), tuple(b), 0.0)
            seg.friction = 0.0
            seg.elasticity = 0.0
            seg.filter = pymunk.ShapeFilter(categories=CATEGORY_STATIC)
            space.add(seg)

        self._robots: dict[str, _Robot] = {}
        #: The observers' names, in the team's order (``('observer',)`` for one).
        self.observers: tuple[str, ...] = tuple(scenario.team_names)
        self._cameras: dict[str, Camera] = {}
        robots = [(n, spec, CATEGORY_OBSERVER) for n, spec in zip(self.observers, scenario.team)]
        for name, spec, cat in robots + [('target', scenario.target, CATEGORY_TARGET)]:
            start = spec.start if spec.start is not None else (ws.width / 2, ws.height / 2)
            radius = max(spec.radius, 1e-3)
            body = pymunk.Body(1.0, math.inf, body_type=pymunk.Body.DYNAMIC)
            body.position = (float(start[0]), float(start[1]))
            shape = pymunk.Circle(body, radius)
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.filter = pymunk.ShapeFilter(categories=cat)
            space.add(body, shape)
            accel = spec.max_accel if math.isfinite(spec.max_accel) \
                else self.config.default_max_accel_mps2
            turn = spec.max_turn_rate if math.isfinite(spec.max_turn_rate) \
                else self.config.default_max_turn_rate_radps
            robot = _Robot(spec=spec, body=body, shape=shape, max_speed=spec.max_speed,
                           max_accel=accel, max_turn_rate=turn, steer=float(spec.heading),
                           max_decel=max(accel, self.config.default_max_decel_mps2))
            robot.odom = [float(start[0]), float(start[1]), float(spec.heading)]
            robot.prev_steer = robot.steer
            robot.px, robot.py = float(start[0]), float(start[1])
            body.velocity_func = _velocity_control(robot)
            self._robots[name] = robot
        if 'observer' not in self._robots:
            self._robots['observer'] = self._robots[self.observers[0]]

    # ------------------------------------------------------------------ control

    def command(self, robot: str, speed_mps: float, steer_rate_radps: float,
                turret_rate_radps: float = 0.0) -> None:
        """
        Set a robot's drive command, held until the next call.

        Non-finite values are treated as 0. Limits are applied inside
        :meth:`step`, so any value is safe.
        """
        r = self._robots[robot]
        r.cmd_speed = float(speed_mps) if math.isfinite(speed_mps) else 0.0
        r.cmd_steer_rate = float(steer_rate_radps) if math.isfinite(steer_rate_radps) else 0.0
        r.cmd_turret_rate = float(turret_rate_radps) if math.isfinite(turret_rate_radps) \
            else 0.0

    def step(self, dt_s: float) -> None:
        """
        Advance the world by dt_s seconds.

        Runs ``n = ceil(dt_s / substep_s)`` equal substeps of ``dt_s / n`` (so the
        physics step never exceeds ``substep_s``); dt_s <= 0 does nothing.
        """
        if not dt_s > 0.0:
            return
        n = max(1, int(math.ceil(dt_s / self.config.substep_s - 1e-9)))
        h = dt_s / n
        for _ in range(n):
            self._substep(h)
        self.time_s += dt_s

    def _substep(self, h: float) -> None:
        robots = [self._robots[n] for n in self.observers + ('target',)]
        for r in robots:
            target = min(max(r.cmd_speed, -r.max_speed), r.max_speed)
            r.speed = _ramp_speed(r.speed, target, r.max_accel * h, r.max_decel * h)
            r.steer_rate = min(max(r.cmd_steer_rate, -r.max_turn_rate), r.max_turn_rate)
            r.steer = wrap_angle(r.steer + r.steer_rate * h)
            if r.cmd_turret_rate:
                r.turret_offset = wrap_angle(r.turret_offset + r.cmd_turret_rate * h)
            r.desired = (r.speed * math.cos(r.steer), r.speed * math.sin(r.steer))
        self.space.step(h)
        cfg = self.config
        for r in robots:
            x, y = r.body.position
            dx, dy = x - r.px, y - r.py
            r.px, r.py = x, y
            r.vx = dx / h
            r.vy = dy / h
            # Wheel odometry. pymunk integrates positions with the velocity solved in
            # the previous substep, so this substep's travel is along that steering.
            ds = dx * math.cos(r.prev_steer) + dy * math.sin(r.prev_steer)
            ds_m = ds * (1.0 + cfg.odom_dist_scale_error)
            dsteer_m = (r.steer_rate + cfg.odom_yaw_drift_radps) * h
            if self._noisy and ds != 0.0:
                z = self._rng.standard_normal(2)
                root = math.sqrt(abs(ds))
                ds_m += cfg.odom_dist_noise_per_sqrt_m * root * z[0]
                dsteer_m += cfg.odom_yaw_noise_per_sqrt_m * root * z[1]
            o = r.odom
            o[0] += ds_m * math.cos(o[2])
            o[1] += ds_m * math.sin(o[2])
            o[2] = wrap_angle(o[2] + dsteer_m)
            r.prev_steer = r.steer
            r.travelled_m += abs(ds)
            r.odom_v = ds_m / h
            r.odom_w = dsteer_m / h + r.cmd_turret_rate

    # ------------------------------------------------------------------ queries

    def state(self, robot: str) -> RobotState:
        """Return the ground-truth state of an observer (by name) or ``'target'`` in ``map``."""
        r = self._robots[robot]
        return RobotState(x_m=r.px, y_m=r.py,
                          yaw_rad=wrap_angle(r.steer + r.turret_offset),
                          speed_mps=r.speed, steer_rate_radps=r.steer_rate,
                          steer_rad=r.steer, vx_mps=r.vx, vy_mps=r.vy,
                          radius_m=r.shape.radius)

    def odometry(self, robot: str) -> tuple[Pose2D, Twist2D]:
        """
        Return the wheel odometry of a robot: pose in ``<robot>/odom`` and body twist.

        The pose starts at the true start pose and drifts per :class:`WorldConfig`;
        the twist is (measured speed along the steering, measured yaw rate) over
        the last substep.
        """
        r = self._robots[robot]
        yaw = wrap_angle(r.odom[2] + r.turret_offset)
        return Pose2D(r.odom[0], r.odom[1], yaw), Twist2D(r.odom_v, r.odom_w)

    def odometry_covariance(self, robot: str) -> list[list[float]]:
        """
        Return the 3x3 (x, y, yaw) covariance the odometry noise model predicts.

        Diagonal: position variance ``sigma_d^2 * D`` per axis and yaw variance
        ``sigma_yaw^2 * D`` after a travelled distance D, plus 1e-6 so it is
        never singular (the systematic errors are not included).
        """
        r = self._robots[robot]
        cfg = self.config
        var_d = cfg.odom_dist_noise_per_sqrt_m ** 2 * r.travelled_m + 1e-6
        var_yaw = cfg.odom_yaw_noise_per_sqrt_m ** 2 * r.travelled_m + 1e-6
        return [[var_d, 0.0, 0.0], [0.0, var_d, 0.0], [0.0, 0.0, var_yaw]]

    def limits(self, robot: str) -> tuple[float, float, float]:
        """Return the effective (max_speed_mps, max_accel_mps2, max_turn_rate_radps)."""
        r = self._robots[robot]
        return r.max_speed, r.max_accel, r.max_turn_rate

    def max_decel(self, robot: str) -> float:
        """Return the effective braking limit (m/s^2) of a robot."""
        return self._robots[robot].max_decel

    def set_pose(self, robot: str, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Teleport a robot (stopped, turret aligned); its odometry restarts there."""
        r = self._robots[robot]
        r.body.position = (float(x_m), float(y_m))
        r.body.velocity = (0.0, 0.0)
        r.steer = wrap_angle(float(yaw_rad))
        r.turret_offset = 0.0
        r.speed = r.steer_rate = r.vx = r.vy = 0.0
        r.odom = [float(x_m), float(y_m), r.steer]
        r.prev_steer = r.steer
        r.desired = (0.0, 0.0)
        r.px, r.py = float(x_m), float(y_m)
        self.space.reindex_shapes_for_body(r.body)

    def camera(self, observer: str = 'observer') -> Camera:
        """Return the camera of one observer (built on first use; its own seeded noise)."""
        name = self.observers[0] if observer == 'observer' else observer
        cam = self._cameras.get(name)
        if cam is None:
            i = self.observers.index(name)
            others = [self._robots[n].shape.radius for n in self.observers if n != name]
            # The first observer keeps the single observer's seed (same frames for one).
            seed = self.seed if i == 0 else self.seed + 1_000_003 * i
            cam = Camera(self.scenario.member(i), self.config.camera, seed=seed,
                         other_radii=tuple(others))
            self._cameras[name] = cam
        return cam

    def _others_xy(self, name: str):
        if len(self.observers) == 1:
            return None
        return np.array([(self._robots[n].px, self._robots[n].py) for n in self.observers
                         if n != name and self._robots[n] is not self._robots[name]])

    def warm_up_camera(self) -> None:
        """
        Build the cameras and cast their rays once, rendering no frame (no noise is drawn).

        Loads the compiled ray caster now (about 0.6 s the first time in a process), so
        that the first frame of a run is not late; the frames stay as without it.
        """
        t = self.state('target')
        for name in self.observers:
            o = self.state(name)
            self.camera(name).cast(o.x_m, o.y_m, o.yaw_rad, (t.x_m, t.y_m),
                                   self._others_xy(name))

    def render_camera(self, observer: str = 'observer') -> CameraFrame:
        """
        Render an observer's omnidirectional camera (see :mod:`sim_world.camera`).

        Returns a :class:`sim_world.camera.CameraFrame` with ``image`` (H, W, 3)
        uint8, ``ranges_m`` (W,) per image column, ``hit`` (W,), ``dropped`` and
        ``time_s``. The other observers occlude and show as obstacles. The camera's
        noise draws use their own seeded generator, so rendering never changes the
        physics or odometry.
        """
        name = self.observers[0] if observer == 'observer' else observer
        return self.camera(name).render(self.state(name), self.state('target'), self.time_s,
                                        self._others_xy(name))
