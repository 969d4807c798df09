"""
Escape boundaries of V(q_o) and the ``max_escape_time`` strategy (paper Sec. 4.3).

V(q_o) is the region the observer at q_o sees: the visibility polygon clipped to
the sensor annulus min_range <= |x - q_o| <= max_range (the turret keeps the camera
on the target, so the cone of Sec. 4.2 is taken omnidirectional).  Its boundary
consists of

- obstacle and workspace walls: *not* escape boundaries (the target cannot cross them);
- occlusion gaps: for every obstacle vertex v seen from q_o whose two edges lie on
  one side of the sight line (a tangent, "reflex" vertex of V), the free segment
  from v along (v - q_o) to the next wall or the max-range circle;
- the visible parts of the max-range circle and the whole min-range circle.

d(x_k) is the distance from the target to the nearest escape boundary, Euclidean
or geodesic (shortest path in the target's free space), and t_esc = d / ||v_t||
(the paper writes ``t_esc <= ||v|| d``; a time is a distance over a speed).

The kernels are the geometry package's numba kernels (``gaps``, ``escape``) with the
numpy twins below making the same decisions (``kernels.get('geometry')`` chooses);
sight lines use the geometry predicates, gap rays the one ray caster.  The
geodesic variant imports scipy only when it is used.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.actions import ActionSet
from tracker_planner.geometry import kernels as _kernels
from tracker_planner.geometry.predicates import _blocked, _segments_visible
from tracker_planner.geometry.raycast import _cast_np
from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import register, Strategy

#: Samples of the max-range circle (escape through an arc is located to R*pi/K).
N_CIRCLE = 48
#: Samples per gap segment for the geodesic distance.
N_GAP_SAMPLES = 12


@dataclass(frozen=True)
class EscapeDistances:
    """
    Per (viewpoint i, target point j): visibility and distances to escape boundaries.

    ``visible`` bool (N, P); ``gap_m``, ``outer_m``, ``inner_m`` (N, P) Euclidean
    distances to the nearest occlusion gap / max-range arc / min-range circle
    (+inf when there is none); ``gap_lever`` (N, P) = rho / delta for the nearest
    gap (rho: distance from the gap's vertex to the target's nearest gap point,
    delta: observer-vertex distance; the observer moving sideways at speed w
    sweeps that gap point at w * lever).
    """

    visible: np.ndarray
    gap_m: np.ndarray
    gap_lever: np.ndarray
    outer_m: np.ndarray
    inner_m: np.ndarray

    def nearest_m(self) -> np.ndarray:
        """Return d: the distance to the nearest escape boundary, 0 where not visible."""
        d = np.minimum(np.minimum(self.gap_m, self.outer_m), self.inner_m)
        return np.where(self.visible, d, 0.0)


@dataclass(frozen=True)
class Gaps:
    """Occlusion gap segments per viewpoint: start ``v`` (N, V, 2), unit ``u``, length ``L``."""

    v: np.ndarray
    u: np.ndarray
    length: np.ndarray
    delta: np.ndarray
    valid: np.ndarray


#: ``kernels`` argument default: take ``kernels.get('geometry')`` (numba once loaded).
_AUTO = object()
#: Elements per (viewpoints x targets x vertices/circle samples) numpy block.
_NP_BLOCK = 1 << 18


def _gaps_np(q, vert, prev, nxt, seg_a, seg_b, rmin, rmax, edges,
             u_out, length, delta, valid) -> None:
    """Numpy twin of ``geometry._numba.gaps`` (fills the same arrays; ``edges``: the blocker)."""
    rx = vert[None, :, 0] - q[:, 0:1]
    ry = vert[None, :, 1] - q[:, 1:2]
    dl = np.sqrt(rx * rx + ry * ry)
    delta[...] = dl
    valid[...] = False
    length[...] = 0.0
    inr = ~((dl <= 1e-9) | (dl > rmax) | (dl < rmin))
    dls = np.where(inr, dl, 1.0)
    ux, uy = rx / dls, ry / dls
    u_out[..., 0] = np.where(inr, ux, u_out[..., 0])
    u_out[..., 1] = np.where(inr, uy, u_out[..., 1])
    pvx, pvy = (prev[:, 0] - vert[:, 0])[None], (prev[:, 1] - vert[:, 1])[None]
    nvx, nvy = (nxt[:, 0] - vert[:, 0])[None], (nxt[:, 1] - vert[:, 1])[None]
    s1 = ux * pvy - uy * pvx
    s2 = ux * nvy - uy * nvx
    tol = 1e-9 * (1.0 + dl)
    z1, z2 = np.abs(s1) <= tol, np.abs(s2) <= tol
    tangent = np.where(~z1 & ~z2, s1 * s2 > 0,
                       np.where(z1 & ~z2, pvx * ux + pvy * uy < 0,
                                np.where(z2 & ~z1, nvx * ux + nvy * uy < 0, False)))
    ii, kk = np.nonzero(inr & tangent)
    if len(ii):
        free = ~_blocked(None, edges, q[ii], vert[kk])
        ii, kk = ii[free], kk[free]
    if not len(ii):
        return
    dirs = np.stack([ux[ii, kk], uy[ii, kk]], axis=1)
    L, _ = _cast_np(vert[kk], dirs, rmax - dl[ii, kk], seg_a, seg_b, np.zeros((0, 2)),
                    np.zeros(0))
    L = np.maximum(L, 0.0)
    good = L > 1e-9
    length[ii[good], kk[good]] = L[good]
    valid[ii[good], kk[good]] = True


def _free_of_np(edges, a, b, rt, width, height) -> np.ndarray:
    """Twin of ``_numba._free_of``: b in the room shrunk by rt and a-b not blocked."""
    ok = (b[:, 0] >= rt) & (b[:, 1] >= rt) & (b[:, 0] <= width - rt) & (b[:, 1] <= height - rt)
    return ok & ~_blocked(None, edges, a, b, 0.0, ok)


def _escape_np(q, t, vert, u, length, delta, valid, width, height, rmin, rmax,
               rt, n_circle, scene, vis, gap_m, lever, outer, circ_ok) -> None:
    """Numpy twin of ``geometry._numba.escape`` (fills the same arrays)."""
    edges = geo.obstacles(scene).edges
    n, p = len(q), len(t)
    finite = rmax < 1e300
    qx, qy = q[:, 0:1], q[:, 1:2]
    if finite and n_circle:
        ang = 2.0 * np.pi * (np.arange(n_circle) + 0.5) / n_circle
        cos_a, sin_a = np.cos(ang)[None], np.sin(ang)[None]
        cx, cy = qx + rmax * cos_a, qy + rmax * sin_a
        ends = np.stack([cx, cy], axis=-1).reshape(-1, 2)
        circ_ok[...] = _free_of_np(edges, np.repeat(q, n_circle, axis=0), ends, rt, width,
                                   height).reshape(n, n_circle)
    rx, ry = t[None, :, 0] - qx, t[None, :, 1] - qy
    dist = np.sqrt(rx * rx + ry * ry)
    vis[...] = _segments_visible(None, scene, q[:, None, :], t[None, :, :], rmin, rmax)
    nv = vert.shape[0]
    step = max(1, _NP_BLOCK // max(1, n * max(nv, n_circle if finite else 1)))
    for s in range(0, p, step):
        js = slice(s, min(p, s + step))
        tx, ty = t[None, js, None, 0], t[None, js, None, 1]
        if nv:
            ux, uy = u[:, None, :, 0], u[:, None, :, 1]
            vx, vy = vert[None, None, :, 0], vert[None, None, :, 1]
            rho = (tx - vx) * ux + (ty - vy) * uy
            rho = np.minimum(np.maximum(rho, 0.0), length[:, None, :])
            gx, gy = vx + rho * ux - tx, vy + rho * uy - ty
            dg = np.where(valid[:, None, :], np.sqrt(gx * gx + gy * gy), np.inf)
            kb = np.argmin(dg, axis=2)[..., None]
            best = np.take_along_axis(dg, kb, axis=2)[..., 0]
            rho_b = np.take_along_axis(rho, kb, axis=2)[..., 0]
            delta_b = np.take_along_axis(np.broadcast_to(delta[:, None, :], dg.shape), kb,
                                         axis=2)[..., 0]
            gap_m[:, js] = best
            lever[:, js] = np.where(np.isfinite(best), rho_b / np.maximum(delta_b, 1e-9), 0.0)
        else:
            gap_m[:, js] = np.inf
            lever[:, js] = 0.0
        ob = np.full((n, len(range(p)[js])), np.inf)
        if finite:
            if n_circle:
                dcx = qx[:, :, None] + rmax * cos_a[:, None, :] - tx
                dcy = qy[:, :, None] + rmax * sin_a[:, None, :] - ty
                dc = np.where(circ_ok[:, None, :], np.sqrt(dcx * dcx + dcy * dcy), np.inf)
                ob = dc.min(axis=2)
            d, bx_, by_ = dist[:, js], rx[:, js], ry[:, js]
            far = d > 1e-12
            ds = np.where(far, d, 1.0)
            px, py = qx + rmax * bx_ / ds, qy + rmax * by_ / ds
            ii, jj = np.nonzero(far)
            free = _free_of_np(edges, t[js][jj], np.stack([px[ii, jj], py[ii, jj]], axis=1), rt,
                               width, height)
            ii, jj = ii[free], jj[free]
            ob[ii, jj] = np.minimum(ob[ii, jj], rmax - d[ii, jj])
        outer[:, js] = np.maximum(ob, 0.0)


def _kernel(kernels):
    return _kernels.get('geometry') if kernels is _AUTO else kernels


def occlusion_gaps(scenario: Scenario, viewpoints: np.ndarray, kernels=_AUTO) -> Gaps:
    """Return the occlusion gaps of V(q) for each viewpoint q (see module docstring)."""
    obs = geo.obstacles(scenario)
    q = np.ascontiguousarray(viewpoints, dtype=float).reshape(-1, 2)
    n, nv = len(q), len(obs.vert)
    u = np.zeros((n, nv, 2))
    length, delta = np.zeros((n, nv)), np.zeros((n, nv))
    valid = np.zeros((n, nv), dtype=np.bool_)
    if nv:
        rmax = scenario.sensor.max_range
        args = (q, obs.vert, obs.prev, obs.next, obs.seg_a, obs.seg_b,
                float(scenario.sensor.min_range), float(rmax) if math.isfinite(rmax) else 1e308)
        k = _kernel(kernels)
        if k is None:
            _gaps_np(*args, obs.edges, u, length, delta, valid)
        else:
            k.gaps(*args, *obs.blocker, u, length, delta, valid)
    v = np.broadcast_to(obs.vert[None], (n, nv, 2)) if nv else np.zeros((n, 0, 2))
    return Gaps(v, u, length, delta, valid)


def escape_distances(scenario: Scenario, viewpoints: np.ndarray, targets: np.ndarray,
                     target_radius_m: Optional[float] = None,
                     gaps: Optional[Gaps] = None, kernels=_AUTO) -> EscapeDistances:
    """
    Return Euclidean escape distances for N viewpoints x P target points.

    Exact for gaps and the min-range circle; the max-range arc is exact where the
    target's radial point on it is visible, otherwise located among N_CIRCLE samples
    (error <= max_range * pi / N_CIRCLE).
    """
    sc = scenario
    obs = geo.obstacles(sc)
    rt = sc.target.radius if target_radius_m is None else target_radius_m
    q = np.ascontiguousarray(viewpoints, dtype=float).reshape(-1, 2)
    t = np.ascontiguousarray(targets, dtype=float).reshape(-1, 2)
    n, p = len(q), len(t)
    k = _kernel(kernels)
    gaps = occlusion_gaps(sc, q, k) if gaps is None else gaps
    vis = np.zeros((n, p), dtype=np.bool_)
    gap_m, lever, outer = np.zeros((n, p)), np.zeros((n, p)), np.zeros((n, p))
    circ_ok = np.zeros((n, N_CIRCLE), dtype=np.bool_)
    rmax, rmin = sc.sensor.max_range, sc.sensor.min_range
    args = (q, t, obs.vert, np.ascontiguousarray(gaps.u), gaps.length, gaps.delta, gaps.valid,
            obs.width, obs.height, float(rmin), float(rmax) if math.isfinite(rmax) else 1e308,
            float(rt), N_CIRCLE)
    if k is None:
        _escape_np(*args, sc, vis, gap_m, lever, outer, circ_ok)
    else:
        k.escape(*args, *obs.blocker, vis, gap_m, lever, outer, circ_ok)
    dist = np.hypot(t[None, :, 0] - q[:, None, 0], t[None, :, 1] - q[:, None, 1])
    inner = np.maximum(dist - rmin, 0.0) if rmin > 0 else np.full((n, p), np.inf)
    return EscapeDistances(vis, gap_m, lever, outer, inner)


def geodesic_escape_distance(scenario: Scenario, viewpoints: np.ndarray, target,
                             resolution_m: float = 0.15) -> np.ndarray:
    """
    Return d (N,) along shortest paths in the target's free space from one target point.

    The first escape-boundary point a path reaches is its nearest, so d is the
    minimum of the free-space geodesic field from the target over the sampled
    escape boundaries (gaps, visible max-range arc, min-range circle).  Accurate to
    the grid (8-connected, ~8% + one cell) and the boundary sampling.
    """
    sc = scenario
    from tracker_planner.strategies.geodesic import geodesic_grid  # scipy: only when used
    q = np.asarray(viewpoints, dtype=float).reshape(-1, 2)
    t = np.asarray(target, dtype=float).reshape(2)
    gg = geodesic_grid(sc.workspace, sc.target.radius, resolution_m)
    visible = geo.visible_from(sc, q, t[None])[:, 0]
    iv = np.flatnonzero(visible)
    # Boundary samples as (viewpoint row, point), only for viewpoints that see the target
    # and only on valid gaps; gg.min_distance reads the field from t at them.
    rows, pts = [], []
    gaps = occlusion_gaps(sc, q[iv])
    gi, gk = np.nonzero(gaps.valid)
    if len(gi):
        s = (np.arange(N_GAP_SAMPLES) + 0.5) / N_GAP_SAMPLES
        p = gaps.v[gi, gk][:, None] + (gaps.length[gi, gk][:, None] * s)[..., None] \
            * gaps.u[gi, gk][:, None]
        rows.append(np.repeat(iv[gi], N_GAP_SAMPLES))
        pts.append(p.reshape(-1, 2))
    obs = geo.obstacles(sc)
    if math.isfinite(sc.sensor.max_range) and len(iv):
        ang = 2 * math.pi * (np.arange(N_CIRCLE) + 0.5) / N_CIRCLE
        circ = q[iv][:, None] + sc.sensor.max_range * geo.unit(ang)[None]
        ok = geo.in_workspace(sc, circ, sc.target.radius) & geo.segments_free(
            sc, 0.0, q[iv][:, None], circ)
        ci, cj = np.nonzero(ok)
        rows.append(iv[ci])
        pts.append(np.clip(circ[ci, cj], 0, [obs.width, obs.height]))
    cap = np.hypot(*(q - t).T) - sc.sensor.min_range if sc.sensor.min_range > 0 else None
    if rows:
        best = gg.min_distance(t, np.concatenate(rows), np.concatenate(pts), len(q), cap)
    else:
        best = np.full(len(q), np.inf) if cap is None else cap
    return np.where(visible, np.maximum(best, 0.0), 0.0)


@register('max_escape_time')
class MaxEscapeTime(Strategy):
    """
    Sec. 4.3: choose the action maximising t_esc = d / ||v_t|| at the action's end point.

    ``distance``: ``euclidean`` (default) or ``geodesic``.  ``t_cap_s`` caps t_esc
    (no escape boundary at all gives the cap).  When no candidate sees the target
    the observer heads for the last estimate along the shortest free path.
    """

    score_name = 't_esc_s'

    @classmethod
    def extra_params(cls):
        """Return ``distance`` (euclidean|geodesic), ``t_cap_s``, ``resolution_m``."""
        return {'distance': 'euclidean', 't_cap_s': 1e3, 'resolution_m': 0.15}

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return t_esc at each action's end for the current target estimate."""
        t = np.array(self.estimate(belief, time_s))
        if self.param('distance') == 'geodesic':
            d = geodesic_escape_distance(self.scenario, actions.ends, t,
                                         float(self.param('resolution_m')))
        else:
            d = escape_distances(self.scenario, actions.ends, t[None]).nearest_m()[:, 0]
        return np.minimum(d / max(self.target_speed_mps, 1e-9), float(self.param('t_cap_s')))

    def decide(self, observer, belief, time_s):
        """Maximise t_esc; fall back to approaching the estimate when nothing sees it."""
        actions = self.candidates(observer)
        scores = self.score_actions(actions, observer, belief, time_s)
        if not np.any(scores > 0):
            return self.approach(actions, belief, time_s)
        return self.pick(actions, scores)


@register('max_escape_time_geodesic')
def _max_escape_time_geodesic(scenario, **params):
    """Build max_escape_time with geodesic d (registered separately for the evaluator)."""
    params.setdefault('distance', 'geodesic')
    s = MaxEscapeTime(scenario, **params)
    s.name = 'max_escape_time_geodesic'
    return s


# planner_node declares a strategy's parameters from its factory's extra_params.
_max_escape_time_geodesic.extra_params = lambda: {**MaxEscapeTime.extra_params(),
                                                  'distance': 'geodesic'}
