"""
The whole simulated system in one process, on the nodes' schedule (evaluate, camera mode).

``LoopSystem`` wires what a DDS trial runs as separate processes, with the same code
and the same settings (``LoopSettings``, read from config/):

- the simulator (sim_node): ``World`` stepped every ``step_period_s``; odometry, ground
  truth and the camera image + scan rendered when their periods fall due, with the
  simulator's odometry noise, camera noise and seed; a drive command older than its
  ``cmd_timeout_s`` replaced by a stop;
- the drivers (driver_node, one per robot): ``Driver`` with the controller's command
  source and the controller's stop lock (engaged while ``DrivingStep.stop_lock``;
  never here, where no node dies, but decided by the same step), speed, acceleration
  and steering-rate limits and the watchdog brake, on their control period; the
  turret rate clipped and zeroed after the timeout;
- the target (target_node): the scenario's behaviour on the latest ground truth;
- the chain: ``LocalizerStep``, ``TrackerStep``, ``PlanningStep`` and ``DrivingStep``
  (the localizer, tracker, planner and controller nodes' own steps), and the trial's
  calibration (``CalibrationStep``: calibration_node without its spin, as trials run
  it), whose fit the localizer and the tracker take once it is done.

Time runs in ticks of the simulator's ``tick_period_s``: each tick steps the world
(publishing what falls due, stamped with the exact time), then the node clock moves
to the tick's time (the /clock the nodes follow is published once per tick, after the
tick's sensor messages) and the nodes run in the order their callbacks run over DDS,
as measured from trial bags (see ``LoopSystem._tick_nodes``); timers fire on the tick
(ROS timer semantics: due at multiples of the period, missed calls skipped).
Transport and computing take no time beyond that order: this is the model of a DDS
trial at real-time factor 1 on a machine that keeps up.

Everything is deterministic for a seed (decision times aside, which are measured by
the ``clock`` passed in and change nothing). ``run`` decides with the planner's
strategy; ``steps`` is the same run as a generator of the planner's decision requests
(``PlanRequest``), each answered from outside (the Gymnasium environment).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Optional

import numpy as np
from sim_world.behaviours import make_behaviour
from sim_world.camera import CameraConfig
from sim_world.driver import (CommandLock, CommandSource, DriveLimits, Driver,
                              TurretRelay)
from sim_world.runner import HeldCommand, Periodic
from sim_world.world import RobotState, World, WorldConfig
from tracker_planner.loop.driving import DrivingConfig, DrivingStep
from tracker_planner.loop.perception import (CalibrationStep, LocalizerStep, observer_state,
                                             target_belief, TrackerStep)
from tracker_planner.loop.planning import (Loop, PlanningConfig, PlanningStep, PlanRequest,
                                           run_loop, strategy_kwargs, warm_up)
from tracker_planner.loop.settings import LoopSettings
from tracker_planner.mapfree.planning import make_planner_strategy, MapFree
from tracker_planner.perception.detection import detect
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.scenario import Scenario
from tracker_planner.strategies import Strategy


class Timer:
    """A ROS timer on the node clock: due at k * period_s, missed calls skipped."""

    def __init__(self, period_s: float, start_s: float = 0.0) -> None:
        self.period_s = float(period_s)
        self.next_s = float(start_s) + self.period_s

    def due(self, now_s: float) -> bool:
        """Return True (and schedule the next call) when a call is due at now_s."""
        if now_s < self.next_s - 1e-9:
            return False
        self.next_s += self.period_s
        if self.next_s < now_s - 1e-9:
            ahead = math.ceil((now_s - self.next_s) / self.period_s - 1e-9)
            self.next_s += ahead * self.period_s
        return True


def world_config(sim: dict) -> WorldConfig:
    """Return sim_node's WorldConfig (odometry noise, camera) from its parameters."""
    camera = CameraConfig(
        width=int(sim['image_width']), height=int(sim['image_height']),
        pixel_noise_std=float(sim['pixel_noise_std']),
        camera_yaw_offset_rad=float(sim['camera_yaw_offset_rad']),
        frame_drop_rate=float(sim['frame_drop_rate']), range_scale=float(sim['range_scale']),
        range_noise_std_m=float(sim['range_noise_std_m']))
    return WorldConfig(
        odom_dist_noise_per_sqrt_m=float(sim['odom_dist_noise_per_sqrt_m']),
        odom_yaw_noise_per_sqrt_m=float(sim['odom_yaw_noise_per_sqrt_m']),
        odom_dist_scale_error=float(sim['odom_dist_scale_error']),
        odom_yaw_drift_radps=float(sim['odom_yaw_drift_radps']), camera=camera)


