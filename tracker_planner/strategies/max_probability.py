"""
``max_probability`` (paper Sec. 4.2): maximise P[target visible at the next stage], eq. (7).

Target density p(q_{k+1}^t | x_k): uniform on the disk of radius ||v_t|| dt around
the estimate, with zero mass on the target's configuration-space obstacles
(obstacles grown by its radius and the border strip), renormalised.  Variants:

- ``max_probability_heading``: the same disk weighted by a von Mises prior on the
  direction of motion, exp(kappa cos(phi - psi)) with psi the estimated heading and
  kappa = kappa_max * min(1, |v| / ||v_t||) (no heading known -> uniform);
- ``max_probability_cartesian``: the Cartesian target (``cartesian.py``), exact
  lattice for small n = dt / tau, Gaussian for large n.

Integration (``disk_quadrature``): the disk is covered by square cells of side h
centred on the estimate; each cell contributes its exact area inside the disk
times the integrand at its centre.  Error bound (``integration_error_bound``):
for a set S in the disk whose boundary inside the open disk has length l in c
connected pieces, only cells meeting that boundary can be wrong, and they all lie
within h*sqrt(2) of it, so |A_hat(S) - A(S)| <= 2 sqrt(2) h l + 2 pi c h^2 (Steiner
bound on the tube area).  With S_vis = V(q) cap F and F the free part of the disk,
|P_hat - P| <= (err(S_vis) + err(F)) / A_hat(F).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.actions import ActionSet
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import register, Strategy
from tracker_planner.strategies.helpers.cartesian_model import CartesianModel, predict_points

#: Polygon sides of the disk used to compute the cell weights (area error < 1e-5 relative).
_DISK_SIDES = 1024


@functools.lru_cache(maxsize=32)
def disk_quadrature(radius_m: float, cells_per_radius: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (offsets (M, 2), weights (M,)): cell centres and their exact areas inside the disk.

    Cells have side h = radius / cells_per_radius, one centred on the disk centre;
    weights sum to the disk area (to ~1e-5 relative, the 1024-gon used for them).
    """
    from shapely.geometry import box, Point
    h = radius_m / cells_per_radius
    k = int(math.ceil(radius_m / h + 0.5))
    disk = Point(0.0, 0.0).buffer(radius_m, quad_segs=_DISK_SIDES // 4)
    offs, w = [], []
    for i in range(-k, k + 1):
        for j in range(-k, k + 1):
            cx, cy = i * h, j * h
            if math.hypot(abs(cx) - h / 2 if abs(cx) > h / 2 else 0.0,
                          abs(cy) - h / 2 if abs(cy) > h / 2 else 0.0) > radius_m:
                continue
            if math.hypot(abs(cx) + h / 2, abs(cy) + h / 2) <= radius_m:
                a = h * h
            else:
                a = box(cx - h / 2, cy - h / 2, cx + h / 2, cy + h / 2).intersection(disk).area
            if a > 0:
                offs.append((cx, cy))
                w.append(a)
    return np.array(offs), np.array(w)


def integration_error_bound(h_m: float, boundary_length_m: float, n_pieces: int) -> float:
    """Return the area error bound 2 sqrt(2) h l + 2 pi c h^2 (module docstring)."""
    return 2 * math.sqrt(2) * h_m * boundary_length_m + 2 * math.pi * n_pieces * h_m ** 2


def free_for_target(scenario, pts: np.ndarray) -> np.ndarray:
    """Return bool (M,): a target disc centred at each point is free (its C-space)."""
    return geo.points_free(scenario, scenario.target.radius, pts)


def visible_probability(scenario, viewpoints: np.ndarray, pts: np.ndarray,
                        mass: np.ndarray) -> np.ndarray:
    """Return P (N,): the share of ``mass`` on free points seen from each viewpoint."""
    m = mass * free_for_target(scenario, pts)
    total = m.sum()
    if total <= 0:
        return np.zeros(len(viewpoints))
    return geo.visible_from(scenario, viewpoints, pts) @ m / total


@register('max_probability')
class MaxProbability(Strategy):
    """Sec. 4.2, eq. (7) with the uniform disk density (module docstring)."""

    score_name = 'p_visible'

    @classmethod
    def extra_params(cls):
        """Return ``cells_per_radius`` (quadrature resolution) and ``kappa_max``."""
        return {'cells_per_radius': 6, 'kappa_max': 0.0}

    def density(self, belief: TargetBelief, time_s: float, dt_s: float):
        """Return (points (M, 2), mass (M,)) of the next-stage target density."""
        r = max(self.target_speed_mps * dt_s, 1e-6)
        off, w = disk_quadrature(round(r, 9), int(self.param('cells_per_radius')))
        centre = np.array(self.estimate(belief, time_s))
        kmax = float(self.param('kappa_max'))
        speed = belief.speed_mps
        if kmax > 0 and speed > 1e-6:
            kappa = kmax * min(1.0, speed / max(self.target_speed_mps, 1e-9))
            psi = math.atan2(belief.velocity[1], belief.velocity[0])
            phi = np.arctan2(off[:, 1], off[:, 0])
            w = w * np.exp(kappa * (np.cos(phi - psi) - 1.0))
        return centre + off, w

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return P[target visible at the next stage] for each action's end."""
        pts, mass = self.density(belief, time_s, actions.duration_s)
        return visible_probability(self.scenario, actions.ends, pts, mass)

    def decide(self, observer, belief, time_s):
        """Maximise P; ties (e.g. all 1) go to the smallest move; search when all are 0."""
        actions = self.candidates(observer)
        scores = self.score_actions(actions, observer, belief, time_s)
        if not np.any(scores > 0):
            return self.approach(actions, belief, time_s)
        return self.pick(actions, scores, tie_break=actions.speeds_mps)


@register('max_probability_heading')
class MaxProbabilityHeading(MaxProbability):
    """Sec. 4.2's heading-aware variant: von Mises prior on the direction of motion."""

    @classmethod
    def extra_params(cls):
        """Return ``cells_per_radius`` and ``kappa_max`` (default 2)."""
        return {'cells_per_radius': 6, 'kappa_max': 2.0}


@register('max_probability_cartesian')
class MaxProbabilityCartesian(MaxProbability):
    """Sec. 4.2 with the Cartesian target: lattice enumeration or its Gaussian limit."""

    @classmethod
    def extra_params(cls):
        """Return ``tau_s`` (0: dt/5), ``a_unit_mps2`` (0: target max_accel), ``exact_max_n``."""
        return {'cells_per_radius': 6, 'kappa_max': 0.0, 'tau_s': 0.0, 'a_unit_mps2': 0.0,
                'exact_max_n': 10}

    def density(self, belief: TargetBelief, time_s: float, dt_s: float):
        """Return the Cartesian-model prediction points and masses."""
        tau = float(self.param('tau_s')) or dt_s / 5
        n = max(1, int(round(dt_s / tau)))
        acc = float(self.param('a_unit_mps2'))
        if acc <= 0:
            acc = self.scenario.target.max_accel
            acc = acc if math.isfinite(acc) else 1.0
        model = CartesianModel(tau_s=dt_s / n, a_unit_mps2=acc)
        off, p = predict_points(model, n, belief.velocity, int(self.param('exact_max_n')))
        return np.array(self.estimate(belief, time_s)) + off, p
