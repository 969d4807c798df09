"""
Strategy ``team_optimal``: the team's optimal joint policy (eq. (5)/(6) with a team action).

It solves the team's joint game over (o_1, ..., o_K, t) once per scenario (cached per
process on the game-relevant part of the scenario, members' starts left out) or reads a
``policy_file`` (a TeamPolicyTable), then executes the table: every member and the
predicted target are snapped to their nodes, and each member heads for its successor
node of the joint action, as ``optimal_worst_case`` does (``node_decision``).
"""

from __future__ import annotations

from dataclasses import replace
import functools
from typing import Any, Sequence

from tracker_planner.errors import InputError
from tracker_planner.optimal.game import build_team_game, GameConfig
from tracker_planner.optimal.policy import TeamPolicyTable
from tracker_planner.optimal.solver import EXPECTED, invariant_set, solve, WORST
from tracker_planner.optimal.strategies import auto_resolution_m, game_key, node_decision
from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import register
from tracker_planner.strategies.team import TeamDecision, TeamStrategy


#: Aim for about this many grid nodes per member when a team gives no resolution: for two
#: members about 150^3 = 3.4 million joint states (docs/benchmarks.md).
TEAM_AUTO_NODES = 150
#: The largest team game built on construction (float32 arrays of this many states).
MAX_TEAM_STATES = 60_000_000


def team_game_key(scenario: Scenario) -> Scenario:
    """Return ``game_key(scenario)`` with the members' starts and names blanked too."""
    key = game_key(scenario)
    return replace(key, observers=tuple(replace(m, start=None, name=f'member{i}')
                                        for i, m in enumerate(key.observers)))


def solve_team_table(scenario: Scenario, model: str, resolution_m: float, discount: float,
                     motion_cost: float, metric: str, horizon: int = 0,
                     stage_period_s: float = 0.0) -> TeamPolicyTable:
    """
    Return the solved team table of ``scenario.team`` (cached per process).

    ``horizon`` 0 means the stationary discounted problem, else a K-stage problem;
    ``stage_period_s`` 0 means the game's default (resolution / target max speed).
    Worst-case ties go to the least expected loss, as for one observer.
    """
    return _solve_team_table(team_game_key(scenario), model, resolution_m, discount,
                             motion_cost, metric, int(horizon), float(stage_period_s),
                             scenario.name)


@functools.lru_cache(maxsize=8)
def _solve_team_table(scenario: Scenario, model: str, resolution_m: float, discount: float,
                      motion_cost: float, metric: str, horizon: int, stage_period_s: float,
                      name: str) -> TeamPolicyTable:
    config = GameConfig(resolution_m=resolution_m, metric=metric, motion_cost=motion_cost,
                        motion=scenario.loss.motion, stage_period_s=stage_period_s or None)
    game = build_team_game(scenario, config)
    if game.n_states > MAX_TEAM_STATES:
        raise InputError(f'{scenario.source or name}: the team game at resolution_m '
                         f'{resolution_m:g} has {game.n_states:,} joint states (at most '
                         f'{MAX_TEAM_STATES:,}); give a coarser resolution_m')
    inv = invariant_set(game)[:2]
    kwargs = {'discount': discount, 'horizon': horizon or None, 'invariant': inv}
    tie_break = None
    if model == WORST:
        tie_break = solve(game, EXPECTED, **kwargs).target_reduced
    solution = solve(game, model, tie_break=tie_break, **kwargs)
    return TeamPolicyTable.from_solution(game, solution, {'scenario': name,
                                                          'config': config.__dict__})


