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
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numba
import numpy as np
from tracker_planner.scenario import Scenario
from tracker_planner.strategies import geometry as geo
from tracker_planner.strategies.base import (ActionSet, ObserverState, register, Strategy,
                                             TargetBelief)
from tracker_planner.strategies.geodesic import geodesic_grid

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


@numba.njit(cache=True, nogil=True)
def _blocked(px, py, qx, qy, a, b):  # pragma: no cover - compiled
    dx, dy = qx - px, qy - py
    for j in range(a.shape[0]):
        ax, ay = a[j, 0], a[j, 1]
        ex, ey = b[j, 0] - ax, b[j, 1] - ay
        o1 = dx * (ay - py) - dy * (ax - px)
        o2 = dx * (ay + ey - py) - dy * (ax + ex - px)
        tol = 1e-9 * (abs(dx) + abs(dy) + 1.0) * (abs(ex) + abs(ey) + 1.0)
        if o1 * o2 < -tol * tol:
            o3 = ex * (py - ay) - ey * (px - ax)
            o4 = ex * (py + dy - ay) - ey * (px + dx - ax)
            if o3 * o4 < -tol * tol:
                return True
    return False


@numba.njit(cache=True, nogil=True)
def _ray(ox, oy, ux, uy, cap, a, b, width, height):  # pragma: no cover - compiled
    best = cap
    if ux > 1e-12:
        best = min(best, (width - ox) / ux)
    elif ux < -1e-12:
        best = min(best, -ox / ux)
    if uy > 1e-12:
        best = min(best, (height - oy) / uy)
    elif uy < -1e-12:
        best = min(best, -oy / uy)
    for j in range(a.shape[0]):
        ax, ay = a[j, 0], a[j, 1]
        ex, ey = b[j, 0] - ax, b[j, 1] - ay
        den = ux * ey - uy * ex
        if abs(den) <= 1e-12:
            continue
        wx, wy = ax - ox, ay - oy
        s = (wx * ey - wy * ex) / den
        t = (wx * uy - wy * ux) / den
        if s > 1e-7 and s < best and t >= -1e-9 and t <= 1.0 + 1e-9:
            best = s
    return max(best, 0.0)


@numba.njit(cache=True, nogil=True)
def _gaps_kernel(q, vert, prev, nxt, a, b, width, height, rmin, rmax,
                 u_out, length, delta, valid):  # pragma: no cover - compiled
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        for k in range(vert.shape[0]):
            vx, vy = vert[k, 0], vert[k, 1]
            rx, ry = vx - qx, vy - qy
            dl = np.sqrt(rx * rx + ry * ry)
            delta[i, k] = dl
            valid[i, k] = False
            length[i, k] = 0.0
            if dl <= 1e-9 or dl > rmax or dl < rmin:
                continue
            ux, uy = rx / dl, ry / dl
            u_out[i, k, 0] = ux
            u_out[i, k, 1] = uy
            pvx, pvy = prev[k, 0] - vx, prev[k, 1] - vy
            nvx, nvy = nxt[k, 0] - vx, nxt[k, 1] - vy
            s1 = ux * pvy - uy * pvx
            s2 = ux * nvy - uy * nvx
            tol = 1e-9 * (1.0 + dl)
            z1 = abs(s1) <= tol
            z2 = abs(s2) <= tol
            tangent = False
            if not z1 and not z2:
                tangent = s1 * s2 > 0
            elif z1 and not z2:
                tangent = pvx * ux + pvy * uy < 0
            elif z2 and not z1:
                tangent = nvx * ux + nvy * uy < 0
            if not tangent or _blocked(qx, qy, vx, vy, a, b):
                continue
            L = _ray(vx, vy, ux, uy, rmax - dl, a, b, width, height)
            if L > 1e-9:
                length[i, k] = L
                valid[i, k] = True


@numba.njit(cache=True, nogil=True)
def _escape_kernel(q, t, vert, u, length, delta, valid, a, b, width, height, rmin, rmax,
                   rt, n_circle, vis, gap_m, lever, outer,
                   circ_ok):  # pragma: no cover - compiled
    two_pi = 2.0 * np.pi
    finite = rmax < 1e300
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        if finite:
            for c in range(n_circle):
                ang = two_pi * (c + 0.5) / n_circle
                cx, cy = qx + rmax * np.cos(ang), qy + rmax * np.sin(ang)
                circ_ok[i, c] = (cx >= rt and cy >= rt and cx <= width - rt
                                 and cy <= height - rt and not _blocked(qx, qy, cx, cy, a, b))
        for j in range(t.shape[0]):
            tx, ty = t[j, 0], t[j, 1]
            rx, ry = tx - qx, ty - qy
            dist = np.sqrt(rx * rx + ry * ry)
            vis[i, j] = dist >= rmin and dist <= rmax and not _blocked(qx, qy, tx, ty, a, b)
            best, blev = np.inf, 0.0
            for k in range(vert.shape[0]):
                if not valid[i, k]:
                    continue
                vx, vy = vert[k, 0], vert[k, 1]
                ux, uy = u[i, k, 0], u[i, k, 1]
                rho = (tx - vx) * ux + (ty - vy) * uy
                rho = min(max(rho, 0.0), length[i, k])
                nx_, ny_ = vx + rho * ux - tx, vy + rho * uy - ty
                dg = np.sqrt(nx_ * nx_ + ny_ * ny_)
                if dg < best:
                    best = dg
                    blev = rho / max(delta[i, k], 1e-9)
            gap_m[i, j] = best
            lever[i, j] = blev
            ob = np.inf
            if finite:
                for c in range(n_circle):
                    if circ_ok[i, c]:
                        ang = two_pi * (c + 0.5) / n_circle
                        cx, cy = qx + rmax * np.cos(ang) - tx, qy + rmax * np.sin(ang) - ty
                        ob = min(ob, np.sqrt(cx * cx + cy * cy))
                if dist > 1e-12:
                    px, py = qx + rmax * rx / dist, qy + rmax * ry / dist
                    if (px >= rt and py >= rt and px <= width - rt and py <= height - rt
                            and not _blocked(tx, ty, px, py, a, b)):
                        ob = min(ob, rmax - dist)
            outer[i, j] = max(ob, 0.0)


