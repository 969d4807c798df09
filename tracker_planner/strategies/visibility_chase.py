"""
``visibility_chase``: a strategy beyond the paper that beats both paper ones.

Close following (``chase``) reacts fastest but walks blindly into occlusions; the
paper's one-step criteria see only the next stage.  This strategy keeps the
chase's preferred free-path distance, but lexicographically after a multi-stage
visibility look-ahead:

    score = w_vis * P_vis(end) + w_esc * min(t_rel, t_cap) / t_cap
            - |D_geo(end, target) - distance_m| / (v_o dt)

P_vis is the share of target positions reachable within one and two stages (CV
prediction plus rings of radius ||v_t|| dt and 2 ||v_t|| dt, free ones) that the
action's end sees -- the worst-case reachable set of Sec. 4.3 rather than the
one-stage density of Sec. 4.2 -- and t_rel the relative escape time of
``escape_lookahead`` (observer motion sweeps occlusion gaps; weight ``w_esc``,
0 by default: on the suite it did not add to the look-ahead).  When the target is
lost the observer first goes to its last estimate (extrapolated <= 1 s) along the
shortest free path, then searches with negative information (``helpers/lost_target_search.py``).
"""

from __future__ import annotations

import math

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.actions import ActionSet
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register, Strategy
from tracker_planner.strategies.helpers.lost_target_search import ParticleSearch
from tracker_planner.strategies.max_escape_time import escape_distances


def reachable_samples(scenario, centre, velocity, dt_s: float, speed_mps: float,
                      n_ring: int = 8, stages: int = 2) -> np.ndarray:
    """Return (P, 2): the centre, its CV prediction and free rings at k * v_t * dt."""
    c = np.asarray(centre, dtype=float)
    pts = [c, c + dt_s * np.asarray(velocity, dtype=float)]
    ang = 2 * math.pi * (np.arange(n_ring) + 0.5) / n_ring
    for k in range(1, stages + 1):
        pts.extend(c + k * speed_mps * dt_s * geo.unit(ang))
    pts = np.array(pts)
    ok = geo.segments_free(scenario, scenario.target.radius, np.broadcast_to(c, pts.shape), pts)
    ok[0] = True
    return pts[ok]


@register('visibility_chase')
class VisibilityChase(Strategy):
    """Chase at a preferred distance subject to a two-stage visibility look-ahead."""

    score_name = 'p_reach_visible'

    @classmethod
    def extra_params(cls):
        """Return weights, the preferred distance and the look-ahead size."""
        return {'distance_m': 0.8, 'w_vis': 8.0, 'w_esc': 0.0, 't_cap_s': 6.0, 'kappa': 0.25,
                'n_ring': 8, 'stages': 2, 'resolution_m': 0.15, 'seed': 0,
                'search_radius_m': 0.6}

    def __init__(self, scenario, **params):
        super().__init__(scenario, **params)
        self.search = ParticleSearch(scenario, seed=int(self.param('seed')))

    def reset(self) -> None:
        """Forget the lost-target particles."""
        self.search.reset()

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return the look-ahead score of each action (larger is better)."""
        sc = self.scenario
        vt = max(self.target_speed_mps, 1e-6)
        vo = max(sc.observer.max_speed, 1e-6)
        dt = actions.duration_s
        target = np.array(self.estimate(belief, time_s))
        pts = reachable_samples(sc, target, belief.velocity, dt, vt,
                                int(self.param('n_ring')), int(self.param('stages')))
        e = escape_distances(sc, actions.ends, pts)
        p_vis = e.visible.mean(axis=1)
        floor = float(self.param('kappa')) * vt
        cap = float(self.param('t_cap_s'))
        t_gap = e.gap_m[:, 0] / np.maximum(vt - vo * e.gap_lever[:, 0], floor)
        t_rng = np.minimum(e.outer_m[:, 0], e.inner_m[:, 0]) / max(vt - vo, floor)
        t_rel = np.where(e.visible[:, 0], np.minimum(np.minimum(t_gap, t_rng), cap), 0.0)
        dist = self.geodesic_to(actions, tuple(target))
        dist = np.where(np.isfinite(dist), dist, 1e3)
        return (float(self.param('w_vis')) * p_vis + float(self.param('w_esc')) * t_rel / cap
                - np.abs(dist - float(self.param('distance_m'))) / (vo * dt))

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Track with the look-ahead; when lost approach, then search."""
        actions = self.candidates(observer)
        if belief.visible:
            self.search.reset()
            return self.pick(actions, self.score_actions(actions, observer, belief, time_s))
        est = self.estimate(belief, time_s)
        near = math.dist(observer.position, est) <= float(self.param('search_radius_m'))
        sees = geo.visible_from(self.scenario, observer.xy[None], np.array([est]))[0, 0]
        if self.search.particles is None and not (near or sees):
            return self.approach(actions, belief, time_s)
        pts = self.search.update(observer.xy, est, time_s, self.target_speed_mps)
        seen = geo.visible_from(self.scenario, actions.ends, pts).mean(axis=1)
        d = self.geodesic_to(actions, tuple(pts[np.argmin(np.hypot(*(pts - observer.xy).T))]))
        dec = self.pick(actions, seen, tie_break=d)
        return Decision(dec.goal, dec.path, 0.0, self.score_name, dec.action,
                        dec.n_candidates, self.name)