def driver_limits(scenario: Scenario, robot: str, driver: dict) -> DriveLimits:
    """Return driver_node's limits for ``robot`` (parameters <= 0: the scenario's)."""
    spec = scenario.target if robot == 'target' else scenario.observer
    speed, accel, rate = (float(driver[k]) for k in ('max_speed_mps', 'max_accel_mps2',
                                                     'max_steer_rate_radps'))
    return DriveLimits(speed if speed > 0 else spec.max_speed,
                       accel if accel > 0 else spec.max_accel,
                       rate if rate > 0 else spec.max_turn_rate,
                       float(driver['watchdog_decel_mps2']))


def controller_source(driver: dict) -> CommandSource:
    """Return driver_node's ``controller`` command source (the only one a trial drives)."""
    timeout = float(driver['source']['controller']['timeout_s'])
    spec = driver['source']['controller']
    return CommandSource('controller', spec['topic'], int(spec['priority']),
                         timeout if timeout > 0 else float(driver['cmd_timeout_s']))


#: driver_node's lock that controller_node engages (DrivingStep.stop_lock).
STOP_LOCK = 'controller_stop'


def driver_locks(driver: dict) -> list[CommandLock]:
    """Return driver_node's locks (``locks``, ``lock.<name>``; [''] = none)."""
    return [CommandLock(name, spec['topic'], int(spec['priority']),
                        float(spec.get('timeout_s', 0.0)))
            for name in driver.get('locks', []) if name
            for spec in (driver['lock'][name],)]


class _Driver:
    """driver_node of one robot: arbitration, limits, watchdog, turret relay."""

    def __init__(self, limits: DriveLimits, driver: dict) -> None:
        self.driver = Driver(limits, [controller_source(driver)], driver_locks(driver))
        self.timer = Timer(float(driver['control_period_s']))
        self.turret = TurretRelay(float(driver['max_turret_rate_radps']),
                                  float(driver['cmd_timeout_s']))

    def request(self, now_s: float, speed_mps: float, steer_rate_radps: float) -> None:
        self.driver.offer('controller', now_s, speed_mps, steer_rate_radps)

    def command(self, now_s: float) -> tuple[float, float, Optional[float]]:
        speed, rate, _ = self.driver.update(now_s)
        return speed, rate, self.turret.rate(now_s)


@dataclass
class LoopRecord:
    """
    What a run of the loop leaves: the robots' positions at the ground-truth stamps.

    A team's ``observer_xy`` holds every member's position per stamp, ``distance_m``
    the nearest member's distance.
    """

    t_s: list = field(default_factory=list)
    observer_xy: list = field(default_factory=list)
    target_xy: list = field(default_factory=list)
    distance_m: list = field(default_factory=list)
    decision_times_s: list = field(default_factory=list)
    problems: dict = field(default_factory=dict)
    detected: list = field(default_factory=list)
    #: (stamp, x, y) of every published observer pose and target estimate.
    poses: list = field(default_factory=list)
    estimates: list = field(default_factory=list)


