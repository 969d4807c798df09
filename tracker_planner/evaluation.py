"""
In-process strategy trials (no DDS) and their statistics: ``evaluate``'s engine.

A trial is described by a :class:`TrialSpec` (scenario, behaviour, strategy, seed,
duration); the same description is what ``run_trial`` runs over DDS with every node
its own process. ``run_trial(spec)`` runs it in process, in one of two perception
modes (``spec.perception``):

- ``camera``: the whole system as the nodes run it (``tracker_planner.loop.system``):
  the simulator renders the camera image and scan and applies its odometry noise, the
  drivers limit the commands, and the localizer, tracker, planner and controller steps
  run on the nodes' schedule (camera, pose, decision and control periods from config/).
  The same scenario and seed give the same trial as ``run_trial --scenario ... --seed``.
- ``ideal``: the fast model. Perception is the ground truth (optionally with Gaussian
  position noise and missed detections, ``PerceptionNoise``) with a simple velocity
  filter, and the world is stepped once per ``control_period_s`` with a 25 ms physics
  substep; the strategy decides once per stage period. It drives the same planning and
  driving steps (``PlanningStep``: lost-target handling from the last belief seen;
  ``DrivingStep``: the controller's ramp), without the camera, localizer, tracker,
  drivers or the nodes' schedule.

The behaviour under test (``random`` / ``evasive`` / ``waypoints`` / ``goals``) sets the
target's motion, with the suite's target speed bound (in m/s, or as a ratio of the
observer's max speed); when the scenario file's own motion is of that kind, its
parameters (the waypoint route, the evasive speed, the random seed and turn schedule,
the destinations) are kept, so a scenario file runs the same target in both modes. A
map's destinations stay known to the observer whatever the target does; ``goals`` on a
map without destinations draws five, seeded by the map's name.

Visibility (the sight line crosses no obstacle edge, the sensor's range annulus holds)
is sampled every control period (ideal) or at the ground-truth stamps, as the trial
report does from a bag (camera), with ``geometry.segments_visible``: the planner's and the
bag metric's predicate. Decision times are measured by the caller's
``clock`` (``time.perf_counter`` in the evaluate command), so the core stays clock-free.

Both modes' loops are generators of the planner's decision requests
(``LoopSystem.steps``, ``IdealLoop.steps``); ``run_trial`` answers them with the
strategy, the Gymnasium environment (``tracker_planner.gym``) with its agent.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Callable, Optional
import zlib

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner import mapgen
from tracker_planner.control import ControlConfig
from tracker_planner.loop.driving import DrivingConfig, DrivingStep
from tracker_planner.loop.planning import (Loop, PlanningConfig, PlanningStep, PlanRequest,
                                           run_loop, warm_up)
from tracker_planner.scenario import (EvasiveMotion, GoalsMotion, RandomMotion, Scenario,
                                      WaypointMotion)
from tracker_planner.strategies import ObserverState, Strategy, TargetBelief
from tracker_planner.strategies.team import make_scenario_strategy

BEHAVIOURS = ('random', 'evasive', 'waypoints', 'goals')
#: Perception modes of an in-process trial (see the module docstring).
PERCEPTION_MODES = ('camera', 'ideal')


@dataclass(frozen=True)
class PerceptionNoise:
    """Detections with N(0, sigma_m^2) position noise, missed with probability miss_prob."""

    sigma_m: float = 0.0
    miss_prob: float = 0.0


@dataclass(frozen=True)
class TrialSpec:
    """
    Everything that defines one trial (picklable for multiprocessing).

    ``perception`` is the in-process mode (``camera`` or ``ideal``); ``noise``,
    ``control_period_s`` and ``substep_s`` apply to ``ideal`` only (``camera`` runs on
    the nodes' settings).
    """

    strategy: str
    behaviour: str
    scenario: Scenario
    seed: int
    duration_s: float = 60.0
    control_period_s: float = 0.1
    substep_s: float = 0.025
    target_speed_mps: Optional[float] = None
    noise: PerceptionNoise = PerceptionNoise()
    strategy_params: tuple = ()
    scenario_label: str = ''
    perception: str = 'ideal'
    #: Target speed bound as a multiple of the observer's max speed (overrides
    #: ``target_speed_mps`` when set).
    target_speed_ratio: Optional[float] = None
    #: Team size (``evaluate --observers``): 0 keeps the scenario's team; K cuts it or
    #: adds observers at free starts seeded by the trial (``mapgen.with_observers``).
    observers: int = 0


@dataclass(frozen=True)
class TrialResult:
    """Metrics of one trial."""

    strategy: str
    behaviour: str
    scenario: str
    seed: int
    visible_fraction: float
    first_loss_s: float
    mean_distance_m: float
    decision_times_s: tuple = field(default=(), repr=False)
    perception: str = 'ideal'
    #: The team's size (visibility: seen by at least one member).
    observers: int = 1

    @property
    def label(self) -> str:
        """Return the strategy's name, with the team size for a team (``team_cover x2``)."""
        return self.strategy if self.observers == 1 else f'{self.strategy} x{self.observers}'


def trial_scenario(spec: TrialSpec) -> Scenario:
    """
    Return the scenario with the behaviour's motion and the target speed bound applied.

    A file motion of the behaviour's kind is kept (speed capped at the bound; a route
    loops); otherwise the behaviour's default motion replaces it.
    """
    sc = spec.scenario
    if spec.observers > 0:
        sc = mapgen.with_observers(sc, spec.observers, spec.seed)
    vt = target_speed_bound(sc, spec.target_speed_mps, spec.target_speed_ratio)
    # the destinations are part of the map: the observer keeps them whatever the target does
    sc = replace(sc, map_destinations=sc.destinations)
    target = replace(sc.target, max_speed=vt)
    old = sc.target.motion
    if spec.behaviour == 'random':
        if isinstance(old, RandomMotion):
            motion = replace(old, speed=min(old.speed if old.speed is not None else vt, vt))
        else:
            motion = RandomMotion(seed=int(spec.seed), speed=vt, turn_period=2.0,
                                  max_turn=math.pi / 2)
    elif spec.behaviour == 'evasive':
        speed = old.speed if isinstance(old, EvasiveMotion) and old.speed is not None else vt
        motion = EvasiveMotion(speed=min(speed, vt))
    elif spec.behaviour == 'waypoints':
        if isinstance(old, WaypointMotion):
            motion = replace(old, speed=min(old.speed, vt), loop=True)
        else:
            pts = mapgen.random_map_route(replace(sc, target=target), spec.seed)
            motion = WaypointMotion(speed=0.8 * vt, points=tuple(pts), loop=True)
            target = replace(target, start=pts[0])
    elif spec.behaviour == 'goals':
        if isinstance(old, GoalsMotion):
            motion = replace(old, speed=min(old.speed if old.speed is not None else vt, vt))
        else:  # the map's own destinations, seeded by the map (not the trial)
            dest = sc.destinations or tuple(mapgen.random_destinations(
                sc, zlib.crc32(sc.name.encode()), 5))
            motion = GoalsMotion(destinations=tuple(dest), speed=vt)
    else:
        raise ValueError(f'unknown behaviour {spec.behaviour!r} (known: {BEHAVIOURS})')
    return replace(sc, target=replace(target, motion=motion))


def target_speed_bound(scenario: Scenario, speed_mps: Optional[float] = None,
                       ratio: Optional[float] = None) -> float:
    """
    Return the target's speed bound (m/s).

    ``ratio`` x the observer's max speed if given, else ``speed_mps``, else the
    observer's max speed.
    """
    if ratio is not None:
        return float(ratio) * float(scenario.observer.max_speed)
    return float(scenario.observer.max_speed if speed_mps is None else speed_mps)


def scenario_behaviour(scenario: Scenario) -> str:
    """Return the behaviour that keeps the scenario file's own target motion."""
    motion = scenario.target.motion
    if isinstance(motion, WaypointMotion):
        return 'waypoints'
    if isinstance(motion, EvasiveMotion):
        return 'evasive'
    if isinstance(motion, RandomMotion):
        return 'random'
    if isinstance(motion, GoalsMotion):
        return 'goals'
    raise ValueError(f'{scenario.name}: target motion {motion.type!r} has no behaviour')


def run_trial(spec: TrialSpec, clock: Optional[Callable[[], float]] = None) -> TrialResult:
    """Run one trial in process and return its metrics (deterministic but decision times)."""
    if spec.perception == 'camera':
        return _run_camera(spec, clock)
    if spec.perception == 'ideal':
        return _run_ideal(spec, clock)
    raise ValueError(f'unknown perception mode {spec.perception!r} (known: '
                     f'{", ".join(PERCEPTION_MODES)})')


def _result(spec: TrialSpec, sc: Scenario, t_s, visible, distance_m, times) -> TrialResult:
    visible = np.asarray(visible, dtype=bool)
    lost = np.flatnonzero(~visible)
    first_loss = float(t_s[lost[0]]) if len(lost) else float(spec.duration_s)
    return TrialResult(spec.strategy, spec.behaviour, spec.scenario_label or sc.name,
                       spec.seed, float(np.mean(visible)), first_loss,
                       float(np.mean(distance_m)), tuple(times), spec.perception,
                       len(sc.team))


def visible_pairs(scenario: Scenario, observer_xy, target_xy) -> np.ndarray:
    """Return, per (observer, target) pair of (N, 2) arrays, whether the target is visible."""
    sensor = scenario.sensor
    return geo.segments_visible(scenario, np.asarray(observer_xy, dtype=float),
                                np.asarray(target_xy, dtype=float), sensor.min_range,
                                sensor.max_range)


def team_visible(scenario: Scenario, observer_xy, target_xy) -> np.ndarray:
    """
    Return, per sample, whether at least one observer sees the target.

    ``observer_xy`` is (T, 2) for one observer or (T, K, 2) for a team of K.
    """
    o = np.asarray(observer_xy, dtype=float)
    t = np.asarray(target_xy, dtype=float)
    if o.ndim == 2:
        return visible_pairs(scenario, o, t)
    k = o.shape[1]
    seen = visible_pairs(scenario, o.reshape(-1, 2), np.repeat(t, k, axis=0))
    return seen.reshape(-1, k).any(axis=1)


def trial_strategy(spec: TrialSpec) -> Strategy:
    """
    Return the strategy as ``run_trial`` builds it for ``spec``, warmed up.

    ``camera`` takes planner_node's strategy parameters first (as the nodes do),
    ``ideal`` the strategy's own defaults; ``spec.strategy_params`` go on top.
    """
    sc = trial_scenario(spec)
    if spec.perception == 'camera':
        from tracker_planner.loop.system import system_strategy
        return system_strategy(sc, spec.strategy, dict(spec.strategy_params))
    strategy = make_scenario_strategy(spec.strategy, sc, **dict(spec.strategy_params))
    # Warm-up (JIT, caches, geodesic grids) outside the timed decisions.
    warm_up(strategy, sc)
    return strategy


def camera_result(spec: TrialSpec, record) -> TrialResult:
    """Return the metrics of a camera-mode run's ``LoopRecord``."""
    sc = trial_scenario(spec)
    visible = team_visible(sc, record.observer_xy, record.target_xy)
    return _result(spec, sc, record.t_s, visible, record.distance_m, record.decision_times_s)


def _run_camera(spec: TrialSpec, clock) -> TrialResult:
    from tracker_planner.loop.system import LoopSystem
    system = LoopSystem(trial_scenario(spec), trial_strategy(spec), spec.seed,
                        strategy_name=spec.strategy, clock=clock)
    return camera_result(spec, system.run(spec.duration_s))


class IdealLoop:
    """
    The ``ideal`` mode's loop of one trial (see the module docstring).

    ``steps()`` runs it as a generator of the planner's decision requests (send each
    one's ``PlanOutcome`` back); ``strategy`` None is for a loop answered from outside.
    """

    def __init__(self, spec: TrialSpec, strategy: Optional[Strategy],
                 clock: Optional[Callable[[], float]] = None) -> None:
        from sim_world.behaviours import make_behaviour
        from sim_world.world import World, WorldConfig
        self.spec = spec
        self.scenario = sc = trial_scenario(spec)
        self.world = World(sc, WorldConfig(substep_s=spec.substep_s), seed=spec.seed)
        self.behaviour = make_behaviour(sc, seed=spec.seed)
        stage = float(sc.stage_period)
        self.members = self.world.observers
        self.planning = PlanningStep(strategy, PlanningConfig(stage, stage), spec.strategy,
                                     clock, team_size=len(self.members))
        self.dt = spec.control_period_s
        #: One controller per member (its own radius and speed).
        self.drivings = [DrivingStep(DrivingConfig(ControlConfig.for_scenario(m), self.dt), m)
                         for m in (sc.member(i) for i in range(len(self.members)))]
        self.driving = self.drivings[0]
        self.rng = np.random.default_rng([spec.seed, 99])
        self.n_steps = int(round(spec.duration_s / self.dt))
        #: Per control period: the ground truth's visibility (by any member), the
        #: nearest member's distance, the observers' positions (the first's for one).
        self.seen: list[bool] = []
        self.seen_by: list[tuple[bool, ...]] = []
        self.observer_xy: list = []
        self.target_xy: list = []
        self.distance_m: list[float] = []
        self.decision_times_s: list[float] = []

    def steps(self) -> Loop:
        """Run the trial, yielding each decision request; return its ``TrialResult``."""
        spec, sc, world, planning = self.spec, self.scenario, self.world, self.planning
        dt, noise, rng = self.dt, spec.noise, self.rng
        members = self.members
        t0 = world.state('target')
        planning.on_estimate(TargetBelief(t0.position, (0.0, 0.0), np.eye(2) * 0.01,
                                          np.eye(2) * 0.01, 0.0))
        last_meas: Optional[tuple[float, np.ndarray]] = None
        vel = np.zeros(2)
        for _ in range(self.n_steps):
            t = world.time_s
            obs = [world.state(n) for n in members]
            g = world.state('target')
            oxy = np.array([o.position for o in obs])
            vis = visible_pairs(sc, oxy, np.broadcast_to(g.position, oxy.shape))
            self.seen.append(bool(vis.any()))
            self.seen_by.append(tuple(bool(v) for v in vis))
            dist = np.hypot(*(oxy - np.array(g.position)).T)
            self.distance_m.append(float(dist.min()))
            self.observer_xy.append(obs[0].position if len(obs) == 1
                                    else tuple(o.position for o in obs))
            self.target_xy.append(g.position)
            # Each member's camera detects (or misses) on its own; the fused estimate
            # averages the detections made.
            detected_by = vis.copy()
            detected_by[vis] = rng.random(int(vis.sum())) >= noise.miss_prob
            detected = bool(detected_by.any())
            if detected:
                k = int(detected_by.sum())
                z = np.array(g.position) + noise.sigma_m / math.sqrt(k) * rng.standard_normal(2)
                if last_meas is not None and t - last_meas[0] > 1e-9:
                    raw = (z - last_meas[1]) / (t - last_meas[0])
                    vel = 0.6 * vel + 0.4 * raw if t - last_meas[0] < 0.5 else np.zeros(2)
                last_meas = (t, z)
                s2 = noise.sigma_m ** 2 / k + 1e-4
                planning.on_estimate(TargetBelief(tuple(z), tuple(vel), np.eye(2) * s2,
                                                  np.eye(2) * 0.01, t, True))
            poses = [ObserverState(o.position, o.steer_rad, o.speed_mps, t) for o in obs]
            for i, pose in enumerate(poses):
                planning.on_pose(pose, i)
            outcome = None
            if planning.detected_due(detected, t):
                outcome = planning.request(t)
                if isinstance(outcome, PlanRequest):
                    outcome = yield outcome
            if outcome is not None and outcome.decision is not None:
                self.decision_times_s.append(outcome.elapsed_s)
                goals = [d.goal for d in outcome.decisions] or [outcome.decision.goal]
                for driving, goal in zip(self.drivings, goals):
                    driving.on_goal(goal, t)
            nearest = obs[int(np.argmin(dist))]
            world.command('target', *self.behaviour.command(t, g, nearest))
            for name, o, pose, driving in zip(members, obs, poses, self.drivings):
                driving.on_pose(pose, t)
                driving.on_odometry(o.speed_mps, o.steer_rate_radps)
                cmd = driving.tick(t)
                world.command(name, cmd.speed_mps, cmd.steer_rate_radps,
                              cmd.turret_rate_radps or 0.0)
            world.step(dt)
        return _result(spec, sc, np.arange(self.n_steps) * dt, self.seen, self.distance_m,
                       self.decision_times_s)


def _run_ideal(spec: TrialSpec, clock) -> TrialResult:
    strategy = trial_strategy(spec)
    loop = IdealLoop(spec, strategy, clock)
    return run_loop(loop.steps(), loop.planning)


def mean_ci95(values) -> tuple[float, float, float]:
    """Return (mean, low, high): the mean with a Student-t 95% confidence interval."""
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if len(x) < 2:
        return m, m, m
    from scipy.stats import t as student
    half = float(student.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return m, m - half, m + half


@dataclass(frozen=True)
class Summary:
    """Aggregated metrics of one strategy x behaviour over trials."""

    strategy: str
    behaviour: str
    n: int
    visible_mean: float
    visible_lo: float
    visible_hi: float
    first_loss_s: float
    distance_m: float
    decision_p50_ms: float
    decision_p99_ms: float


def summarise(results) -> list[Summary]:
    """Group results by (strategy and team size, behaviour) in first-seen order; aggregate."""
    groups: dict[tuple[str, str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault((r.label, r.behaviour), []).append(r)
    out = []
    for (strat, beh), rs in groups.items():
        m, lo, hi = mean_ci95([r.visible_fraction for r in rs])
        times = np.concatenate([np.asarray(r.decision_times_s, float) for r in rs]) * 1e3
        p50 = float(np.percentile(times, 50)) if len(times) else math.nan
        p99 = float(np.percentile(times, 99)) if len(times) else math.nan
        out.append(Summary(strat, beh, len(rs), m, lo, hi,
                           float(np.mean([r.first_loss_s for r in rs])),
                           float(np.mean([r.mean_distance_m for r in rs])), p50, p99))
    return out
