"""
``escape_tree``: real-time combinatorial tracking (González-Baños, Lee, Latombe, ICRA 2002).

The observer sees a local visibility region V: the latest scan's (map-free mode),
or with a known map the region cast in the map from the observer.  V's boundary
is made of surfaces and of *occlusion edges*, where the view continues into
space the observer does not see.  An occlusion edge E_j starts at its occluding
vertex v_j (the near end of a range jump: an obstacle's corner) and points away
from the observer; when the observer moves to e, E_j swings about v_j to the ray
``v_j + s (v_j - e) / |v_j - e|``.  A finite sensor range adds one more way out:
the range limit, reached by running straight away from the observer,
``h_R(e) = R - |t - e|``.

The shortest-escape-path tree is a Dijkstra tree rooted at the target t over the
free space the observer knows (the geodesic grid of the planning map, for the
target's radius: in map-free mode unknown space is not crossed, since the target
has to reach an edge through what is seen).  Its distance to a swung edge,
``h_j(e) = min_s D(v_j + s u_j(e))`` over the edge sampled every ``edge_step_m``
for ``edge_length_m``, is the edge's escape distance, and ``h_j(e) / ||v_t||`` its
escape time: the risk of edge j is high when that time is short.  The move
maximises the minimum escape time over the edges (capped at ``t_cap_s``) among
the ends that see the target; ends within ``tie_s`` of the best are split by the
free-path distance to the target closest to ``distance_m``.  A lost target is
approached (its last estimate, by free path).

G02 descends the gradient of a risk summed over the edges; here the same risk,
min_j h_j(e), is maximised over the candidate moves of the other strategies
(headings x speeds), so the collision checks and the controller are shared.
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.actions import ActionSet
from tracker_planner.mapfree.scan_model import (local_view, LocalView, ScanGeometry,
                                                ScanModelConfig)
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register, Strategy


def occluding_vertices(view: LocalView, gap_m: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (corners (K, 2), far ends (K, 2)) of the view's occlusion edges that have a vertex.

    A boundary piece between beams i and i+1 is an occlusion edge with a vertex when
    at least one of its beams ended on a surface and it is not a surface
    (``LocalView.surface``: a range jump over ``gap_m`` that does not continue a
    straight wall, or a surface next to a beam without a return); its vertex is the
    nearer end.  Pieces of the range limit (no return at either end) have none, and
    the target's own shadow is no way out for it.
    """
    n = len(view.points)
    nxt = np.roll(np.arange(n), -1)
    hit = view.hit
    on_target = view.on_target if view.on_target is not None else np.zeros(n, dtype=bool)
    r = view.ranges_m
    surface = view.surface(gap_m)
    k = np.flatnonzero(~surface & (hit | hit[nxt]) & ~on_target & ~on_target[nxt])
    a, b = k, nxt[k]
    near_first = np.where(hit[a] & hit[b], r[a] <= r[b], hit[a])
    corner = np.where(near_first[:, None], view.points[a], view.points[b])
    far = np.where(near_first[:, None], view.points[b], view.points[a])
    return corner, far


def swung_edges(ends: np.ndarray, corners: np.ndarray, length_m: float,
                step_m: float) -> np.ndarray:
    """Return (N, K, S, 2): samples of each edge swung about its corner for each end."""
    u = corners[None] - ends[:, None]                                     # (N, K, 2)
    u = u / np.maximum(np.hypot(u[..., 0], u[..., 1]), 1e-9)[..., None]
    s = np.arange(0.0, length_m + 1e-9, step_m)
    return corners[None, :, None, :] + s[None, None, :, None] * u[:, :, None, :]


@register('escape_tree')
class EscapeTree(Strategy):
    """Maximise the minimum escape time to the occlusion edges (module docstring)."""

    score_name = 't_esc_s'

    @classmethod
    def extra_params(cls):
        """Return the edge sampling, the cap, the tie band and the distance preference."""
        return {'n_rays': 360, 'gap_m': 0.4, 'edge_length_m': 3.0, 'edge_step_m': 0.1,
                't_cap_s': 10.0, 'tie_s': 0.2, 'distance_m': 1.0, 'resolution_m': 0.15}

    def __init__(self, scenario, **params):
        super().__init__(scenario, **params)
        self.model = None

    def attach_model(self, model) -> None:
        """Take the local visibility region from a ScanModel's latest scan (map-free mode)."""
        self.model = model

    def view(self, observer: ObserverState) -> LocalView:
        """Return the local visibility region: the latest scan's, else cast in the map."""
        if self.model is not None and self.model.view is not None:
            return self.model.view
        sc = self.scenario
        g = ScanGeometry.panorama(int(self.param('n_rays')), sc.sensor.min_range,
                                  sc.sensor.max_range)
        cap = min(sc.sensor.max_range, math.hypot(sc.workspace.width, sc.workspace.height))
        s = geo.ray_exit(sc, observer.xy, geo.unit(g.angles()), cap)
        ranges = np.where(s < cap - 1e-9, s, np.inf)
        return local_view(observer.xy, 0.0, ranges, replace(g, range_min_m=0.0),
                          ScanModelConfig(gap_m=float(self.param('gap_m'))))

    def escape_times(self, ends: np.ndarray, target, view: LocalView) -> np.ndarray:
        """Return (N,): the minimum escape time (s) of the target seen from each end, capped."""
        sc = self.scenario
        vt = max(self.target_speed_mps, 1e-6)
        cap_s = float(self.param('t_cap_s'))
        t = np.asarray(target, dtype=float)
        h = np.full(len(ends), vt * cap_s)
        corners, _ = occluding_vertices(view, float(self.param('gap_m')))
        if len(corners):
            from tracker_planner.strategies.geodesic import geodesic_grid
            gg = geodesic_grid(sc.workspace, sc.target.radius, float(self.param('resolution_m')))
            field = gg.field(tuple(t), limit_m=vt * cap_s)
            pts = swung_edges(ends, corners, float(self.param('edge_length_m')),
                              float(self.param('edge_step_m')))
            d = gg.lookup(field, pts.reshape(-1, 2)).reshape(pts.shape[:3])
            h = np.minimum(h, d.min(axis=(1, 2)))
        rmax = sc.sensor.max_range
        if math.isfinite(rmax):
            h = np.minimum(h, np.clip(rmax - np.hypot(*(ends - t).T), 0.0, None))
        sees = geo.segments_visible(sc, ends, np.broadcast_to(t, ends.shape),
                                    sc.sensor.min_range, rmax)
        return np.where(sees, np.minimum(h / vt, cap_s), 0.0)

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Maximise the minimum escape time; split near-ties by distance; approach if lost."""
        actions = self.candidates(observer)
        if not belief.visible:
            return self.approach(actions, belief, time_s)
        t = self.estimate(belief, time_s)
        tau = self.escape_times(actions.ends, t, self.view(observer))
        d = self.geodesic_to(actions, t)
        err = np.where(np.isfinite(d), np.abs(d - float(self.param('distance_m'))), 1e3)
        close = tau >= tau.max() - float(self.param('tie_s'))
        dec = self.pick(actions, np.where(close, -err, -np.inf))
        i = _index_of(actions, dec)
        return replace(dec, score=float(tau[i]), score_name=self.score_name)

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return the minimum escape time of each action's end (larger is better)."""
        return self.escape_times(actions.ends, self.estimate(belief, time_s),
                                 self.view(observer))


def _index_of(actions: ActionSet, dec: Decision) -> int:
    """Return the index of the decision's action in ``actions``."""
    hit = np.flatnonzero(np.all(actions.ends == np.asarray(dec.action.end), axis=1))
    return int(hit[0])
