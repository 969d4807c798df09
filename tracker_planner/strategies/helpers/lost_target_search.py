"""
Search for a lost target with negative information (used by ``escape_lookahead``).

A particle set stands for where the target can be: spread from the last estimate
at loss, every decision each particle moves up to ||v_t|| * dt in a random free
direction, and particles the observer currently sees are dropped (the target
would have been detected there).  The search move maximises the number of
particles seen from the action's end (Sec. 4.2's probability of visibility,
applied to the lost target), ties broken by the free-path distance to the nearest
particle.  When every particle has been ruled out the set is re-spread.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.scenario import Scenario


class ParticleSearch:
    """Particles for a lost target (see module docstring); deterministic for a seed."""

    def __init__(self, scenario: Scenario, n_particles: int = 200, seed: int = 0) -> None:
        self.scenario = scenario
        self.n = int(n_particles)
        self.rng = np.random.default_rng(seed)
        self.particles: Optional[np.ndarray] = None
        self.last_time_s = 0.0
        self.origin = np.zeros(2)

    def reset(self) -> None:
        """Forget the particles (the target is seen again)."""
        self.particles = None

    def _spread(self, centre: np.ndarray, radius_m: float) -> np.ndarray:
        ang = self.rng.uniform(0, 2 * math.pi, self.n)
        rad = radius_m * np.sqrt(self.rng.uniform(0, 1, self.n))
        pts = centre + rad[:, None] * geo.unit(ang)
        ok = geo.segments_free(self.scenario, self.scenario.target.radius,
                               np.broadcast_to(centre, pts.shape), pts)
        return pts[ok] if ok.any() else centre[None].copy()

    def update(self, observer_xy: np.ndarray, centre, time_s: float,
               speed_mps: float) -> np.ndarray:
        """Advance the particles to ``time_s``, drop the ones seen, return them (M, 2)."""
        sc = self.scenario
        centre = np.asarray(centre, dtype=float)
        if self.particles is None:
            self.origin = centre
            self.particles = self._spread(centre, max(0.3, speed_mps * 0.5))
            self.last_time_s = time_s
        dt = max(0.0, time_s - self.last_time_s)
        self.last_time_s = time_s
        p = self.particles
        if dt > 0 and len(p):
            ang = self.rng.uniform(0, 2 * math.pi, len(p))
            step = speed_mps * dt * self.rng.uniform(0.3, 1.0, len(p))
            new = p + step[:, None] * geo.unit(ang)
            ok = geo.segments_free(sc, sc.target.radius, p, new)
            p = np.where(ok[:, None], new, p)
        seen = geo.visible_from(sc, observer_xy[None], p)[0]
        p = p[~seen]
        if len(p) == 0:
            p = self._spread(self.origin, max(1.0, speed_mps * (time_s - self.last_time_s + 5)))
        if len(p) < self.n:
            extra = p[self.rng.integers(0, len(p), self.n - len(p))]
            p = np.vstack([p, extra])
        self.particles = p
        return p


class BallisticSearch:
    """
    Particles for a lost target that keep a heading (used by ``reach_guard``).

    A target at equal speed that broke line of sight keeps running (the random
    behaviour holds a heading for seconds) or hides and stops (the evasive one).
    A random walk spreads like sqrt(t) and understates the first; here every
    particle has a heading and a speed (0 with probability ``p_stop``, else
    U(0.5, 1) ||v_t||, a third of them along the last seen velocity), turns by
    up to 90 deg about every ``turn_period_s`` and picks a new heading when
    blocked.  Particles the observer sees are dropped (negative information).
    When every particle is ruled out, the set is re-drawn on the free grid
    nodes within geodesic distance ||v_t|| (t - t_loss) of the loss point that
    the observer does not see.  Deterministic for a seed.
    """

    def __init__(self, scenario: Scenario, n_particles: int = 240, seed: int = 0,
                 p_stop: float = 0.25, turn_period_s: float = 2.0,
                 resolution_m: float = 0.15) -> None:
        self.scenario = scenario
        self.n = int(n_particles)
        self.seed = int(seed)
        self.p_stop = float(p_stop)
        self.turn_period_s = float(turn_period_s)
        self.resolution_m = float(resolution_m)
        self.reset()

    def reset(self) -> None:
        """Forget the particles (the target is seen again); reseed for repeatability."""
        self.rng = np.random.default_rng(self.seed)
        self.particles: Optional[np.ndarray] = None
        self.heading = np.zeros(0)
        self.speed = np.zeros(0)
        self.origin = np.zeros(2)
        self.loss_time_s = 0.0
        self.last_time_s = 0.0

    def _draw_motion(self, n: int, speed_mps: float, velocity) -> None:
        head = self.rng.uniform(0, 2 * math.pi, n)
        v = np.asarray(velocity, dtype=float)
        if np.hypot(*v) > 1e-3:
            k = n // 3
            head[:k] = math.atan2(v[1], v[0]) + self.rng.normal(0, 0.3, k)
        speed = speed_mps * self.rng.uniform(0.5, 1.0, n)
        speed[self.rng.random(n) < self.p_stop] = 0.0
        self.heading, self.speed = head, speed

    def _respawn(self, observer_xy: np.ndarray, time_s: float, speed_mps: float) -> np.ndarray:
        from tracker_planner.strategies.geodesic import geodesic_grid
        sc = self.scenario
        gg = geodesic_grid(sc.workspace, sc.target.radius, self.resolution_m)
        radius = max(1.0, speed_mps * (time_s - self.loss_time_s))
        d = gg.field(tuple(self.origin), limit_m=radius + 0.5).ravel()
        nodes = gg.grid.node_xy().reshape(-1, 2)[np.flatnonzero(d <= radius)]
        if len(nodes):
            nodes = nodes[~geo.visible_from(sc, observer_xy.reshape(-1, 2), nodes).any(axis=0)]
        if len(nodes) == 0:
            return self.origin[None].copy()
        return nodes[self.rng.integers(0, len(nodes), self.n)]

    def update(self, observer_xy: np.ndarray, centre, velocity, time_s: float,
               speed_mps: float) -> np.ndarray:
        """
        Advance the particles to ``time_s``, drop the ones seen, return them (n, 2).

        ``observer_xy`` is one position (2,) or a team's (k, 2): a particle any member
        sees is dropped.
        """
        sc = self.scenario
        observer_xy = np.asarray(observer_xy, dtype=float)
        if self.particles is None:
            self.origin = np.asarray(centre, dtype=float)
            self.loss_time_s = self.last_time_s = time_s
            jitter = 0.1 * self.rng.standard_normal((self.n, 2))
            p = self.origin + jitter
            ok = geo.segments_free(sc, sc.target.radius, np.broadcast_to(self.origin, p.shape), p)
            self.particles = np.where(ok[:, None], p, self.origin)
            self._draw_motion(self.n, speed_mps, velocity)
        dt = max(0.0, time_s - self.last_time_s)
        self.last_time_s = time_s
        p = self.particles
        if dt > 0:
            turn = self.rng.random(len(p)) < dt / self.turn_period_s
            self.heading = self.heading + turn * self.rng.uniform(-math.pi / 2, math.pi / 2,
                                                                  len(p))
            new = p + (self.speed * dt)[:, None] * geo.unit(self.heading)
            ok = geo.segments_free(sc, sc.target.radius, p, new)
            p = np.where(ok[:, None], new, p)
            blocked = ~ok & (self.speed > 0)
            self.heading[blocked] = self.rng.uniform(0, 2 * math.pi, int(blocked.sum()))
        keep = ~geo.visible_from(sc, observer_xy.reshape(-1, 2), p).any(axis=0)
        p, self.heading, self.speed = p[keep], self.heading[keep], self.speed[keep]
        if len(p) == 0:
            p = self._respawn(observer_xy, time_s, speed_mps)
            self._draw_motion(len(p), speed_mps, (0.0, 0.0))
        elif len(p) < self.n:
            idx = np.concatenate([np.arange(len(p)), self.rng.integers(0, len(p),
                                                                       self.n - len(p))])
            p, self.heading, self.speed = p[idx], self.heading[idx], self.speed[idx]
        self.particles = p
        return p