def _walls(obs):
    if len(obs.a):
        return obs.a, obs.b
    z = np.zeros((0, 2))
    return z, z


def occlusion_gaps(scenario: Scenario, viewpoints: np.ndarray) -> Gaps:
    """Return the occlusion gaps of V(q) for each viewpoint q (see module docstring)."""
    obs = geo.obstacle_set(scenario.workspace)
    q = np.ascontiguousarray(viewpoints, dtype=float).reshape(-1, 2)
    n, nv = len(q), len(obs.vert)
    u = np.zeros((n, nv, 2))
    length, delta = np.zeros((n, nv)), np.zeros((n, nv))
    valid = np.zeros((n, nv), dtype=np.bool_)
    a, b = _walls(obs)
    if nv:
        rmax = scenario.sensor.max_range
        _gaps_kernel(q, obs.vert, obs.prev, obs.next, a, b, obs.width, obs.height,
                     scenario.sensor.min_range, rmax if math.isfinite(rmax) else 1e308,
                     u, length, delta, valid)
    v = np.broadcast_to(obs.vert[None], (n, nv, 2)) if nv else np.zeros((n, 0, 2))
    return Gaps(v, u, length, delta, valid)


def escape_distances(scenario: Scenario, viewpoints: np.ndarray, targets: np.ndarray,
                     target_radius_m: Optional[float] = None,
                     gaps: Optional[Gaps] = None) -> EscapeDistances:
    """
    Return Euclidean escape distances for N viewpoints x P target points.

    Exact for gaps and the min-range circle; the max-range arc is exact where the
    target's radial point on it is visible, otherwise located among N_CIRCLE samples
    (error <= max_range * pi / N_CIRCLE).
    """
    sc = scenario
    obs = geo.obstacle_set(sc.workspace)
    rt = sc.target.radius if target_radius_m is None else target_radius_m
    q = np.ascontiguousarray(viewpoints, dtype=float).reshape(-1, 2)
    t = np.ascontiguousarray(targets, dtype=float).reshape(-1, 2)
    n, p = len(q), len(t)
    gaps = occlusion_gaps(sc, q) if gaps is None else gaps
    vis = np.zeros((n, p), dtype=np.bool_)
    gap_m, lever, outer = np.zeros((n, p)), np.zeros((n, p)), np.zeros((n, p))
    circ_ok = np.zeros((n, N_CIRCLE), dtype=np.bool_)
    a, b = _walls(obs)
    rmax, rmin = sc.sensor.max_range, sc.sensor.min_range
    vert = obs.vert if len(obs.vert) else np.zeros((0, 2))
    _escape_kernel(q, t, vert, np.ascontiguousarray(gaps.u), gaps.length, gaps.delta,
                   gaps.valid, a, b, obs.width, obs.height, rmin,
                   rmax if math.isfinite(rmax) else 1e308, rt, N_CIRCLE, vis, gap_m, lever,
                   outer, circ_ok)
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
    q = np.asarray(viewpoints, dtype=float)
    t = np.asarray(target, dtype=float).reshape(2)
    gg = geodesic_grid(sc.workspace, sc.target.radius, resolution_m)
    field = gg.field(t)
    visible = geo.visible_from(sc, q, t[None])[:, 0]
    best = np.full(len(q), np.inf)
    gaps = occlusion_gaps(sc, q)
    if gaps.valid.any():
        s = (np.arange(N_GAP_SAMPLES) + 0.5) / N_GAP_SAMPLES
        pts = gaps.v[..., None, :] + (gaps.length[..., None] * s)[..., None] * gaps.u[..., None, :]
        dg = gg.lookup(field, pts)
        dg = np.where(gaps.valid[..., None], dg, np.inf)
        best = np.minimum(best, dg.reshape(len(q), -1).min(axis=1))
    obs = geo.obstacle_set(sc.workspace)
    if math.isfinite(sc.sensor.max_range):
        ang = 2 * math.pi * (np.arange(N_CIRCLE) + 0.5) / N_CIRCLE
        circ = q[:, None] + sc.sensor.max_range * geo.unit(ang)[None]
        ok = geo.in_workspace(obs, circ, sc.target.radius) & ~geo.sight_blocked(
            obs, q[:, None], circ)
        dc = np.where(ok, gg.lookup(field, np.clip(circ, 0, [obs.width, obs.height])), np.inf)
        best = np.minimum(best, dc.min(axis=1))
    if sc.sensor.min_range > 0:
        best = np.minimum(best, np.hypot(*(q - t).T) - sc.sensor.min_range)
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