class LoopSystem:
    """The simulated system of one trial, stepped in process (see the module docstring)."""

    def __init__(self, scenario: Scenario, strategy: Optional[Strategy], seed: int,
                 settings: Optional[LoopSettings] = None, strategy_name: str = '',
                 clock: Optional[Callable[[], float]] = None) -> None:
        s = settings if settings is not None else LoopSettings.from_config()
        self.settings = s
        self.scenario = scenario
        sim = s.sim
        self.world = World(scenario, world_config(sim), seed=int(seed))
        self.step_s = float(sim['step_period_s'])
        self.tick_s = max(float(sim['tick_period_s']), self.step_s)
        self.cmd_timeout_s = float(sim['cmd_timeout_s'])
        self.periodic = {k: Periodic(float(sim[f'{k}_period_s']) or self.step_s)
                         for k in ('odom', 'ground_truth', 'camera')}
        #: The observers' names (``('observer',)`` for one) and their scenario views.
        self.members = self.world.observers
        views = [scenario.member(i) for i in range(len(self.members))]
        self.drivers = {r: _Driver(driver_limits(v, 'observer', s.driver), s.driver)
                        for r, v in zip(self.members, views)}
        self.drivers['target'] = _Driver(driver_limits(scenario, 'target', s.driver), s.driver)
        # sim_node: the commands the world holds, and when they came.
        self.sim_held = {r: HeldCommand(self.cmd_timeout_s) for r in self.drivers}
        # target_node
        self.behaviour = make_behaviour(scenario, seed=int(seed))
        self.target_timer = Timer(float(s.target['control_period_s']))
        self.truth: dict[str, RobotState] = {}
        self.truth_t_s = 0.0
        # The chain.
        pmap = PerceptionMap.from_scenario(scenario)
        self.radii = pmap.radii_by_label()
        #: One localizer per member (each from its own start).
        self.localizers = [LocalizerStep.from_params(PerceptionMap.from_scenario(v), s.localizer)
                           for v in views]
        self.localizer = self.localizers[0]
        self.localizer_timer = Timer(float(s.localizer['publish_period_s']))
        self.tracker = TrackerStep.from_params(pmap, s.tracker)
        self.tracker_timer = Timer(self.tracker.publish_period_s)
        # calibration_node (trials: no spin): fits once, hands the result over.
        self.calibration = None
        if s.calibration.get('target_nodes') and not s.calibration.get('spin', True):
            self.calibration = CalibrationStep(pmap, float(s.calibration['collect_duration_s']))
        self.calibration_timer = Timer(0.1)
        self._calibrated = None
        self.planning = PlanningStep(strategy, PlanningConfig.from_params(scenario, s.planner),
                                     strategy_name, clock, team_size=len(self.members))
        self.planner_timer = Timer(self.planning.config.fallback_period_s)
        #: One controller per member.
        self.drivings = [DrivingStep(DrivingConfig.from_params(v, s.controller), v)
                         for v in views]
        self.driving = self.drivings[0]
        if isinstance(strategy, MapFree):
            # The controller's keep-clear check sees only what the scan has shown.
            self.driving.scenario = strategy.scenario
        self.controller_timer = Timer(self.driving.config.control_period_s)
        self.now_s = 0.0
        #: The clock of the previous tick: the planner's when the tick's image arrives.
        self._clock_before = 0.0
        self.record = LoopRecord()
        #: The latest published scan (LaserScan order), None before the first frame;
        #: ``scans``: every member's (the first's is ``scan_ranges``).
        self.scan_ranges: Optional[np.ndarray] = None
        self.scans: list[Optional[np.ndarray]] = [None] * len(self.members)
        self._pending: list = []
        self._started = False

    # ----------------------------------------------------------------- simulator
    def _publish(self, force: bool = False) -> None:
        """Queue what sim_node publishes at the world's time."""
        w = self.world
        t = w.time_s
        due = {k: p.due(t) or force for k, p in self.periodic.items()}
        if due['odom']:
            for i, name in enumerate(self.members):
                pose, twist = w.odometry(name)
                self._pending.append(('odom', t, pose, twist, i))
        if due['ground_truth']:
            self._pending.append(('truth', t, [w.state(n) for n in self.members],
                                  w.state('target')))
        if due['camera']:
            shots = []
            for i, name in enumerate(self.members):
                frame = w.render_camera(name)
                if not frame.dropped:
                    ranges = frame.scan_ranges()
                    self.scans[i] = ranges
                    if i == 0:
                        self.scan_ranges = ranges
                    shots.append((i, frame.image, ranges))
            if shots:
                self._pending.append(('camera', t, shots))

    def _sim_step(self) -> None:
        w = self.world
        for robot in self.drivers:
            w.command(robot, *self.sim_held[robot].current(w.time_s))
        w.step(self.step_s)
        self._publish()

    # ----------------------------------------------------------------- nodes
    def _tick_nodes(self) -> Loop:
        """
        Run the nodes for one tick, in the order their callbacks run over DDS.

        Measured from trial bags (publish times, real-time factor 1): the simulator
        publishes the tick's odometry, ground truth and image before /clock; the
        localizer predicts and corrects with them and publishes its pose of the tick
        after the image work; the tracker processes the image with the poses published
        before; the planner gets the tracker's /target/detected before the tick's
        /clock, so its decision is stamped (and made) at the previous tick's time, with
        the tick's pose; the controller's timer fires on /clock, its goal event follows;
        target_node commands before its driver, and the drivers (niced) fire last, so
        a command made in the tick reaches the world at the next steps.

        A generator: it yields the planner's decision requests of the tick.
        """
        now = self.now_s
        pending, self._pending = self._pending, []
        frames = []
        for msg in pending:
            kind, t = msg[0], msg[1]
            if kind == 'odom':
                pose, twist, i = msg[2], msg[3], msg[4]
                self._problem(self.localizers[i].on_odometry(t, pose, twist.v_mps,
                                                             twist.omega_radps))
                self.drivings[i].on_odometry(twist.v_mps, twist.omega_radps)
                if self.calibration is not None and i == 0:
                    self.calibration.on_odometry(t, pose)
            elif kind == 'truth':
                self._sample(t, msg[2], msg[3])
                self.truth = {'observers': [_as_truth(o) for o in msg[2]],
                              'target': _as_truth(msg[3])}
                self.truth_t_s = t
            else:
                frames.append(self._perceive(t, msg[2]))
        if self.controller_timer.due(now):
            self._drive()
        if self.localizer_timer.due(now):
            for i, (localizer, driving) in enumerate(zip(self.localizers, self.drivings)):
                pose = localizer.pose(now)
                if pose is None:
                    self._problem(f'/{self.members[i]}/pose: estimate not finite; '
                                  'not published')
                    continue
                self.tracker.on_pose(pose, i)
                if i == 0:
                    self.record.poses.append((pose.t_s, pose.mean[0], pose.mean[1]))
                obs = observer_state(pose)
                self.planning.on_pose(obs, i)
                driving.on_pose(obs, now)
        for out in frames:
            if out is None:
                continue
            if out.state is not None:
                self._estimate(target_belief(out.state))
            self.record.detected.append(out.detected)
            if self.planning.detected_due(out.detected, self._clock_before):
                yield from self._decide(self._clock_before)
        if self.tracker_timer.due(now):
            state = self.tracker.prediction(now)
            if state is not None:
                self._estimate(target_belief(state))
        if self.planner_timer.due(now) and self.planning.timer_due(now):
            yield from self._decide(now)
        if self.calibration_timer.due(now) and self.calibration is not None:
            # calibration_node sets the parameters a tick after its fit.
            result = self._calibrated
            if result is not None:
                for step in (*self.localizers, self.tracker):
                    step.set_calibration(camera_yaw_offset_rad=result.camera_yaw_offset_rad,
                                         range_scale=result.range_scale)
                self.calibration = None
            else:
                self._calibrated = self.calibration.finish()
        if self.target_timer.due(now) and self.truth:
            target, team = self.truth['target'], self.truth['observers']
            nearest = min(team, key=lambda o: math.dist(o.position, target.position))
            speed, rate = self.behaviour.command(self.truth_t_s, target, nearest)
            self.drivers['target'].request(now, speed, rate)
        for robot, driver in self.drivers.items():
            if driver.timer.due(now):
                speed, rate, turret = driver.command(now)
                self.sim_held[robot].drive(self.world.time_s, speed, rate)
                if turret is not None and robot != 'target':
                    self.sim_held[robot].turret(self.world.time_s, turret)
        self._clock_before = now

    def _perceive(self, t_s: float, shots):
        """
        Run the cameras' frames of one stamp through the localizers and the tracker.

        ``shots`` holds ``(member, image, ranges)``; each member's localizer corrects
        with its own frame, and the tracker fuses every frame (one frame: its
        ``on_detections``).  Returns the tracker's output.
        """
        views = []
        for i, image, ranges in shots:
            # Both perception nodes detect the same frame: detect it once.
            detections = detect(image, ranges, radii_m=self.radii)
            if self.calibration is not None and i == 0:
                self.calibration.on_detections(t_s, detections, ranges)
            self._problem(self.localizers[i].on_detections(t_s, detections))
            views.append((i, detections))
        if len(self.members) == 1:
            out, problem = self.tracker.on_detections(t_s, views[0][1])
        else:
            out, problem = self.tracker.on_views(t_s, views)
        self._problem(problem)
        first = next((r for i, _, r in shots if i == 0), None)
        if isinstance(self.planning.strategy, MapFree) and first is not None:
            self._scan(t_s, first, out)
        return out

    def _scan(self, t_s: float, ranges: np.ndarray, out) -> None:
        """Hand a scan to the map-free planner: the pose at its stamp, calibrated ranges."""
        poses = self.tracker.poses
        if not poses:
            return
        pose = min(poses, key=lambda b: abs(b.t_s - t_s))
        cfg = self.tracker.tracker.config
        target = out.state.mean_array()[:2] if out is not None and out.detected else None
        self.planning.strategy.on_scan(pose.mean[:2], pose.mean[2] + cfg.camera_yaw_offset_rad,
                                       np.asarray(ranges) / cfg.range_scale, target)

    def _estimate(self, belief) -> None:
        self.record.estimates.append((belief.stamp_s, *belief.position))
        self.planning.on_estimate(belief)
        for driving in self.drivings:
            driving.on_estimate(belief)

    def _decide(self, now_s: float) -> Loop:
        """Request the decision due at now_s (yield it when one is made) and follow it."""
        outcome = self.planning.request(now_s)
        if isinstance(outcome, PlanRequest):
            outcome = yield outcome
        self._plan(outcome)

    def _plan(self, outcome) -> None:
        if outcome is None:
            return
        if outcome.decision is None:
            self._problem(outcome.problem)
            return
        self.record.decision_times_s.append(outcome.elapsed_s)
        if isinstance(self.planning.strategy, MapFree):
            # The controller's keep-clear check sees only what the scan has shown.
            self.driving.scenario = self.planning.strategy.scenario
        goals = [d.goal for d in outcome.decisions] or [outcome.decision.goal]
        for driving, goal in zip(self.drivings, goals):
            driving.on_goal(goal, self.now_s)
        self._drive()

    def input_alive(self, name: str, alive: bool) -> None:
        """
        Tell the controller an input turned alive or not (controller_node's ``on_alive``).

        Nothing dies in process; this is the same path for a test to take: the
        driving step drops the input's data and the lock follows at once.
        """
        changed = [d.on_input_alive(name, alive, self.now_s) for d in self.drivings]
        if any(changed):
            self._drive()

    def _drive(self) -> None:
        for name, driving in zip(self.members, self.drivings):
            cmd = driving.tick(self.now_s)
            obs = self.drivers[name]
            if any(k.name == STOP_LOCK for k in obs.driver.mux.locks):
                obs.driver.set_lock(STOP_LOCK, self.now_s, driving.stop_lock)
            obs.request(self.now_s, cmd.speed_mps, cmd.steer_rate_radps)
            if cmd.turret_rate_radps is not None:
                obs.turret.request(self.now_s, cmd.turret_rate_radps)

    def _problem(self, text: str) -> None:
        if text:
            self.record.problems[text] = self.record.problems.get(text, 0) + 1

    def _sample(self, t_s: float, observers: list, target: RobotState) -> None:
        self.record.t_s.append(t_s)
        xy = [o.position for o in observers]
        self.record.observer_xy.append(xy[0] if len(xy) == 1 else tuple(xy))
        self.record.target_xy.append(target.position)
        self.record.distance_m.append(min(math.dist(p, target.position) for p in xy))

    # ----------------------------------------------------------------- running
    def run(self, duration_s: float) -> LoopRecord:
        """Run for duration_s more (world time), deciding with the planner's strategy."""
        return run_loop(self.steps(duration_s), self.planning)

    def steps(self, duration_s: float) -> Loop:
        """
        Run for duration_s more, yielding each decision request; return the record.

        Send each request's ``PlanOutcome`` back (``PlanningStep.answer`` or
        ``complete``); the first run starts with sim_node's first messages at t = 0.
        """
        if not self._started:
            self._started = True
            self._publish(force=True)
            yield from self._tick_nodes()
        steps_per_tick = max(1, int(round(self.tick_s / self.step_s)))
        n_steps = int(round(duration_s / self.step_s))
        done = 0
        while done < n_steps:
            for _ in range(min(steps_per_tick, n_steps - done)):
                self._sim_step()
                done += 1
            self.now_s = self.world.time_s
            yield from self._tick_nodes()
        return self.record


