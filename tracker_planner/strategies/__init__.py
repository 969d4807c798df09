"""On-line motion strategies (paper Sec. 4): interface, registry and implementations."""

from tracker_planner.strategies.base import (Action, ActionSet, candidate_actions,
                                             check_params, Decision, make_strategy,
                                             ObserverState, register, REGISTRY, Strategy,
                                             strategy_names, TargetBelief)
from tracker_planner.strategies.team import (make_team_strategy, TeamDecision,
                                             TeamStrategy)

#: Modules that register strategies; imported lazily by make_strategy / strategy_names.
#: Add one line per module that uses @register (other packages' strategies are entry
#: points or module:attr names instead: tracker_planner.strategies.plugins).
STRATEGY_MODULES = [
    'tracker_planner.strategies.chase',
    'tracker_planner.strategies.max_escape_time',
    'tracker_planner.strategies.escape_lookahead',
    'tracker_planner.strategies.max_probability',
    'tracker_planner.strategies.visibility_chase',
    'tracker_planner.strategies.reach_guard',
    'tracker_planner.strategies.escape_tree',
    'tracker_planner.strategies.offline',
    'tracker_planner.strategies.intent_dp',
    'tracker_planner.strategies.team',  # team_independent, team_chase
    'tracker_planner.strategies.team_cover',
    'tracker_planner.optimal.strategies',  # optimal_worst_case, optimal_expected
    'tracker_planner.optimal.team_optimal',
]

__all__ = ['Action', 'ActionSet', 'candidate_actions', 'check_params', 'Decision',
           'make_strategy', 'ObserverState', 'register', 'REGISTRY', 'Strategy',
           'strategy_names', 'TargetBelief', 'STRATEGY_MODULES', 'make_team_strategy',
           'TeamDecision', 'TeamStrategy']
