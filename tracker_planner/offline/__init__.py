"""
Offline optimal planner for a predictable target (paper Sec. 3).

The observer knows the target's whole trajectory and computes its optimal
motion by dynamic programming over a grid of its configuration space times
the stages (eq. (3)).  Pure core: numpy, shapely and numba only.
"""

from tracker_planner.offline.dp import (ACTION_SETS, OfflineConfig, OfflineResult,
                                        plan_offline, trajectory_loss)

__all__ = ['ACTION_SETS', 'OfflineConfig', 'OfflineResult', 'plan_offline',
           'trajectory_loss']