def speed_ratio_reach(observer_speed: float, target_speed: float, largest: int = 4) -> int:
    """
    Return the target's reach in cells per stage that keeps the speed ratio on the grid.

    Both players reach at least one cell per stage, so a slower observer would get the
    target's speed at one cell.  The smallest r <= ``largest`` whose observer reach
    r * v_o / v_t is a whole number >= 1 is returned (R = 1.5: 3 cells for the target,
    2 for the observer); 1 when the observer is not slower, else the nearest ratio.

    >>> speed_ratio_reach(0.6, 0.9)
    3
    """
    if not target_speed > observer_speed > 0:
        return 1
    ratio = observer_speed / target_speed
    for r in range(1, largest + 1):
        reach = r * ratio
        if reach >= 1 - 1e-6 and abs(reach - round(reach)) < 1e-6:
            return r
    return max(range(1, largest + 1),
               key=lambda r: (-abs(r * ratio - round(r * ratio)) if r * ratio >= 1 else -9, -r))


@register('team_optimal')
class TeamOptimal(TeamStrategy):
    """
    The team's optimal joint policy (eq. (5) or (6) with a team action), from its table.

    Every member is snapped to its nearest free node and the target estimate (predicted
    to the decision time) to its own; the table's joint action (u_1, ..., u_K) gives each
    member its successor node, executed as ``optimal_worst_case`` executes its node.
    """

    @classmethod
    def extra_params(cls) -> dict[str, Any]:
        """
        Return the parameters and defaults.

        ``resolution_m`` (0: automatic, about TEAM_AUTO_NODES nodes), ``discount``
        (0.95), ``motion_cost`` (0), ``metric`` (chebyshev), ``model`` (worst_case |
        expected), ``horizon`` (0: stationary, else K stages), ``target_reach_cells``
        (0: automatic, ``speed_ratio_reach``; one stage lasts this many cells at the
        target's speed), ``policy_file`` ('': solve on construction).
        """
        return {'resolution_m': 0.0, 'discount': 0.95, 'motion_cost': 0.0,
                'metric': 'chebyshev', 'model': WORST, 'horizon': 0,
                'target_reach_cells': 0.0, 'policy_file': ''}

    def __init__(self, scenario: Scenario, **params: Any) -> None:
        super().__init__(scenario, **params)
        model = str(self.param('model'))
        if model not in (WORST, EXPECTED):
            raise InputError(f'strategy {self.name}: model must be {WORST} or {EXPECTED}, '
                             f'got {model!r}')
        path = str(self.param('policy_file') or '')
        if path:
            table = TeamPolicyTable.load(path)
            if table.model != model or table.size != self.size:
                raise InputError(f'{path}: holds a {table.model} policy for a team of '
                                 f'{table.size}, strategy {self.name} needs {model} for '
                                 f'{self.size}')
        else:
            h = float(self.param('resolution_m')) or auto_resolution_m(scenario,
                                                                       TEAM_AUTO_NODES)
            if self.target_speed_mps != scenario.target.max_speed:
                scenario = replace(scenario, target=replace(
                    scenario.target, max_speed=self.target_speed_mps))
            reach = float(self.param('target_reach_cells')) or speed_ratio_reach(
                min(m.observer.max_speed for m in self.members), self.target_speed_mps)
            vt = self.target_speed_mps
            if not vt > 0:
                raise InputError(f'strategy {self.name}: the target speed bound must be > 0')
            table = solve_team_table(scenario, model, h, float(self.param('discount')),
                                     float(self.param('motion_cost')),
                                     str(self.param('metric')), int(self.param('horizon')),
                                     reach * h / vt)
        self.table = table
        self.score_name = 'neg_worst_loss' if model == WORST else 'neg_expected_loss'

    def decide_team(self, observers: Sequence[ObserverState], belief: TargetBelief,
                    time_s: float) -> TeamDecision:
        """Return each member's move of the table's joint action at the snapped state."""
        self.check(observers)
        target = belief.predicted(time_s).position
        state, actions, goals, loss = self.table.lookup([o.position for o in observers],
                                                        target)
        dt = self.table.stage_period_s
        out = []
        for k, (member, obs, goal, u) in enumerate(zip(self.members, observers, goals,
                                                       actions)):
            n_moves = int((self.table.obs_next[k][state[k]] >= 0).sum())
            out.append(node_decision(member, obs, goal, u != 0, dt, -loss, self.score_name,
                                     n_moves, self.name))
        return TeamDecision(tuple(out), -loss, self.score_name, self.name)
