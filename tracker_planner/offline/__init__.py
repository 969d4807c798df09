"""
Offline optimal planner for a predictable target (paper Sec. 3).

The observer knows the target's whole trajectory and computes its optimal
motion by dynamic programming over a grid of its configuration space times
the stages (eq. (3)).  Pure core: numpy, shapely and numba only.  The names
below load :mod:`tracker_planner.offline.dp` (and numba) on first use, so
importing the package is cheap.
"""

import importlib

ACTION_SETS = ('headings', 'speeds', 'grid8')

__all__ = ['ACTION_SETS', 'OfflineConfig', 'OfflineResult', 'plan_offline',
           'trajectory_loss']


def __getattr__(name):
    if name in __all__:
        return getattr(importlib.import_module('tracker_planner.offline.dp'), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
