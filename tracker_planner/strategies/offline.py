"""
``offline``: follow a ``plan_offline`` result (paper Sec. 3) when the target is predictable.

The plan's ``observer_path[i]`` is the observer's optimal position at stage i+1,
i.e. at time i * stage_period (stage 1 = time 0, as ``target_stage_positions``).
At time t the goal is the next stage's point, the path the next few stages and
the score 1 when the plan sees the target at that stage (``plan_visible``).
Pass ``plan`` (an OfflineResult or an (K+1, 2) array); otherwise the plan is
computed on first use with ``resolution_m`` (needs a ``waypoints`` target).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from tracker_planner.strategies.base import (Action, Decision, ObserverState, register,
                                             Strategy, TargetBelief)


@register('offline')
class OfflinePlan(Strategy):
    """Follow the offline-optimal observer trajectory stage by stage."""

    score_name = 'plan_visible'

    @classmethod
    def extra_params(cls):
        """Return ``plan`` (None: compute), ``resolution_m``, ``path_stages``, ``start_time_s``."""
        return {'plan': None, 'resolution_m': 0.25, 'path_stages': 5, 'start_time_s': 0.0}

    def __init__(self, scenario, **params: Any) -> None:
        super().__init__(scenario, **params)
        self._path = None
        self._visible = None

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
