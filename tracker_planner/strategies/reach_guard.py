"""
``reach_guard``: a strategy beyond the paper -- a two-stage pursuit game look-ahead.

Sec. 4.2 and 4.3 score the next observer position against the target's next
position only.  At equal speeds the target is lost around a corner one stage
*after* the observer committed to the wrong side of it, so a one-stage criterion
cannot see it coming (``visibility_chase`` looks two stages ahead for the
target, but not for the observer's reply).  ``reach_guard`` plays two stages of
the worst-case game of Sec. 4.1 on samples, with the observer's reply inside:

    val(e, t1) = vis(e, t1) * max_{g in G, |g - e| <= v_o dt} mean_{t2 in R(t1)} vis(g, t2)

for a candidate end e (stage k+1), target positions t1 reachable in one stage
(``R(c)``: the estimate c, its constant-velocity prediction and ``n_ring``
directions at ||v_t|| dt, each *clipped* where the target's disc meets an
obstacle -- a target pressed against a wall is still there), t2 in R(t1), and
the observer's reply g (stage k+2) on a lattice ``G`` of free points within
2 v_o dt of the observer.  An end scores high when, whatever the target does in
the first stage, the observer can still move so that the whole reachable set of
the second stage stays in view: it stands *wide* of the occluding corner the
target may turn, covering the escape gap (the corner positioning of
González-Baños, Lee, Latombe 2002 and Bandyopadhyay et al. 2006, found here by
the look-ahead instead of by hand).

    score(e) = w_vis * (mean_t1 val + w_min * min_t1 val)
               - |D_geo(e, c) - distance_m| / (v_o dt)

The distance term (free-path distance, as ``chase``) keeps the observer close;
closeness is what lets an equal-speed observer react.  Goal placement: the
controller (``control.follow_goal``) approaches a goal at ``d / arrive_s`` with
``arrive_s`` = one stage, so a goal exactly one stage ahead is reached only
~63%; ``reach_guard`` publishes the chosen heading's point ``lead`` stages
ahead (when free) so the observer actually moves at full speed.  The chosen
action and its score are unchanged.  When the target is lost it approaches the
last estimate and then searches with negative information like
``visibility_chase`` (``search.py``).

Cost: sight checks run in the geometry package's kernels, whose edge index
visits only the obstacle edges near each sight line.
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.actions import ActionSet
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register
from tracker_planner.strategies.helpers.lost_target_search import BallisticSearch
from tracker_planner.strategies.visibility_chase import VisibilityChase


def clipped_ring(scenario, centres: np.ndarray, radius_m: float, n_dirs: int,
                 offset_rad: float = 0.0) -> np.ndarray:
    """
    Return (C, n_dirs, 2): from each centre, the point ``radius_m`` along each direction.

    A direction blocked earlier stops where the target's disc would touch an obstacle
    or wall (never behind the centre), so every point is reachable in free space.
    """
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    u = geo.unit(offset_rad + 2 * math.pi * np.arange(n_dirs) / n_dirs)
    o = np.broadcast_to(c[:, None, :], (len(c), n_dirs, 2))
    d = np.broadcast_to(u[None], o.shape)
    r = scenario.target.radius
    free = geo.ray_exit(scenario, o, d, radius_m + r + 1.0) - r - 0.02
    step = np.clip(np.minimum(free, radius_m), 0.0, None)
    return o + step[..., None] * d


@register('reach_guard')
class ReachGuard(VisibilityChase):
    """Two-stage worst-case look-ahead with the observer's reply (module docstring)."""

    score_name = 'p_guarded'

    @classmethod
    def extra_params(cls):
        """Return weights, the look-ahead sizes, the goal lead and the search settings."""
        return {'distance_m': 0.8, 'w_vis': 8.0, 'w_min': 0.5, 'n_ring': 12, 'n_ring2': 8,
                'lattice_m': 0.1, 'reply_reach': 1.0, 'lead': 2.0, 'resolution_m': 0.15,
                'seed': 0, 'search_radius_m': 0.6, 'w_esc': 0.0, 't_cap_s': 6.0,
                'kappa': 0.25, 'stages': 2, 'clearance_m': 0.03}

    def __init__(self, scenario, **params):
        super().__init__(scenario, **params)
        h = float(self.param('lattice_m'))
        reach = 2.0 * scenario.observer.max_speed * self.horizon_s
        k = int(math.ceil(reach / h))
        gx, gy = np.meshgrid(np.arange(-k, k + 1) * h, np.arange(-k, k + 1) * h)
        off = np.stack([gx.ravel(), gy.ravel()], axis=1)
        self._lattice = off[np.hypot(*off.T) <= reach + 1e-9]
        self.hunt = BallisticSearch(scenario, seed=int(self.param('seed')),
                                    resolution_m=float(self.param('resolution_m')))

    def candidates(self, observer: ObserverState) -> ActionSet:
        """
        Return the base candidates that the controller will actually drive.

        ``control.follow_goal`` refuses any move that brings the robot within
        ``radius + clearance`` (0.02 m) of an obstacle, so a move that is free for
        the bare radius but grazes a converging edge would be commanded for ever and
        never driven (a stall seen on the cluttered maps).  Moves must be free for
        ``radius + clearance_m``; from inside that band, moves that do not reduce the
        clearance are kept instead.  Stay is always kept.
        """
        acts = super().candidates(observer)
        sc = self.scenario
        r = sc.observer.radius + float(self.param('clearance_m'))
        ok = geo.segments_free(sc, r, np.broadcast_to(acts.start, acts.ends.shape), acts.ends)
        if not ok[1:].any():
            c0 = geo.clearance(sc, acts.start[None])[0]
            ok = geo.clearance(sc, acts.ends) >= c0 - 1e-9
        ok[0] = True
        return ActionSet(acts.start, acts.ends[ok], acts.headings_rad[ok], acts.speeds_mps[ok],
                         acts.duration_s)

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return the two-stage guarded-visibility score of each action (larger is better)."""
        sc = self.scenario
        vo = max(sc.observer.max_speed, 1e-6)
        dt = actions.duration_s
        c, t1, t2 = self.reach_samples(belief, time_s, dt)
        n2 = t2.shape[1]
        grid = self.reply_grid(observer, actions)
        vis1 = geo.visible_from(sc, actions.ends, t1)                   # (N, P1)
        v2 = geo.visible_from(sc, grid, t2.reshape(-1, 2)).reshape(len(grid), len(t1), n2)
        v2 = v2.mean(axis=2)                                            # (G, P1)
        reach = float(self.param('reply_reach')) * vo * dt + 1e-6
        best = geo.reach_max(actions.ends, grid, v2, reach)             # (N, P1)
        val = vis1 * best
        guarded = val.mean(axis=1) + float(self.param('w_min')) * val.min(axis=1)
        dist = self.geodesic_to(actions, tuple(c))
        dist = np.where(np.isfinite(dist), dist, 1e3)
        return (float(self.param('w_vis')) * guarded
                - np.abs(dist - float(self.param('distance_m'))) / (vo * dt))

    def reach_samples(self, belief: TargetBelief, time_s: float, dt: float):
        """
        Return the estimate c, the target's stage-1 samples t1 (P1, 2) and stage-2 t2 (P1, n2, 2).

        t1: c, its constant-velocity prediction and ``n_ring`` clipped directions at
        ||v_t|| dt; t2: ``n_ring2`` clipped directions from each t1 (module docstring).
        """
        sc = self.scenario
        vt = max(self.target_speed_mps, 1e-6)
        c = np.array(self.estimate(belief, time_s))
        n1, n2 = int(self.param('n_ring')), int(self.param('n_ring2'))
        cv = c + dt * np.array(belief.velocity)
        if not geo.segments_free(sc, sc.target.radius, c[None], cv[None])[0]:
            cv = c
        t1 = np.vstack([c[None], cv[None], clipped_ring(sc, c, vt * dt, n1)[0]])
        t2 = clipped_ring(sc, t1, vt * dt, n2, math.pi / n2)          # (P1, n2, 2)
        return c, t1, t2

    def reply_grid(self, observer: ObserverState, actions: ActionSet) -> np.ndarray:
        """Return the observer's reply points: the free lattice around it, then the ends."""
        sc = self.scenario
        grid = observer.xy + self._lattice
        grid = grid[geo.segments_free(sc, sc.observer.radius, grid, grid)]
        return np.vstack([grid, actions.ends])

    def _lead(self, dec: Decision) -> Decision:
        """Return the decision with its goal moved ``lead`` stages along the heading, if free."""
        a = dec.action
        if a.is_stay:
            return dec
        s, e = np.array(a.start), np.array(a.end)
        for k in (float(self.param('lead')), 1.5):
            if k <= 1.0:
                break
            g = s + k * (e - s)
            r = self.scenario.observer.radius + float(self.param('clearance_m'))
            if geo.segments_free(self.scenario, r, s[None], g[None])[0]:
                goal = (float(g[0]), float(g[1]))
                return replace(dec, goal=goal, path=(a.start, a.end, goal))
        return dec

    def reset(self) -> None:
        """Forget the lost-target particles."""
        super().reset()
        self.hunt.reset()

    def search_scores(self, actions: ActionSet, observer: ObserverState,
                      particles: np.ndarray) -> np.ndarray:
        """
        Return the search score of each action: particles seen now and after a reply.

        ``seen(e) + max_{g in G, |g - e| <= v_o dt} seen(g)``, with seen = the share of
        particles in view (Sec. 4.2's probability of visibility, for the lost target).
        """
        sc = self.scenario
        grid = self.reply_grid(observer, actions)
        seen_e = geo.visible_from(sc, actions.ends, particles).mean(axis=1)
        seen_g = geo.visible_from(sc, grid, particles).mean(axis=1)
        reach = float(self.param('reply_reach')) * sc.observer.max_speed * actions.duration_s
        return seen_e + geo.reach_max(actions.ends, grid, seen_g[:, None], reach)[:, 0]

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Track with the two-stage look-ahead; when lost search with ballistic particles."""
        actions = self.candidates(observer)
        if belief.visible:
            self.hunt.reset()
            return self._lead(self.pick(actions, self.score_actions(actions, observer, belief,
                                                                    time_s)))
        est = self.estimate(belief, time_s)
        pts = self.hunt.update(observer.xy, est, belief.velocity, time_s,
                               self.target_speed_mps)
        seen = self.search_scores(actions, observer, pts)
        near = pts[np.argmin(np.hypot(*(pts - observer.xy).T))]
        d = self.geodesic_to(actions, (float(near[0]), float(near[1])))
        dec = self.pick(actions, seen, tie_break=d)
        return self._lead(Decision(dec.goal, dec.path, float(seen.max()), self.score_name,
                                   dec.action, dec.n_candidates, self.name))
