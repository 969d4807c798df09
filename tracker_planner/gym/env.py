"""
``TrackerPlannerEnv``: the project's closed loop as a Gymnasium environment.

One episode is one trial of ``evaluate`` (a ``TrialSpec``: scenario, behaviour, seed,
duration, perception mode, team size), run by the same loop: ``LoopSystem`` (``camera``: the
nodes' perception, planning and control on their schedule) or ``IdealLoop``
(``ideal``: ground-truth perception). The agent takes the planner's place: each step
answers one decision request of the loop's planning step (the same requests a
strategy answers, on the same schedule and with the same lost-target handling), and
the loop runs on to the next request.

- Team size ``observers=K`` (``evaluate --observers K``: the scenario's team cut to K
  or extended with observers at free starts seeded by the trial; default: the
  scenario's own team, 1 for a single observer). For K = 1 the spaces are those
  below; for a team every per-observer entry gets a leading member axis (the team's
  order, ``Scenario.team``): ``observer`` (K, 4), ``scan`` (K, W), the action (K, 2),
  one goal or velocity per member (each capped at that member's speed), and
  ``info['member_motion_m']`` (K,); the target belief (fused from every camera,
  ``target_visible`` when any member sees it) comes once. Each member's scan is its
  own camera's, with its mates as occluders. One array for the team suits the usual
  multi-robot learners (a shared policy over the member axis, or a centralised one
  on the flattened array) and passes ``check_env`` as it is. ``None`` makes no
  decision for the whole team.
- Observation (``spaces.Dict``, float64, map frame, REP 103 units): ``observer``
  (x_m, y_m, yaw_rad, speed_mps: the pose the planner has), ``target`` (x_m, y_m,
  vx_mps, vy_mps: the belief a strategy plans from; lost: the last one seen),
  ``target_cov`` (its 2x2 position and velocity covariances), ``target_stamp_s``,
  ``target_visible`` (1 while the planner sees the target), ``time_s`` (the
  decision's time) and ``scan`` (the latest range scan, LaserScan order, m; +inf: no
  return; ``ideal``: a noise-free scan from the true pose).
- Action: ``action_type='goal'``: the goal (x_m, y_m) the controller drives to, as a
  strategy's decision; ``'velocity'``: (vx_mps, vy_mps), held for one stage, i.e. the
  goal ``position + v * stage_period`` (the strategies' action model, speed capped at
  the observer's). ``None`` (outside the action space) makes no decision this period,
  as a strategy that fails on an input: the controller keeps the last goal (until it
  goes stale) and the planner asks again at the next image or stage.
- Reward: the fraction of the step's ground-truth visibility samples (those the trial
  metric counts) with the target visible (by at least one member, as ``evaluate``
  counts a team), minus ``motion_cost`` per metre the observers drove in the step
  (summed over the members).
- ``terminated`` is never True (nothing ends a tracking trial early); ``truncated``
  is True once the trial's duration has run. The last step's ``info['result']`` is
  the ``TrialResult``, the same metrics ``evaluate`` reports for that trial.

Strategies as policies (``strategy_policy(name)``): a team strategy (``team_cover``,
``team_chase``, ...) decides for the whole team; a single-observer strategy's name
runs one copy of it on each member (as ``make_team_strategy`` builds it).
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
from typing import Any, Optional, Union

import gymnasium
from gymnasium import spaces
import numpy as np
from tracker_planner.actions import Action
from tracker_planner.errors import InputError
from tracker_planner.evaluation import (BEHAVIOURS, camera_result, IdealLoop,
                                        PERCEPTION_MODES, PerceptionNoise, scenario_behaviour,
                                        team_visible, trial_scenario, trial_strategy,
                                        TrialSpec)
from tracker_planner.loop.planning import PlanOutcome, PlanRequest, STRATEGY_ERRORS
from tracker_planner.scenario import load_scenario, Scenario
from tracker_planner.strategies import Decision, ObserverState, TargetBelief

ACTION_TYPES = ('goal', 'velocity')
#: The strategy name of the trials the agent plans.
AGENT = 'agent'
#: The largest team (as ``evaluate``'s suites).
MAX_OBSERVERS = 16


def _load_scenario(entry: Union[str, Scenario]) -> tuple[str, Scenario]:
    if isinstance(entry, Scenario):
        return entry.name, entry
    from tracker_planner.commands.evaluate import _resolve  # evaluate's scenario lookup
    sc = load_scenario(_resolve(str(entry), Path.cwd()))
    return sc.name, sc


class TrackerPlannerEnv(gymnasium.Env):
    """
    The closed tracking loop with the agent as its planner (see the module docstring).

    Parameters: ``scenario`` (a name under config/scenarios/, a path or a
    ``Scenario``) or ``suite`` (a suite YAML: each episode draws one of its scenarios
    and, unless ``behaviour`` is given, one of its behaviours); ``perception``
    (``camera`` or ``ideal``); ``behaviour`` (``random``, ``evasive``, ``waypoints``;
    None: the scenario file's own motion); ``observers`` (team size K; None: the
    suite's ``observers``, else the scenario's team, which a suite's scenarios must
    then share);
    ``duration_s`` (None: the suite's, else 40 s as ``evaluate``); ``target_speed_mps``
    (None: the suite's, else the observer's max speed) or ``target_speed_ratio`` (times
    the observer's max speed, as ``evaluate --target-speed-ratio``); ``noise``
    (``ideal`` only); ``action_type``; ``motion_cost`` (reward per metre driven, by
    any member, >= 0).

    ``reset(seed=s)`` runs the trial of seed ``s`` (the trial ``evaluate`` runs with
    seed ``s``); without a seed, the trial seed is drawn from ``np_random``.
    ``reset(options={'scenario': label or index, 'behaviour': name})`` picks them.
    """

    metadata = {'render_modes': []}

    def __init__(self, scenario: Union[str, Scenario, None] = None,
                 suite: Optional[str] = None, perception: str = 'camera',
                 behaviour: Optional[str] = None, observers: Optional[int] = None,
                 duration_s: Optional[float] = None,
                 target_speed_mps: Optional[float] = None,
                 target_speed_ratio: Optional[float] = None,
                 noise: PerceptionNoise = PerceptionNoise(),
                 action_type: str = 'goal', motion_cost: float = 0.0,
                 render_mode: Optional[str] = None) -> None:
        if observers is not None and (isinstance(observers, bool) or
                                      not isinstance(observers, (int, np.integer)) or
                                      not 1 <= observers <= MAX_OBSERVERS):
            raise InputError(f'TrackerPlanner-v0: observers: must be an int in '
                             f'[1, {MAX_OBSERVERS}] or None, got {observers!r}')
        if perception not in PERCEPTION_MODES:
            raise InputError(f'TrackerPlanner-v0: perception: unknown mode {perception!r} '
                             f'(known: {", ".join(PERCEPTION_MODES)})')
        if action_type not in ACTION_TYPES:
            raise InputError(f'TrackerPlanner-v0: action_type: unknown {action_type!r} '
                             f'(known: {", ".join(ACTION_TYPES)})')
        if behaviour is not None and behaviour not in BEHAVIOURS:
            raise InputError(f'TrackerPlanner-v0: behaviour: unknown {behaviour!r} '
                             f'(known: {", ".join(BEHAVIOURS)})')
        if target_speed_ratio is not None and not (
                isinstance(target_speed_ratio, (int, float)) and 0 < target_speed_ratio <= 100):
            raise InputError(f'TrackerPlanner-v0: target_speed_ratio: must be in (0, 100], '
                             f'got {target_speed_ratio!r}')
        if not (isinstance(motion_cost, (int, float)) and motion_cost >= 0):
            raise InputError(f'TrackerPlanner-v0: motion_cost: must be >= 0, '
                             f'got {motion_cost!r}')
        if perception == 'camera' and noise != PerceptionNoise():
            raise InputError('TrackerPlanner-v0: noise applies to perception ideal only '
                             "(camera perception has the simulator's noise)")
        if render_mode is not None:
            raise InputError(f'TrackerPlanner-v0: render_mode {render_mode!r}: no render '
                             'modes are offered')
        self.render_mode = None
        control_period_s, speed_ratio, trial_observers = 0.1, target_speed_ratio, 0
        if suite is not None:
            if scenario is not None:
                raise InputError('TrackerPlanner-v0: give scenario or suite, not both')
            from tracker_planner.commands.evaluate import load_suite
            loaded = load_suite(str(suite))
            self.scenarios = list(loaded['scenarios'])
            self.behaviours = [behaviour] if behaviour else list(loaded['behaviours'])
            duration_s = loaded['duration_s'] if duration_s is None else duration_s
            control_period_s = loaded['control_period_s']
            if target_speed_mps is None and target_speed_ratio is None:
                target_speed_mps = loaded['target_speed_mps']
                speed_ratio = loaded['target_speed_ratio']
            trial_observers = loaded['observers']['default']
            if perception == 'ideal' and noise == PerceptionNoise():
                noise = loaded['noise']
        else:
            label, sc = _load_scenario('default' if scenario is None else scenario)
            self.scenarios = [(label, sc)]
            self.behaviours = [behaviour or scenario_behaviour(sc)]
        duration_s = 40.0 if duration_s is None else float(duration_s)
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise InputError(f'TrackerPlanner-v0: duration_s: must be > 0, got {duration_s!r}')
        if observers is not None:
            trial_observers = int(observers)
        #: The team size (the spaces' member axis when > 1).
        self.n_observers = trial_observers or self._team_size()
        self.perception = perception
        self.action_type = action_type
        self.motion_cost = float(motion_cost)
        self.base_spec = TrialSpec(AGENT, self.behaviours[0], self.scenarios[0][1], 0,
                                   duration_s=duration_s, control_period_s=control_period_s,
                                   target_speed_mps=target_speed_mps, noise=noise,
                                   perception=perception, target_speed_ratio=speed_ratio,
                                   observers=trial_observers)
        self.n_rays = self._scan_width()
        self.observation_space = self._observation_space()
        self.action_space = self._action_space()
        #: The current episode's trial, its loop and where the step's samples start.
        self.trial: Optional[TrialSpec] = None
        self.episode = 0
        self._loop = None
        self._runner = None
        self._request: Optional[PlanRequest] = None
        self._sample0 = 0
        self._cameras: list = []

    @property
    def team(self) -> bool:
        """Return True for more than one observer: the spaces then have a member axis."""
        return self.n_observers > 1

    def _team_size(self) -> int:
        """Return the scenarios' team size (InputError when the suite's differ)."""
        sizes = {label: len(sc.team) for label, sc in self.scenarios}
        if len(set(sizes.values())) > 1:
            raise InputError('TrackerPlanner-v0: the scenarios have teams of different '
                             f'sizes ({", ".join(f"{k}: {v}" for k, v in sizes.items())}); '
                             'give observers=K')
        return next(iter(sizes.values()))

    def _member_speeds(self, sc: Scenario) -> list[float]:
        """Return each member's max speed in the trials' team (as ``with_observers``)."""
        team = list(sc.team)[:self.n_observers]
        team += [team[-1]] * (self.n_observers - len(team))
        return [float(m.max_speed) for m in team]

    # ----------------------------------------------------------------- spaces
    def _scan_width(self) -> int:
        from tracker_planner.loop.settings import LoopSettings
        return int(LoopSettings.from_config().sim['image_width'])

    def _observation_space(self) -> spaces.Dict:
        # The clock ends at the duration (a summed time step may pass it by rounding).
        inf, end = np.inf, self.base_spec.duration_s + 1.0

        def box(shape, low=-inf, high=inf):
            return spaces.Box(low, high, shape, dtype=np.float64)
        # Estimates (the localizer's pose, the tracker's belief) are not bounded by the map.
        team = (self.n_observers,) if self.team else ()
        return spaces.Dict({
            'observer': box(team + (4,)), 'target': box((4,)), 'target_cov': box((2, 2, 2)),
            'target_stamp_s': box((1,), 0.0, end), 'target_visible': spaces.Discrete(2),
            'time_s': box((1,), 0.0, end), 'scan': box(team + (self.n_rays,), 0.0)})

    def _action_space(self) -> spaces.Box:
        if self.action_type == 'goal':
            high = np.array([max(sc.workspace.width for _, sc in self.scenarios),
                             max(sc.workspace.height for _, sc in self.scenarios)])
        elif not self.team:
            vmax = max(sc.observer.max_speed for _, sc in self.scenarios)
            return spaces.Box(-vmax, vmax, (2,), dtype=np.float64)
        else:  # each member's own speed bound, on both axes
            vmax = np.max([self._member_speeds(sc) for _, sc in self.scenarios], axis=0)
            high = np.repeat(vmax[:, None], 2, axis=1)
        if self.team:
            high = np.broadcast_to(high, (self.n_observers, 2))
        high = np.array(high, dtype=float)
        low = np.zeros_like(high) if self.action_type == 'goal' else -high
        return spaces.Box(low, high, dtype=np.float64)

    # ----------------------------------------------------------------- episodes
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[dict, dict]:
        """Start the trial of ``seed`` (see the class docstring); return (obs, info)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {'scenario', 'behaviour'}
        if unknown:
            raise InputError(f'TrackerPlanner-v0: reset options: unknown {sorted(unknown)} '
                             '(known: scenario, behaviour)')
        label, sc = self._pick_scenario(options.get('scenario'))
        behaviour = options.get('behaviour')
        if behaviour is None:
            behaviour = self.behaviours[0] if len(self.behaviours) == 1 else \
                self.behaviours[int(self.np_random.integers(len(self.behaviours)))]
        elif behaviour not in BEHAVIOURS:
            raise InputError(f'TrackerPlanner-v0: reset options: behaviour: unknown '
                             f'{behaviour!r} (known: {", ".join(BEHAVIOURS)})')
        trial_seed = int(seed) if seed is not None else \
            int(self.np_random.integers(0, 2 ** 31 - 1))
        self.trial = replace(self.base_spec, behaviour=behaviour, scenario=sc,
                             seed=trial_seed, scenario_label=label)
        self.episode += 1
        self._cameras = []
        if self.perception == 'camera':
            from tracker_planner.loop.system import LoopSystem
            self._loop = LoopSystem(trial_scenario(self.trial), None, trial_seed,
                                    strategy_name=AGENT)
            self._runner = self._loop.steps(self.trial.duration_s)
        else:
            from sim_world.camera import Camera, CameraConfig
            self._loop = IdealLoop(self.trial, None)
            self._runner = self._loop.steps()
            team = self._loop.scenario.team
            config = CameraConfig(width=self.n_rays, pixel_noise_std=0.0)
            # Each member's own sensor; the other members occlude (as the world's cameras).
            self._cameras = [Camera(self._loop.scenario.member(i), config, other_radii=tuple(
                m.radius for j, m in enumerate(team) if j != i)) for i in range(len(team))]
        self._sample0 = 0
        obs, _, _, info = self._advance(None)  # a trial too short to decide: no request
        return obs, info

    def _pick_scenario(self, choice) -> tuple[str, Scenario]:
        if choice is None:
            if len(self.scenarios) == 1:
                return self.scenarios[0]
            return self.scenarios[int(self.np_random.integers(len(self.scenarios)))]
        if isinstance(choice, (int, np.integer)) and not isinstance(choice, bool):
            if not 0 <= choice < len(self.scenarios):
                raise InputError(f'TrackerPlanner-v0: reset options: scenario: index '
                                 f'{choice} out of range [0, {len(self.scenarios)})')
            return self.scenarios[int(choice)]
        for label, sc in self.scenarios:
            if label == choice:
                return label, sc
        raise InputError(f'TrackerPlanner-v0: reset options: scenario: unknown {choice!r} '
                         f'(known: {", ".join(lb for lb, _ in self.scenarios)})')

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        """Answer the pending decision with ``action`` and run to the next one."""
        if self._request is None:
            raise RuntimeError('TrackerPlanner-v0: step() before reset() or after the '
                               'episode ended (truncated): call reset()')
        if action is None:
            outcome = PlanOutcome(self._request.t_s, problem=f'planner: {AGENT} made no '
                                  'decision; no goal this period')
        else:
            decisions = self._decisions(np.asarray(action, dtype=float), self._request)
            outcome = self.planning.complete(self._request, decisions[0],
                                             decisions=decisions if self.team else ())
        obs, reward, done, info = self._advance(outcome)
        return obs, reward, False, done, info

    @property
    def planning(self):
        """Return the episode loop's planning step (the agent answers its requests)."""
        return self._loop.planning

    def _advance(self, outcome) -> tuple[dict, float, bool, dict]:
        """Send ``outcome`` to the loop, run it to its next request; (obs, reward, done, info)."""
        result = None
        try:
            self._request = self._runner.send(outcome)
        except StopIteration as stop:
            self._request = None
            result = stop.value
        visible, motion_by, t_s = self._samples()
        motion_m = float(np.sum(motion_by))
        reward = (float(np.mean(visible)) if len(visible) else 0.0) - \
            self.motion_cost * motion_m
        info = {'time_s': t_s, 'visible': float(np.mean(visible)) if len(visible) else 0.0,
                'samples': len(visible), 'motion_m': motion_m}
        if self.team:
            info['member_motion_m'] = motion_by
        if result is not None:
            if self.perception == 'camera':
                result = camera_result(self.trial, result)
            info['result'] = result
        return self._observation(), reward, result is not None, info

    def _samples(self) -> tuple[np.ndarray, np.ndarray, float]:
        """
        Return the step's ground-truth visibility, the metres driven and the loop time.

        Visible: by any member; driven: per member (K,), for one observer (1,).
        """
        k0 = self._sample0
        if self.perception == 'camera':
            rec = self._loop.record
            k1 = len(rec.t_s)
            obs_xy = np.asarray(rec.observer_xy[max(k0 - 1, 0):k1], dtype=float)
            visible = team_visible(self._loop.scenario, rec.observer_xy[k0:k1],
                                   rec.target_xy[k0:k1]) if k1 > k0 else np.zeros(0, bool)
            t_s = self._loop.now_s
        else:
            loop = self._loop
            k1 = len(loop.seen)
            obs_xy = np.asarray(loop.observer_xy[max(k0 - 1, 0):k1], dtype=float)
            visible = np.asarray(loop.seen[k0:k1], dtype=bool)
            t_s = loop.world.time_s
        self._sample0 = k1
        obs_xy = obs_xy.reshape(len(obs_xy), -1, 2)  # (samples, members, 2)
        step = np.diff(obs_xy, axis=0)
        motion = np.sum(np.hypot(step[..., 0], step[..., 1]), axis=0) if len(obs_xy) > 1 \
            else np.zeros(self.n_observers)
        return visible, motion, float(t_s)

    # ----------------------------------------------------------------- obs / action
    def _observation(self) -> dict:
        req = self._request
        if req is None:  # the end: what the planner has now
            p = self.planning
            t = float(self._samples_time())
            poses = [p.observer] + p.team_poses[1:]
            if None in poses or p.belief is None:
                rest = (ObserverState((0.0, 0.0)),) * self.n_observers
                req = PlanRequest(t, rest[0], TargetBelief((0.0, 0.0), visible=False),
                                  rest if self.team else ())
            else:
                req = PlanRequest(t, p.observer, p.planning_belief(t),
                                  tuple(poses) if self.team else ())
        return observation(req, self._scan())

    def _samples_time(self) -> float:
        return self._loop.now_s if self.perception == 'camera' else self._loop.world.time_s

    def _scan(self) -> np.ndarray:
        """Return the latest scan, (W,) for one observer or (K, W) for a team."""
        if self.perception == 'camera':
            scans = [np.full(self.n_rays, np.inf) if scan is None else np.array(scan, float)
                     for scan in self._loop.scans]
        else:
            w = self._loop.world
            target = w.state('target')
            xy = np.array([w.state(n).position for n in self._loop.members])
            scans = [cam.render(w.state(n), target, others_xy=np.delete(xy, i, axis=0)
                                if self.team else None).scan_ranges().astype(float)
                     for i, (n, cam) in enumerate(zip(self._loop.members, self._cameras))]
        return np.stack(scans) if self.team else scans[0]

    def _decisions(self, action: np.ndarray, request: PlanRequest) -> list[Decision]:
        """Return each member's decision the action stands for (clipped to the space)."""
        shape = self.action_space.shape
        if action.shape != shape or not np.all(np.isfinite(action)):
            raise ValueError(f'TrackerPlanner-v0: action must be finite numbers of shape '
                             f'{shape}, got {action!r}')
        if not self.team:
            return [self._decision(action, request.observer, self._loop.scenario)]
        sc = self._loop.scenario
        return [self._decision(a, o, sc.member(i))
                for i, (a, o) in enumerate(zip(action, request.team))]

    def _decision(self, action: np.ndarray, observer: ObserverState,
                  sc: Scenario) -> Decision:
        """Return one member's decision (``sc``: its view of the scenario)."""
        start = observer.position
        stage = float(sc.stage_period)
        if self.action_type == 'goal':
            ws = sc.workspace
            goal = (float(np.clip(action[0], 0.0, ws.width)),
                    float(np.clip(action[1], 0.0, ws.height)))
            dx, dy = goal[0] - start[0], goal[1] - start[1]
            heading, speed = math.atan2(dy, dx), math.hypot(dx, dy) / stage
        else:
            vx, vy = float(action[0]), float(action[1])
            speed = min(math.hypot(vx, vy), float(sc.observer.max_speed))
            heading = math.atan2(vy, vx)
            goal = (start[0] + speed * stage * math.cos(heading),
                    start[1] + speed * stage * math.sin(heading))
        act = Action(heading, speed, stage, start, goal)
        return Decision(goal, (start, goal), math.nan, AGENT, act, 1, AGENT)

    def strategy_policy(self, name: str, **params: Any) -> 'StrategyPolicy':
        """Return a policy that acts as the registered strategy ``name`` would."""
        return StrategyPolicy(self, name, **params)


def observation(request: PlanRequest, scan: np.ndarray) -> dict:
    """
    Return the observation of a decision request (see the module docstring).

    A team's request (``request.team``) gives one pose row per member, ``scan`` (K, W).
    """
    b = request.belief
    poses = [[o.position[0], o.position[1], o.yaw_rad, o.speed_mps]
             for o in (request.team or (request.observer,))]
    return {
        'observer': np.array(poses if request.team else poses[0], dtype=float),
        'target': np.array([b.position[0], b.position[1], b.velocity[0], b.velocity[1]]),
        'target_cov': np.stack([b.position_cov, b.velocity_cov]).astype(float),
        'target_stamp_s': np.array([b.stamp_s]),
        'target_visible': int(bool(b.visible)),
        'time_s': np.array([float(request.t_s)]),
        'scan': np.maximum(np.asarray(scan, dtype=float), 0.0),  # noise may dip below 0
    }


def decision_inputs(obs: dict) -> tuple[Any, TargetBelief, float]:
    """
    Return (observer, belief, time_s): what a strategy decides from, read from ``obs``.

    For a team's observation (``observer`` of shape (K, 4)) ``observer`` is a tuple of
    K ``ObserverState``, the ``decide_team`` input.
    """
    o, b = np.asarray(obs['observer'], float), np.asarray(obs['target'], float)
    t = float(np.asarray(obs['time_s'], float)[0])
    cov = np.asarray(obs['target_cov'], float)
    states = tuple(ObserverState((float(r[0]), float(r[1])), float(r[2]), float(r[3]), t)
                   for r in o.reshape(-1, 4))
    observer = states if o.ndim == 2 else states[0]
    belief = TargetBelief((float(b[0]), float(b[1])), (float(b[2]), float(b[3])), cov[0],
                          cov[1], float(np.asarray(obs['target_stamp_s'], float)[0]),
                          bool(int(obs['target_visible'])))
    return observer, belief, t


class StrategyPolicy:
    """
    A registered strategy as a policy on a ``TrackerPlannerEnv``: ``action = policy(obs)``.

    The strategy is built as ``evaluate`` builds it for the episode's trial (the same
    parameters, warmed up), again for each episode; it decides from the observation
    (``decision_inputs``) and its decision becomes the action (``goal``: its goal;
    ``velocity``: its heading and speed, the same goal up to rounding). For a team it
    is the team strategy ``evaluate`` runs (``make_team_strategy``: a team strategy,
    or the named single strategy on each member), and its ``decide_team`` gives one
    row of the action per member. A strategy that
    fails on an input (as the planner's ``STRATEGY_ERRORS``) gives None: no decision
    this period, as in ``evaluate``. So with ``action_type='goal'`` an episode is the
    trial ``evaluate`` runs with the strategy, bit for bit.
    """

    def __init__(self, env: gymnasium.Env, name: str, **params: Any) -> None:
        self.env = env.unwrapped
        self.name = name
        self.params = tuple(sorted(params.items()))
        self.strategy = None
        self._episode = None

    def __call__(self, obs: dict) -> Optional[np.ndarray]:
        """Return the strategy's action for ``obs`` (the env's current episode)."""
        env = self.env
        if env.trial is None:
            raise RuntimeError('StrategyPolicy: reset the environment first')
        if self._episode != env.episode:
            self.strategy = trial_strategy(replace(env.trial, strategy=self.name,
                                                   strategy_params=self.params))
            self._episode = env.episode
        observer, belief, t = decision_inputs(obs)
        try:
            if env.team:
                decisions = self.strategy.decide_team(observer, belief, t).decisions
            else:
                decisions = (self.strategy.decide(observer, belief, t),)
        except STRATEGY_ERRORS:
            return None
        if env.action_type == 'goal':
            rows = [d.goal for d in decisions]
        else:
            rows = [d.action.speed_mps * np.array([math.cos(d.action.heading_rad),
                                                   math.sin(d.action.heading_rad)])
                    for d in decisions]
        rows = np.array(rows, dtype=float)
        return rows if env.team else rows[0]
