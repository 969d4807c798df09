"""
In-process strategy trials on the simulator's World (no DDS), and their statistics.

One trial: a :class:`sim_world.world.World` built from a scenario whose target
motion is replaced by the behaviour under test (``random`` / ``evasive`` /
``waypoints``), the target speed bound set per the suite, the observer driven by
``control.follow_goal`` toward the strategy's goal.  The strategy decides every
``stage_period`` from a belief built by a perception model (perfect, or Gaussian
position noise and missed detections), and only while the target is seen;
otherwise it keeps the last belief (last seen position and velocity, marked unseen).

Ground-truth visibility (the sight line meets no obstacle interior, sensor ranges
hold: ``geometry.is_visible``, the planner's and the bag metric's predicate) is
sampled every control period.  The physics substep is 25 ms (World default 10 ms)
to keep a full suite within minutes.  Decision times are measured by the caller's
``clock`` (``time.perf_counter`` in the evaluate command), so the core stays clock-free.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Callable, Optional

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner import mapgen
from tracker_planner.control import ControlConfig, DriveState, follow_goal
from tracker_planner.scenario import (EvasiveMotion, RandomMotion, Scenario, WaypointMotion)
from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief

BEHAVIOURS = ('random', 'evasive', 'waypoints')


@dataclass(frozen=True)
class PerceptionNoise:
    """Detections with N(0, sigma_m^2) position noise, missed with probability miss_prob."""

    sigma_m: float = 0.0
    miss_prob: float = 0.0


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial (picklable for multiprocessing)."""

    strategy: str
    behaviour: str
    scenario: Scenario
    seed: int
    duration_s: float = 60.0
    control_period_s: float = 0.1
    substep_s: float = 0.025
    target_speed_mps: Optional[float] = None
    perception: PerceptionNoise = PerceptionNoise()
    strategy_params: tuple = ()
    scenario_label: str = ''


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


def trial_scenario(spec: TrialSpec) -> Scenario:
    """Return the scenario with the behaviour's motion and the target speed bound applied."""
    sc = spec.scenario
    vt = sc.observer.max_speed if spec.target_speed_mps is None else spec.target_speed_mps
    target = replace(sc.target, max_speed=float(vt))
    if spec.behaviour == 'random':
        motion = RandomMotion(seed=int(spec.seed), speed=float(vt), turn_period=2.0,
                              max_turn=math.pi / 2)
    elif spec.behaviour == 'evasive':
        motion = EvasiveMotion(speed=float(vt))
    elif spec.behaviour == 'waypoints':
        old = sc.target.motion
        if isinstance(old, WaypointMotion):
            motion = replace(old, speed=min(old.speed, float(vt)), loop=True)
        else:
            pts = mapgen.random_map_route(replace(sc, target=target), spec.seed)
            motion = WaypointMotion(speed=0.8 * float(vt), points=tuple(pts), loop=True)
            target = replace(target, start=pts[0])
    else:
        raise ValueError(f'unknown behaviour {spec.behaviour!r} (known: {BEHAVIOURS})')
    return replace(sc, target=replace(target, motion=motion))


def run_trial(spec: TrialSpec, clock: Optional[Callable[[], float]] = None) -> TrialResult:
    """Run one trial and return its metrics (deterministic apart from decision times)."""
    from sim_world.behaviours import make_behaviour
    from sim_world.world import World, WorldConfig
    sc = trial_scenario(spec)
    world = World(sc, WorldConfig(substep_s=spec.substep_s), seed=spec.seed)
    behaviour = make_behaviour(sc, seed=spec.seed)
    strategy = make_strategy(spec.strategy, sc, **dict(spec.strategy_params))
    cfg = ControlConfig.for_scenario(sc)
    rng = np.random.default_rng([spec.seed, 99])
    dt = spec.control_period_s
    n_steps = int(round(spec.duration_s / dt))
    sensor = sc.sensor
    t0, o0 = world.state('target'), world.state('observer')
    belief = TargetBelief(t0.position, (0.0, 0.0), np.eye(2) * 0.01, np.eye(2) * 0.01, 0.0)
    # Warm-up (JIT, caches, geodesic grids) outside the timed decisions.
    strategy.decide(ObserverState(o0.position, o0.steer_rad, 0.0, 0.0), belief, 0.0)
    strategy.reset()
    last_meas: Optional[tuple[float, np.ndarray]] = None
    vel = np.zeros(2)
    goal, goal_t = None, -math.inf
    next_decision = 0.0
    seen, dists, times = [], [], []
    first_loss = spec.duration_s
    for k in range(n_steps):
        t = world.time_s
        o, g = world.state('observer'), world.state('target')
        dist = math.dist(o.position, g.position)
        vis = geo.is_visible(sc, o.position, g.position, sensor.min_range, sensor.max_range)
        seen.append(vis)
        dists.append(dist)
        if not vis and first_loss == spec.duration_s:
            first_loss = t
        detected = vis and rng.random() >= spec.perception.miss_prob
        if detected:
            z = np.array(g.position) + spec.perception.sigma_m * rng.standard_normal(2)
            if last_meas is not None and t - last_meas[0] > 1e-9:
                raw = (z - last_meas[1]) / (t - last_meas[0])
                vel = 0.6 * vel + 0.4 * raw if t - last_meas[0] < 0.5 else np.zeros(2)
            last_meas = (t, z)
            s2 = spec.perception.sigma_m ** 2 + 1e-4
            belief = TargetBelief(tuple(z), tuple(vel), np.eye(2) * s2, np.eye(2) * 0.01, t,
                                  True)
        elif belief.visible:
            belief = replace(belief, visible=False)
        if t >= next_decision - 1e-9:
            obs_state = ObserverState(o.position, o.steer_rad, o.speed_mps, t)
            c0 = clock() if clock else 0.0
            decision = strategy.decide(obs_state, belief, t)
            if clock:
                times.append(clock() - c0)
            goal, goal_t = decision.goal, t
            next_decision += sc.stage_period
        world.command('target', *behaviour.command(t, g, o))
        world.command('observer', *follow_goal(
            cfg, DriveState(o.x_m, o.y_m, o.steer_rad, o.speed_mps), goal, t - goal_t, dt, sc))
        world.step(dt)
    return TrialResult(spec.strategy, spec.behaviour, spec.scenario_label or sc.name,
                       spec.seed, float(np.mean(seen)), float(first_loss),
                       float(np.mean(dists)), tuple(times))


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
    """Group results by (strategy, behaviour) in first-seen order and aggregate them."""
    groups: dict[tuple[str, str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault((r.strategy, r.behaviour), []).append(r)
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
