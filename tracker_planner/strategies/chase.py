"""The ``chase`` baseline: move to a preferred distance from the target estimate."""

from __future__ import annotations

import numpy as np
from tracker_planner.actions import ActionSet
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import register, Strategy


@register('chase')
class Chase(Strategy):
    """
    Go to the candidate whose distance to the predicted target is closest to ``distance_m``.

    Distances are shortest free paths (so chase goes around obstacles) but visibility
    is ignored: naive following loses the target behind corners (Sec. 4's motivation).  Score:
    ``-|distance - distance_m|`` (larger is better), named ``neg_distance_error_m``.
    """

    score_name = 'neg_distance_error_m'

    @classmethod
    def extra_params(cls):
        """Return ``distance_m``: the preferred observer-target distance (default 1.5)."""
        return {'distance_m': 1.5}

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return minus the distance error at the end of each action."""
        target = belief.predicted(time_s + actions.duration_s, 1.0).position
        dist = self.geodesic_to(actions, target)
        return -np.abs(dist - float(self.param('distance_m')))


@register('chase_near')
def _chase_near(scenario, **params):
    """Build chase with a 0.8 m preferred distance (the distance visibility_chase keeps)."""
    params.setdefault('distance_m', 0.8)
    s = Chase(scenario, **params)
    s.name = 'chase_near'
    return s
