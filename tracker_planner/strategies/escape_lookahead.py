"""
``escape_lookahead``: a strategy beyond the paper.

Two changes to Sec. 4.3's max t_esc, after the escape-risk idea of Bandyopadhyay,
Li, Ang and Hsu (2006) and the shortest-escape-path view of González-Baños, Lee
and Latombe (2002):

1. **Relative escape time.**  The observer is not frozen: moving sideways at speed
   v_o it turns an occlusion gap about its vertex v, sweeping the gap point nearest
   the target at v_o * rho / delta (rho: vertex to that point, delta: observer to
   vertex).  The target closes on the gap at (at most) v_t - v_o * rho / delta, so
   the gap's escape time is d_gap / max(v_t - v_o rho/delta, kappa v_t); range
   circles move with the observer at v_o, giving d / max(v_t - v_o, kappa v_t).
2. **One-stage worst case.**  The score of an action is the minimum relative escape
   time over the target positions reachable in one stage (the estimate, its
   constant-velocity prediction and a ring of radius v_t * dt, free ones only), so
   the observer prepares for the worst target move before it happens.

3. **Search with negative information** while the target is lost
   (``strategies/helpers/lost_target_search.py``): particles for where it can be,
   pruned by what the observer sees, and the move that sees most of them.

Score = min(T_worst, t_cap) + w_mean * min(T_mean, t_cap)
- w_dist * |distance - distance_m| / v_t; the distance term keeps the observer
near enough to react once every candidate is safe (all scores capped).
"""

from __future__ import annotations

import math

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.actions import ActionSet
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register, Strategy
from tracker_planner.strategies.helpers.lost_target_search import ParticleSearch
from tracker_planner.strategies.max_escape_time import escape_distances, occlusion_gaps


def target_samples(scenario, belief: TargetBelief, time_s: float, dt_s: float,
                   speed_mps: float, n_ring: int = 8) -> np.ndarray:
    """Return (P, 2): estimate, CV prediction and a free ring of radius v_t * dt."""
    now = np.array(belief.predicted(time_s, 1.0).position)
    ahead = now + dt_s * np.array(belief.velocity)
    ang = 2 * math.pi * np.arange(n_ring) / n_ring
    ring = now + speed_mps * dt_s * geo.unit(ang)
    pts = np.vstack([now, ahead, ring])
    ok = geo.segments_free(scenario, scenario.target.radius, np.broadcast_to(now, pts.shape),
                           pts)
    ok[0] = True
    return pts[ok]


@register('escape_lookahead')
class EscapeLookahead(Strategy):
    """Maximise the one-stage worst-case relative escape time (module docstring)."""

    score_name = 't_esc_rel_s'

    @classmethod
    def extra_params(cls):
        """Return the weights and limits (see the module docstring)."""
        return {'kappa': 0.25, 't_cap_s': 6.0, 'w_mean': 0.3, 'w_dist': 0.5,
                'distance_m': 1.5, 'n_ring': 8, 'resolution_m': 0.15, 'seed': 0}

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return the score of each action (larger is better)."""
        sc = self.scenario
        vt = max(self.target_speed_mps, 1e-6)
        vo = sc.observer.max_speed
        kappa = float(self.param('kappa'))
        cap = float(self.param('t_cap_s'))
        pts = target_samples(sc, belief, time_s, actions.duration_s, vt,
                             int(self.param('n_ring')))
        gaps = occlusion_gaps(sc, actions.ends)
        e = escape_distances(sc, actions.ends, pts, gaps=gaps)
        floor = kappa * vt
        t_gap = e.gap_m / np.maximum(vt - vo * e.gap_lever, floor)
        t_rng = np.minimum(e.outer_m, e.inner_m) / max(vt - vo, floor)
        t_rel = np.where(e.visible, np.minimum(np.minimum(t_gap, t_rng), cap), 0.0)
        worst = t_rel.min(axis=1)
        mean = t_rel.mean(axis=1)
        dist = np.hypot(*(actions.ends - pts[0]).T)
        return (worst + float(self.param('w_mean')) * mean
                - float(self.param('w_dist')) * np.abs(dist - float(self.param('distance_m')))
                / vt * (worst > 0))

    def __init__(self, scenario, **params):
        super().__init__(scenario, **params)
        self.search = ParticleSearch(scenario, seed=int(self.param('seed')))

    def reset(self) -> None:
        """Forget the lost-target particles."""
        self.search.reset()

    def decide(self, observer, belief, time_s):
        """Pick the best action; search with particles while the target is lost."""
        actions = self.candidates(observer)
        if belief.visible or self.search.particles is None and time_s - belief.stamp_s < 0.3:
            self.search.reset()
            scores = self.score_actions(actions, observer, belief, time_s)
            if np.any(scores > 0):
                return self.pick(actions, scores)
        pts = self.search.update(observer.xy, self.estimate(belief, time_s), time_s,
                                 self.target_speed_mps)
        seen = geo.visible_from(self.scenario, actions.ends, pts).mean(axis=1)
        d = self.geodesic_to(actions, pts[np.argmin(np.hypot(*(pts - observer.xy).T))])
        dec = self.pick(actions, seen, tie_break=d)
        return Decision(dec.goal, dec.path, 0.0, self.score_name, dec.action,
                        dec.n_candidates, self.name)