def _as_truth(state: RobotState) -> RobotState:
    """Return a ground-truth state as target_node reads it from its message."""
    return RobotState(x_m=state.x_m, y_m=state.y_m, yaw_rad=state.yaw_rad,
                      speed_mps=state.speed_mps, steer_rate_radps=state.steer_rate_radps,
                      steer_rad=state.yaw_rad)


def make_system(scenario: Scenario, strategy_name: str, seed: int,
                strategy_params: Optional[dict] = None,
                settings: Optional[LoopSettings] = None,
                clock: Optional[Callable[[], float]] = None,
                map_mode: str = 'known') -> LoopSystem:
    """
    Build the system with planner_node's strategy parameters (n_headings, ...).

    ``map_mode`` ``scan``: the planner and the controller plan on the scan model
    (``tracker_planner.mapfree``); the simulator keeps the scenario's map.
    """
    s = settings if settings is not None else LoopSettings.from_config()
    strategy = system_strategy(scenario, strategy_name, strategy_params, s, map_mode)
    return LoopSystem(scenario, strategy, seed, s, strategy_name, clock)


def system_strategy(scenario: Scenario, strategy_name: str,
                    strategy_params: Optional[dict] = None,
                    settings: Optional[LoopSettings] = None,
                    map_mode: str = 'known') -> Strategy:
    """
    Return the strategy as planner_node builds it (its parameters, then these), warm.

    ``map_mode`` ``scan``: wrapped to plan on the scan model (``MapFree``).
    """
    s = settings if settings is not None else LoopSettings.from_config()
    params = dict(strategy_kwargs(s.planner))
    params.update(strategy_params or {})
    strategy = make_planner_strategy(strategy_name, scenario, map_mode, **params)
    warm_up(strategy, strategy.scenario)
    return strategy
