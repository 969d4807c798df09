"""Optimal strategies under uncertainty (paper Sec. 4.1): joint-state DP of eq. (5)/(6)."""

from tracker_planner.optimal.game import build_game, GameConfig, JointGame, move_offsets
from tracker_planner.optimal.solver import EXPECTED, invariant_set, Solution, solve, WORST

__all__ = ['build_game', 'EXPECTED', 'GameConfig', 'invariant_set', 'JointGame',
           'move_offsets', 'solve', 'Solution', 'WORST']
