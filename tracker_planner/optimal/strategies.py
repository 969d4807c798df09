"""
Strategies ``optimal_worst_case`` (eq. (5)) and ``optimal_expected`` (eq. (6)).

Both solve the joint game of the scenario once (cached per scenario and parameters, or
read from a ``policy_file`` written by ``solve_optimal``) and then execute the lookup
policy from the continuous state: ``execution='snap'`` snaps observer and target to
their nearest free nodes and heads for the policy's successor node (at full speed:
the goal is placed past the node on the same line when that is free); ``'interpolate'``
scores the usual continuous candidates (stay + headings x speeds held for one game
stage) with the bilinearly interpolated value.  The score is minus the action's
discounted loss-to-go (``neg_worst_loss`` / ``neg_expected_loss``): 0 means the target
is kept in view forever (worst case) or never lost on average.
"""

from __future__ import annotations

from dataclasses import replace
import functools
import math
from typing import Any, Optional

import numpy as np
from tracker_planner import geometry
from tracker_planner.actions import Action
from tracker_planner.errors import InputError
from tracker_planner.optimal.game import build_game, GameConfig
from tracker_planner.optimal.policy import PolicyTable
from tracker_planner.optimal.solver import EXPECTED, solve, WORST
from tracker_planner.scenario import Scenario, TeleopMotion
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import candidate_actions, Decision, register, Strategy

#: Aim for about this many grid nodes when no resolution is given (32 x 24 on default).
AUTO_NODES = 768


def auto_resolution_m(scenario: Scenario, nodes: Optional[int] = None) -> float:
    """Return the resolution giving about ``nodes`` (default AUTO_NODES) grid nodes."""
    ws = scenario.workspace
    count = AUTO_NODES if nodes is None else nodes
    return float(math.sqrt(ws.width * ws.height / max(1, count)))


def game_key(scenario: Scenario) -> Scenario:
    """
    Return the scenario with everything the joint game does not depend on blanked out.

    The game depends on the workspace, the robots' radii and speed bounds, the sensor and
    the loss; not on starts, the target's motion model, landmarks, stages or names.  So
    trials that only differ in the target behaviour or seed share one solution.
    """
    return replace(scenario, name='game', source='', landmarks=(), stages=1,
                   observer=replace(scenario.observer, start=None),
                   target=replace(scenario.target, start=None, motion=TeleopMotion()))


def solve_table(scenario: Scenario, model: str, resolution_m: float, discount: float,
                motion_cost: float, metric: str) -> PolicyTable:
    """Return the solved policy table (cached: the evaluator builds strategies per trial)."""
    return _solve_table(game_key(scenario), model, resolution_m, discount, motion_cost, metric,
                        scenario.name)


@functools.lru_cache(maxsize=4)
def _solve_table(scenario: Scenario, model: str, resolution_m: float, discount: float,
                 motion_cost: float, metric: str, name: str) -> PolicyTable:
    config = GameConfig(resolution_m=resolution_m, metric=metric, motion_cost=motion_cost,
                        motion=scenario.loss.motion)
    game = build_game(scenario, config)
    tie_break = None
    if model == WORST:
        # Worst-case ties (all actions lose against a perfect adversary) go to the least
        # expected loss, so the observer does not freeze (see solver.solve).
        tie_break = solve(game, EXPECTED, discount=discount).target_reduced
    solution = solve(game, model, discount=discount, tie_break=tie_break)
    return PolicyTable.from_solution(game, solution, {'scenario': name,
                                                      'config': config.__dict__})


def node_decision(scenario: Scenario, observer: ObserverState, node, moves: bool,
                  stage_period_s: float, score: float, score_name: str, n_candidates: int,
                  name: str) -> Decision:
    """
    Return the decision that heads for a table's successor ``node`` in one game stage.

    ``scenario`` is the deciding observer's view (its radius and speed).  When the table
    moves (``moves``) the goal lies past the node on the same line, at v_o * stage period
    from the observer, when that straight line is free (a goal at the node itself would
    make the controller brake at every node); else the goal is the node.
    """
    start = observer.position
    node = (float(node[0]), float(node[1]))
    dt = stage_period_s
    vmax = scenario.observer.max_speed
    dx, dy = node[0] - start[0], node[1] - start[1]
    dist = math.hypot(dx, dy)
    goal, path = node, (start, node)
    if moves and dist > 1e-9 and vmax * dt > dist:
        lead = vmax * dt / dist
        ahead = (start[0] + lead * dx, start[1] + lead * dy)
        if geometry.segments_free(scenario, scenario.observer.radius,
                                  np.array([start]), np.array([ahead]))[0]:
            goal, path = ahead, (start, node, ahead)
    speed = min(math.dist(start, goal) / dt, vmax) if dist > 1e-9 else 0.0
    action = Action(heading_rad=math.atan2(dy, dx) if dist > 1e-9 else observer.yaw_rad,
                    speed_mps=speed, duration_s=dt, start=start, end=goal)
    return Decision(goal=goal, path=path, score=score, score_name=score_name, action=action,
                    n_candidates=n_candidates, strategy=name)


