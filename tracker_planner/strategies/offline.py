"""
``offline``: follow a ``plan_offline`` result (paper Sec. 3) when the target is predictable.

The plan's ``observer_path[i]`` is the observer's optimal position at stage i+1,
i.e. at time i * stage_period (stage 1 = time 0, as ``target_stage_positions``).
At time t the goal is the next stage's point, the path the next few stages and
the score 1 when the plan sees the target at that stage (``plan_visible``).
Pass ``plan`` (an OfflineResult or an (K+1, 2) array), or ``plan_file`` (the JSON
that ``plan_offline --json`` prints: its ``observer_path`` and ``lost_stages``; or
a JSON list of [x, y] points); otherwise the plan is computed on first use with
``resolution_m`` (needs a ``waypoints`` target).
"""

from __future__ import annotations

import json
import math
from typing import Any, Optional

import numpy as np
from tracker_planner.actions import Action
from tracker_planner.errors import InputError
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register, Strategy


def load_plan_file(path: str) -> tuple[np.ndarray, Optional[np.ndarray]]:
    """
    Return (observer_path (K+1, 2), visible (K+1,) or None) from a plan file.

    The file is ``plan_offline --json`` output (``observer_path``; ``lost_stages`` are
    1-based stage numbers, so stage i+1 is ``visible[i]``) or a JSON list of points.
    Raises InputError naming the file and the problem.
    """
    try:
        with open(path, encoding='utf-8') as f:
            data = json.load(f)
    except OSError as exc:
        raise InputError(f'{path}: cannot read plan file: {exc.strerror or exc}') from None
    except ValueError as exc:
        raise InputError(f'{path}: not JSON: {exc}') from None
    lost = None
    if isinstance(data, dict):
        if data.get('observer_path') is None:
            raise InputError(f'{path}: observer_path: missing or null (a plan_offline --json '
                             'result in optimal mode, or a list of [x, y] points)')
        lost = data.get('lost_stages')
        data = data['observer_path']
    try:
        path_xy = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f'{path}: observer_path: not a list of [x, y] points') from None
    if path_xy.ndim != 2 or path_xy.shape[1] != 2 or len(path_xy) == 0:
        raise InputError(f'{path}: observer_path: expected a non-empty list of [x, y] points, '
                         f'got shape {path_xy.shape}')
    if not np.isfinite(path_xy).all():
        raise InputError(f'{path}: observer_path: non-finite coordinates')
    visible = None
    if lost is not None:
        visible = np.ones(len(path_xy), dtype=bool)
        try:
            idx = np.asarray(lost, dtype=int) - 1
        except (TypeError, ValueError):
            raise InputError(f'{path}: lost_stages: not a list of stage numbers') from None
        visible[idx[(idx >= 0) & (idx < len(path_xy))]] = False
    return path_xy, visible


@register('offline')
class OfflinePlan(Strategy):
    """Follow the offline-optimal observer trajectory stage by stage."""

    score_name = 'plan_visible'

    @classmethod
    def extra_params(cls):
        """
        Return the parameters and defaults.

        ``plan`` (None: compute), ``plan_file`` ('': none), ``resolution_m`` (of the
        computed plan), ``path_stages`` (stages in the published path), ``start_time_s``
        (the time of stage 1).
        """
        return {'plan': None, 'plan_file': '', 'resolution_m': 0.25, 'path_stages': 5,
                'start_time_s': 0.0}

    def __init__(self, scenario, **params: Any) -> None:
        super().__init__(scenario, **params)
        self._path = None
        self._visible = None
        plan_file = str(self.param('plan_file') or '')
        if plan_file:
            if self.param('plan') is not None:
                raise InputError(f'strategy {self.name}: give plan or plan_file, not both')
            # Read at construction: a bad file is a start-up error, not a failed decision.
            self._path, self._visible = load_plan_file(plan_file)

    def _plan(self):
        if self._path is None:
            plan = self.param('plan')
            if plan is None:
                from tracker_planner.offline import OfflineConfig, plan_offline
                plan = plan_offline(self.scenario,
                                    OfflineConfig(resolution=float(self.param('resolution_m'))))
            if hasattr(plan, 'observer_path'):
                self._visible = None if plan.visible is None else np.asarray(plan.visible)
                plan = plan.observer_path
            self._path = np.asarray(plan, dtype=float).reshape(-1, 2)
        return self._path

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Return the next stage's planned point as the goal."""
        path = self._plan()
        k = len(path) - 1
        t = time_s - float(self.param('start_time_s'))
        i = int(min(max(math.floor(t / self.scenario.stage_period + 1e-9) + 1, 0), k))
        goal = path[i]
        ahead = path[i:min(k, i + int(self.param('path_stages'))) + 1]
        pts = [tuple(observer.position)] + [tuple(map(float, p)) for p in ahead]
        score = 1.0 if self._visible is None or i >= len(self._visible) \
            else float(bool(self._visible[i]))
        dx, dy = goal[0] - observer.position[0], goal[1] - observer.position[1]
        dist = math.hypot(dx, dy)
        action = Action(math.atan2(dy, dx) if dist > 0 else 0.0,
                        min(dist / self.scenario.stage_period, self.scenario.observer.max_speed),
                        self.scenario.stage_period, tuple(observer.position),
                        (float(goal[0]), float(goal[1])))
        return Decision((float(goal[0]), float(goal[1])), tuple(pts), score, self.score_name,
                        action, 1, self.name)
