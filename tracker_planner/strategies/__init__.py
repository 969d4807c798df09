"""On-line motion strategies (paper Sec. 4): interface, registry and implementations."""

from tracker_planner.strategies.base import (Action, ActionSet, candidate_actions, Decision,
                                             make_strategy, ObserverState, register, REGISTRY,
                                             Strategy, strategy_names, TargetBelief)

#: Modules that register strategies; imported lazily by make_strategy / strategy_names.
#: Add one line per module that uses @register.
STRATEGY_MODULES = [
    'tracker_planner.strategies.chase',
    'tracker_planner.strategies.escape',
    'tracker_planner.strategies.lookahead',
    'tracker_planner.strategies.probability',
    'tracker_planner.strategies.follow',
    'tracker_planner.strategies.guard',
    'tracker_planner.strategies.offline',
    'tracker_planner.optimal.strategies',  # optimal_worst_case, optimal_expected (issue 9)
]

__all__ = ['Action', 'ActionSet', 'candidate_actions', 'Decision', 'make_strategy',
           'ObserverState', 'register', 'REGISTRY', 'Strategy', 'strategy_names',
           'TargetBelief', 'STRATEGY_MODULES']