class _Optimal(Strategy):
    """Execute the optimal lookup policy of the joint game (Sec. 4.1)."""

    model = WORST

    @classmethod
    def extra_params(cls) -> dict[str, Any]:
        """
        Return the parameters and defaults.

        ``resolution_m`` (0: automatic, about 768 nodes), ``discount`` (0.95),
        ``motion_cost`` (0: only visibility counts), ``metric`` (chebyshev),
        ``execution`` (snap | interpolate), ``policy_file`` ('' : solve on construction).
        """
        return {'resolution_m': 0.0, 'discount': 0.95, 'motion_cost': 0.0,
                'metric': 'chebyshev', 'execution': 'snap', 'policy_file': ''}

    def __init__(self, scenario: Scenario, **params: Any) -> None:
        super().__init__(scenario, **params)
        execution = str(self.param('execution'))
        if execution not in ('snap', 'interpolate'):
            raise InputError(f'strategy {self.name}: execution must be snap or interpolate, '
                             f'got {execution!r}')
        self.execution = execution
        path = str(self.param('policy_file') or '')
        if path:
            table = PolicyTable.load(path)
            if table.model != self.model:
                raise InputError(f'{path}: holds a {table.model} policy, '
                                 f'strategy {self.name} needs {self.model}')
        else:
            h = float(self.param('resolution_m')) or auto_resolution_m(scenario)
            if self.target_speed_mps != scenario.target.max_speed:
                # The strategy's target speed bound ||v_t|| defines the target's moves.
                scenario = replace(scenario, target=replace(
                    scenario.target, max_speed=self.target_speed_mps))
            table = solve_table(scenario, self.model, h, float(self.param('discount')),
                                float(self.param('motion_cost')), str(self.param('metric')))
        self.table = table
        self.score_name = 'neg_worst_loss' if self.model == WORST else 'neg_expected_loss'

    def table_state(self, observer_xy, target_xy) -> tuple[int, int]:
        """Return the snapped joint state (observer node, target node)."""
        return self.table.snap(observer_xy, target_xy)

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Return the lookup policy's action for the current (snapped) state."""
        target = belief.predicted(time_s).position
        if self.execution == 'interpolate':
            return self._decide_interpolated(observer, target)
        o, t, u, node, loss = self.table.lookup(observer.position, target)
        return node_decision(self.scenario, observer, node, u != 0, self.table.stage_period_s,
                             -loss, self.score_name, int((self.table.obs_next[o] >= 0).sum()),
                             self.name)

    def _decide_interpolated(self, observer: ObserverState, target) -> Decision:
        actions = candidate_actions(self.scenario, observer, n_headings=self.n_headings,
                                    n_speeds=self.n_speeds,
                                    duration_s=self.table.stage_period_s)
        o, t = self.table.snap(observer.position, target)
        nxt = self.table.interpolated_next_loss(actions.ends, t)
        moved = np.asarray(actions.speeds_mps) > 0
        cost = np.where(moved, float(self.param('motion_cost')), 0.0)
        loss = float(self.table.stage_loss[o, t]) + cost + self.table.discount * nxt
        return self.pick(actions, -loss, tie_break=actions.speeds_mps)


@register('optimal_worst_case')
class OptimalWorstCase(_Optimal):
    """The policy of eq. (5): least worst-case loss against any target move sequence."""

    model = WORST


@register('optimal_expected')
class OptimalExpected(_Optimal):
    """The policy of eq. (6): least expected loss, target moves uniformly distributed."""

    model = EXPECTED


def make_optimal_table(scenario: Scenario, model: str, resolution_m: Optional[float] = None,
                       discount: float = 0.95, motion_cost: float = 0.0,
                       metric: str = 'chebyshev') -> PolicyTable:
    """Return the (cached) policy table as the strategies would build it."""
    h = resolution_m or auto_resolution_m(scenario)
    return solve_table(scenario, model, float(h), float(discount), float(motion_cost), metric)
