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
from tracker_planner.scenario import Scenario
from tracker_planner.strategies import geometry as geo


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
