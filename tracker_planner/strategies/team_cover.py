"""
``team_cover``: one joint decision for a team of observers (paper Sec. 5's open problem).

"Several observers may be able to track a faster-moving target by making decisions to
'cover' disparate regions."  ``team_cover`` plays ``reach_guard``'s two-stage
worst-case look-ahead for the *team*: the target is kept when at least one member
sees it.  With the target's stage-1 samples t1 (the estimate, its prediction and a
ring at ||v_t|| dt, clipped at obstacles) and stage-2 samples t2(t1), member i with
candidate end e_i

- sees t1 when ``vis(e_i, t1)``;
- replies with the point g_i within ``reply_reach`` v_i dt of e_i that sees most of
  t2(t1) (its best single reply), covering ``cov_i(e_i, t1, t2) = vis(g_i, t2)``.

Once any member sees t1 the whole team knows where the target is, so the team's value
of a joint choice (e_1, ..., e_n) for t1 is

    val(t1) = [max_i vis(e_i, t1)] * mean_{t2} max_i cov_i(e_i, t1, t2)

and the joint score is ``w_vis * (mean_t1 val + w_min * min_t1 val)`` minus each
member's distance term (as ``reach_guard``: the free-path distance to the estimate
against ``distance_m``, weight 1 for the member nearest the target, ``w_far`` for
the others, whose preferred distance is ``spread_m``).  Because the team's value takes
the best member per sample, a second member that watches the same escape routes as
the first adds nothing: the joint optimum sends members to cover *different* gaps
(the other side of an obstacle, the second corridor of a junction) instead of
following in a column.  Two members are optimised exhaustively over the candidate
pairs (N1 x N2, about 4000); larger teams by coordinate ascent from the independent
choices (each member's best reply to the others' current choice, ``rounds`` times).

Lost target: one shared particle set (``BallisticSearch``, pruned by every member's
view) and a joint search move that maximises the share of particles seen by the
union of the members' ends and replies, so the members split the coverage of where
the target may be; ties go to the member's free-path distance to its nearest particle.

Each member's goal is led ``lead`` stages along its heading, as ``reach_guard``'s.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register
from tracker_planner.strategies.helpers.lost_target_search import BallisticSearch
from tracker_planner.strategies.reach_guard import ReachGuard
from tracker_planner.strategies.team import TeamDecision, TeamStrategy

_OWN = {'w_far': 0.3, 'spread_m': 2.0, 'rounds': 3, 'w_cover': 4.0, 'cover_horizon_s': 3.0,
        'n_cover': 160}


def best_reply_cover(ends: np.ndarray, grid: np.ndarray, v2: np.ndarray,
                     reach_m: float) -> np.ndarray:
    """
    Return (N, P1, n2): what the best reply from each end sees of each stage-2 sample.

    ``v2`` (G, P1, n2) says which grid point sees which sample; the reply of end e for
    t1 is the grid point within ``reach_m`` of e that sees the most of t2(t1).
    """
    near = np.hypot(*(ends[:, None, :] - grid[None, :, :]).transpose(2, 0, 1)) <= reach_m
    share = v2.mean(axis=2)                                            # (G, P1)
    masked = np.where(near[:, :, None], share[None], -1.0)             # (N, G, P1)
    idx = masked.argmax(axis=1)                                        # (N, P1)
    return v2[idx, np.arange(v2.shape[1])[None, :], :]


@register('team_cover')
class TeamCover(TeamStrategy):
    """Joint two-stage guarded visibility of the team (module docstring)."""

    score_name = 'p_team_guarded'

    @classmethod
    def extra_params(cls):
        """Return reach_guard's parameters, the far members' weight and distance, rounds."""
        return dict(ReachGuard.extra_params(), **_OWN)

    def __init__(self, scenario, **params: Any) -> None:
        super().__init__(scenario, **params)
        keys = ('n_headings', 'n_speeds', 'horizon_s', 'target_speed_mps')
        base = {k: getattr(self, k) for k in keys}
        solo = {k: v for k, v in self.params.items() if k not in _OWN}
        #: One reach_guard per member: its candidates, reply lattice, distances, lead.
        self.solo = tuple(ReachGuard(m, **base, **solo) for m in self.members)
        self.hunt = BallisticSearch(scenario, seed=int(self.param('seed')),
                                    resolution_m=float(self.param('resolution_m')))

    def reset(self) -> None:
        """Forget the shared lost-target particles."""
        self.hunt.reset()
        for s in self.solo:
            s.reset()

    # ----------------------------------------------------------------- tracking
    def _distance_terms(self, acts, observers, c) -> list[np.ndarray]:
        """Return each member's distance penalty per candidate (nearest member: weight 1)."""
        raw = []
        for s, a in zip(self.solo, acts):
            d = s.geodesic_to(a, tuple(c))
            raw.append(np.where(np.isfinite(d), d, 1e3))
        now = [float(d[0]) for d in raw]                      # stay = where it is now
        near = int(np.argmin(now))
        out = []
        for i, (s, d) in enumerate(zip(self.solo, raw)):
            vo_dt = max(s.scenario.observer.max_speed, 1e-6) * acts[i].duration_s
            if i == near:
                out.append(np.abs(d - float(self.param('distance_m'))) / vo_dt)
            else:
                far = np.maximum(d - float(self.param('spread_m')), 0.0)
                out.append(float(self.param('w_far')) * far / vo_dt)
        return out

    def _track(self, observers, belief, time_s):
        acts = [s.candidates(o) for s, o in zip(self.solo, observers)]
        dt = acts[0].duration_s
        c, t1, t2 = self.solo[0].reach_samples(belief, time_s, dt)
        n1, n2 = t2.shape[0], t2.shape[1]
        vis1, cov = [], []
        for s, o, a in zip(self.solo, observers, acts):
            sc = s.scenario
            grid = s.reply_grid(o, a)
            v2 = geo.visible_from(sc, grid, t2.reshape(-1, 2)).reshape(len(grid), n1, n2)
            reach = float(s.param('reply_reach')) * sc.observer.max_speed * dt + 1e-6
            vis1.append(geo.visible_from(sc, a.ends, t1).astype(float))    # (N, P1)
            cov.append(best_reply_cover(a.ends, grid, v2, reach).astype(float))
        dist = self._distance_terms(acts, observers, c)
        w_vis, w_min = float(self.param('w_vis')), float(self.param('w_min'))
        far = self.horizon_samples(c)
        w_cover = float(self.param('w_cover'))
        for i, (s, a) in enumerate(zip(self.solo, acts)):
            # The far cover rides along as extra stage-1 columns of weight w_cover.
            vis1[i] = (vis1[i], geo.visible_from(s.scenario, a.ends, far).astype(float))

        def value(v1, cv):
            near, far_seen = v1
            val = near * cv.mean(axis=-1)
            return w_vis * (val.mean(axis=-1) + w_min * val.min(axis=-1)) + \
                w_cover * far_seen.mean(axis=-1)

        if len(acts) == 2:
            v1 = tuple(np.maximum(x[:, None], y[None]) for x, y in zip(vis1[0], vis1[1]))
            cv = np.maximum(cov[0][:, None], cov[1][None])                  # (N1, N2, P1, n2)
            score = value(v1, cv) - dist[0][:, None] - dist[1][None]
            flat = int(np.argmax(score))
            choice = list(np.unravel_index(flat, score.shape))
            best = float(score.max())
        else:
            choice = [int(np.argmax(value(v, cv) - d)) for v, cv, d in zip(vis1, cov, dist)]
            best = -np.inf
            for _ in range(max(1, int(self.param('rounds')))):
                for i in range(len(acts)):
                    others = [j for j in range(len(acts)) if j != i]
                    o1 = tuple(np.max([vis1[j][q][choice[j]] for j in others], axis=0)
                               if others else np.zeros(vis1[i][q].shape[1]) for q in (0, 1))
                    oc = np.max([cov[j][choice[j]] for j in others], axis=0) if others \
                        else np.zeros((n1, n2))
                    rest = sum(float(dist[j][choice[j]]) for j in others)
                    mine = tuple(np.maximum(vis1[i][q], o1[q]) for q in (0, 1))
                    s_i = value(mine, np.maximum(cov[i], oc)) - dist[i] - rest
                    choice[i] = int(np.argmax(s_i))
                    best = float(s_i[choice[i]])
        return acts, [int(k) for k in choice], best

    def horizon_samples(self, c: np.ndarray) -> np.ndarray:
        """
        Return up to ``n_cover`` points of the target's reachable set ``cover_horizon_s`` on.

        The free grid nodes (target C-space) within free-path distance ||v_t|| H of the
        estimate, evenly thinned (deterministic): where the target may be whatever it
        does, which the team should hold in view between them.
        """
        from tracker_planner.strategies.geodesic import geodesic_grid
        sc = self.scenario
        gg = geodesic_grid(sc.workspace, sc.target.radius, float(self.param('resolution_m')))
        radius = max(self.target_speed_mps * float(self.param('cover_horizon_s')), 0.3)
        d = gg.field((float(c[0]), float(c[1])), limit_m=radius + 0.5).ravel()
        idx = np.flatnonzero(d <= radius)
        if len(idx) == 0:
            return c[None]
        n = int(self.param('n_cover'))
        if len(idx) > n:
            idx = idx[np.linspace(0, len(idx) - 1, n).astype(int)]
        return gg.grid.node_xy().reshape(-1, 2)[idx]

    # ----------------------------------------------------------------- search
    def _search(self, observers, belief, time_s):
        acts = [s.candidates(o) for s, o in zip(self.solo, observers)]
        est = self.solo[0].estimate(belief, time_s)
        team_xy = np.array([o.position for o in observers])
        pts = self.hunt.update(team_xy, est, belief.velocity, time_s, self.target_speed_mps)
        seen, ties = [], []
        for s, o, a in zip(self.solo, observers, acts):
            sc = s.scenario
            grid = s.reply_grid(o, a)
            e = geo.visible_from(sc, a.ends, pts).astype(float)             # (N, M)
            g = geo.visible_from(sc, grid, pts).astype(float)                # (G, M)
            reach = float(s.param('reply_reach')) * sc.observer.max_speed * a.duration_s
            near = np.hypot(*(a.ends[:, None] - grid[None]).transpose(2, 0, 1)) <= reach
            share = np.where(near, g.mean(axis=1)[None], -1.0)
            reply = g[share.argmax(axis=1)]                                  # (N, M)
            seen.append(np.maximum(e, reply))
            nearest = pts[np.argmin(np.hypot(*(pts - o.xy).T))]
            ties.append(s.geodesic_to(a, (float(nearest[0]), float(nearest[1]))))
        if len(acts) == 2:
            union = np.maximum(seen[0][:, None], seen[1][None]).mean(axis=-1)
            tie = np.nan_to_num(ties[0], posinf=1e3)[:, None] + \
                np.nan_to_num(ties[1], posinf=1e3)[None]
            score = union - 1e-3 * tie
            choice = [int(k) for k in np.unravel_index(int(np.argmax(score)), score.shape)]
            best = float(union.flat[np.ravel_multi_index(choice, union.shape)])
        else:
            choice = [int(np.argmax(sv.mean(axis=1) - 1e-3 * np.nan_to_num(t, posinf=1e3)))
                      for sv, t in zip(seen, ties)]
            best = 0.0
            for _ in range(max(1, int(self.param('rounds')))):
                for i in range(len(acts)):
                    others = [seen[j][choice[j]] for j in range(len(acts)) if j != i]
                    rest = np.max(others, axis=0) if others else np.zeros(len(pts))
                    u = np.maximum(seen[i], rest).mean(axis=1)
                    choice[i] = int(np.argmax(u - 1e-3 * np.nan_to_num(ties[i], posinf=1e3)))
                    best = float(u[choice[i]])
        return acts, choice, best

    def decide_team(self, observers: Sequence[ObserverState], belief: TargetBelief,
                    time_s: float) -> TeamDecision:
        """Return the joint decision: guarded team visibility, else the split search."""
        self.check(observers)
        if belief.visible:
            self.hunt.reset()
            acts, choice, best = self._track(observers, belief, time_s)
        else:
            acts, choice, best = self._search(observers, belief, time_s)
        out = []
        for s, a, k in zip(self.solo, acts, choice):
            act = a.action(k)
            dec = Decision(goal=act.end, path=(act.start, act.end), score=best,
                           score_name=self.score_name, action=act, n_candidates=len(a),
                           strategy=self.name)
            out.append(s._lead(dec))
        return TeamDecision(tuple(out), best, self.score_name, self.name)
